"""``encircle_v0`` is replaced by ``encircle_v1`` (encircle 0.3), whose ``control`` defaults to
``"residual"``; as PettingZoo does for an outdated environment version, importing it fails and
names the new one (see the version history in ``help(encircle.parallel_env)``)."""

raise ImportError(
    "encircle_v0 was replaced by encircle_v1 in encircle 0.3 (control now defaults to "
    "'residual'; pass control='analytic' for v0's default): from encircle import encircle_v1"
)
