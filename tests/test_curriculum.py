"""The curriculum over swarm sizes (issue 22, ``[controller] curriculum``): stages of sizes
trained one after another by `encircle train`, the policy, its observation statistics and the
residual ramp carried over."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from encircle.exceptions import ConfigError
from encircle.learning import training

SMALL = {"num_envs": 2, "n_steps": 32, "batch_size": 128, "n_epochs": 1, "max_time": 10.0}


def test_each_stage_gets_an_equal_share_in_whole_rollouts():
    exp = training.experiment_of("test", None, {"curriculum": [[2], [2, 4]], **SMALL})
    assert exp.stages == [[2], [2, 4]]
    # 300 decisions in two shares of 150: two rollouts of 2 x 2 x 32, one of 2 x 6 x 32.
    exp = exp.with_changes({"timesteps": 300})
    assert exp.stage_budgets == [256, 384] and exp.budget == 640
    assert training.experiment_of("test", None, SMALL).stages == [[]]


def test_a_curriculum_trains_its_stages_in_turn(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    changes = {"curriculum": [[2], [2, 4]], "timesteps": 300, "episodes": 0, **SMALL}
    exp = training.experiment_of("test", None, {**changes, "obs_normalization": True})
    exp = exp.with_changes({"controller.residual_ramp": 10_000})
    seen = []
    real = training.next_stage

    def spy(model, experiment, sizes, seed):
        statistics, ramp = model.get_env().obs_rms, model.get_env().venv
        weights = model.policy.state_dict()
        moved = real(model, experiment, sizes, seed)
        env = moved.get_env()
        carried = env.obs_rms is statistics and env.venv.decisions == ramp.decisions > 0
        same = all((weights[k] == v).all() for k, v in moved.policy.state_dict().items())
        seen.append((sizes, env.num_envs, moved.num_timesteps, carried and same))
        return moved

    monkeypatch.setattr(training, "next_stage", spy)
    path = training.train(exp, out=tmp_path, progress_bar=False, tensorboard=False)
    assert seen == [([2, 4], 12, 256, True)]
    meta = json.loads(path.with_suffix(".json").read_text())
    assert meta["timesteps"] == 640 and meta["time_split_seconds"]["env"] > 0


@pytest.mark.parametrize(
    ("changes", "names"),
    [
        ({"curriculum": [[2], [0]]}, "controller.curriculum"),
        ({"curriculum": [[]]}, "controller.curriculum"),
        ({"curriculum": [[2]], "sizes": [2, 4]}, "not both"),
        ({"curriculum": [[4], [3]], "batch_size": 256}, "curriculum stage [3]"),
    ],
)
def test_bad_curricula_are_refused(changes: dict, names: str):
    with pytest.raises(ConfigError, match=names.replace("[", r"\[").replace("]", r"\]")):
        training.experiment_of("test", None, {**SMALL, **changes})


def test_the_largest_stage_counts_against_the_memory_limit(monkeypatch: pytest.MonkeyPatch):
    from encircle.learning import experiment

    needs: list[int] = []

    def record(what: str, need: int) -> None:
        if what.startswith("ppo.net_arch"):
            needs.append(need)

    monkeypatch.setattr(experiment, "check_memory", record)
    final = []
    for changes in ({"curriculum": [[2]]}, {"curriculum": [[2], [2, 4]]}, {"sizes": [2, 4]}):
        training.experiment_of("test", None, {**SMALL, **changes})
        final.append(needs[-1])  # the last experiment built is the changed one
    assert final[0] < final[1] == final[2]
