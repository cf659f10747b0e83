"""BenchMARL's command line with the ``encircle/...`` tasks::

    python -m encircle.marl.run algorithm=mappo task=encircle/random_annulus_6
    python -m encircle.marl.run algorithm=ippo task=encircle/obstacles seed=1 \\
        experiment.max_n_frames=1_000_000 task.max_time=60.0

The same as BenchMARL's ``benchmarl/run.py`` (every ``algorithm=``, ``experiment.*``,
``model=`` override it takes), with the tasks of :mod:`encircle.marl.benchmarl_task`
registered and their YAML files on Hydra's search path; ``task.KEY=VALUE`` sets any
:class:`encircle.EnvConfig` keyword (``+task.KEY=VALUE`` one that the task's file does not name).
"""

from __future__ import annotations

import warnings

from encircle.extras import needed

with needed("python -m encircle.marl.run"):
    import hydra
    from benchmarl.hydra_config import load_experiment_from_hydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import DictConfig

from encircle.marl.benchmarl_task import CONF, register


@hydra.main(version_base=None, config_path=str(CONF), config_name="config")
def main(cfg: DictConfig) -> None:
    """Runs the experiment that the command line's Hydra configuration names."""
    register()
    task_name = HydraConfig.get().runtime.choices.task
    with warnings.catch_warnings():
        # BenchMARL looks for a dataclass schema of the task inside its own package; the
        # encircle tasks are checked by encircle.EnvConfig when the env is made instead.
        warnings.filterwarnings("ignore", "TaskConfig python dataclass not found")
        experiment = load_experiment_from_hydra(cfg, task_name=task_name)
    experiment.run()


if __name__ == "__main__":
    main()
