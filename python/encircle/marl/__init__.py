"""Multi-agent RL libraries over the batched engine (``pip install "encircle[marl]"``).

- :mod:`encircle.marl.torchrl_env`: :class:`~encircle.marl.torchrl_env.EncircleTorchRLEnv`, a
  batched TorchRL ``EnvBase`` of E environments x n pursuers (one agent group ``"agents"``);
- :mod:`encircle.marl.benchmarl_task`: the BenchMARL task family ``encircle/...`` (MAPPO, IPPO,
  MASAC, ... from BenchMARL's Python API) and ``python -m encircle.marl.run``, BenchMARL's
  command line with the ``encircle`` tasks registered.

See ``docs/marl.md``. Nothing here is imported by ``import encircle``.
"""
