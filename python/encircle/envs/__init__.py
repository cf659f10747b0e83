"""The environment fronts over the engine's ``EnvBatch``: :class:`~encircle.envs.batch_env.BatchEnv`
(numpy arrays), the PettingZoo ParallelEnv (:mod:`encircle.envs.pettingzoo_env`, entry points in
:mod:`encircle.encircle_v1`), the Gymnasium single-learner env (:mod:`encircle.envs.gym_env`),
and what they share: the engine and spaces each opens (:mod:`encircle.envs.engine`), the check
of ignored actions, the environment page. The SB3 VecEnv lives in :mod:`encircle.sb3`."""
