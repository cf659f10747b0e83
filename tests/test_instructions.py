"""The callgrind reader of the instruction-count gate (`benchmarks/instructions.py`)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

from instructions import self_cost_by_object

# A callgrind file in the shape valgrind 3.19 writes: `main` in the binary costs 10 + 5 itself
# and calls `sin` in libm (inclusive 7, which is sin's, not main's); `sin` costs 3 + 4 itself.
# libm is first named by the cob= of the call, then referred to as ob=(2).
OUTPUT = """\
# callgrind format
version: 1
events: Ir
summary: 22

ob=(1) /bin/encircle-bench
fl=(1) ???
fn=(1) main
12 10
+1 5
cob=(2) /usr/lib/libm.so.6
cfi=(2) s_sin.c
cfn=(2) sin
calls=1 0
+2 7

ob=(2)
fl=(2)
fn=(2)
40 3
* 4
totals: 22
"""


def test_self_costs_split_by_object_and_skip_inclusive_call_costs() -> None:
    costs = self_cost_by_object(OUTPUT)
    assert costs == {"/bin/encircle-bench": 15, "/usr/lib/libm.so.6": 7}
    assert sum(costs.values()) == 22
