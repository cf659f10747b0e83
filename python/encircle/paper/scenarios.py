"""The paper's scenarios, which ``encircle reproduce`` and the study run, and the instants of
its Fig. 2."""

from __future__ import annotations

PAPER_SCENARIOS = ("paper-six", "paper-join", "swarm-10", "swarm-20")
# The paper's Fig. 2 shows the joining scenario at these instants [s].
JOIN_SNAPSHOT_TIMES = (0.0, 15.0, 35.0)
