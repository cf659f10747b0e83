"""Tests of the initial-condition search (encircle.paper.initial_search) against the built-ins."""

from __future__ import annotations

import numpy as np
import pytest
import tomllib

import encircle
from encircle.analysis import clockwise_order, format_order, same_cycle
from encircle.paper import initial_search as search


def builtin_triples(name: str) -> list[tuple[float, float, float]]:
    """The (range, polar angle, bearing) rows of a built-in scenario, as the engine writes them."""
    data = tomllib.loads(encircle.Scenario(name).to_toml())
    return [(p["range"], p["angle"], p["bearing"]) for p in data["pursuers"]]


@pytest.mark.parametrize("name", ["paper-six", "paper-join", "swarm-10"])
def test_polar_scenario_places_pursuers_like_the_builtins(name):
    scenario = search.polar_scenario(builtin_triples(name), 12.5)
    assert (scenario.duration, scenario.dt) == (12.5, 0.01)
    assert np.array_equal(scenario.initial_states(), encircle.Scenario(name).initial_states())


def test_builtin_paper_starts_pass_their_hard_criteria():
    six = search.evaluate(builtin_triples("paper-six"), search.DURATION["paper-six"])
    assert search.score_paper_six(six) is not None
    assert six.start == [1, 0, 2, 3, 4, 5] and six.end == [1, 2, 0, 3, 5, 4]
    join = search.evaluate(builtin_triples("paper-join"), search.DURATION["paper-join"])
    assert search.score_paper_join(join) is not None
    assert join.nearest[5] == [4] and not any(join.nearest[:5])
    # The built-in paper-six start fails the join's criteria: P6 never avoids P5 there.
    assert search.score_paper_join(six) is None


def test_outcome_report_is_ready_to_paste():
    outcome = search.evaluate(builtin_triples("paper-join"), 5.0)
    report = outcome.report()
    assert report.startswith("[\n    (100.0, 0.00, 1.57),\n    (100.0, 1.57, 1.57),")
    assert f"start {format_order(outcome.start)}, end {format_order(outcome.end)}" in report
    assert format_order(outcome.start).startswith("P2-")
    assert f"rotation reversals {outcome.reversals}" in report


def test_swarm_family_holds_the_builtin_swarm():
    family = search.swarm_family(10, 0.0, 700.0, 550.0, 1.35)
    np.testing.assert_allclose(family, builtin_triples("swarm-10"), atol=1e-12)


def test_paper_six_samples_start_in_the_papers_order():
    first = search.sample_paper_six(np.random.default_rng(4))
    assert first == search.sample_paper_six(np.random.default_rng(4))
    traj = search.polar_scenario(first, 0.01).run()
    assert same_cycle(clockwise_order(traj, 0), search.PAPER_SIX_START)
    for r, phi, sigma in first:
        assert 250.0 <= r <= 700.0 and 0.1 <= sigma <= 1.2
        assert r % 10.0 == 0.0 and round(phi / 0.05, 6) % 1.0 == 0.0


def test_perturb_moves_one_coordinate_of_a_movable_pursuer_by_one_grid_step():
    rng = np.random.default_rng(0)
    start = builtin_triples("paper-join")
    for _ in range(20):
        moved = search.perturb(rng, start, range(4, 6))
        changed = [(i, c) for i in range(6) for c in range(3) if moved[i][c] != start[i][c]]
        assert len(changed) == 1
        (i, c) = changed[0]
        assert i in (4, 5)
        assert abs(moved[i][c] - start[i][c]) == pytest.approx(search.GRID[c])


def test_search_is_seeded_and_keeps_the_best():
    lines: list[str] = []
    ranked = search.search("swarm-10", 4, seed=1, top=2, log=lines.append)
    assert len(ranked) == 2 and ranked[0][0] >= ranked[1][0]
    assert [trial for _, trial, _ in ranked] == [
        trial for _, trial, _ in search.search("swarm-10", 4, seed=1, top=2)
    ]
    assert lines[-1].startswith("trial 4/4: 4 distinct")
    assert len(search.search("swarm-10", 4, seed=1, top=1)) == 1


def test_search_refines_only_when_asked(monkeypatch):
    calls: list[int] = []
    evaluate = search.evaluate

    def counted(triples, duration):
        calls.append(1)
        return evaluate(triples, duration)

    # Every trial draws the built-in join start, which passes the hard criteria.
    join = builtin_triples("paper-join")
    _, score, movable = search.SEARCHES["paper-join"]
    monkeypatch.setitem(search.SEARCHES, "paper-join", (lambda rng: list(join), score, movable))
    monkeypatch.setattr(search, "evaluate", counted)
    assert len(search.search("paper-join", 2, seed=0)) == 1  # the second draw repeats the first
    assert len(calls) == 1
    search.search("paper-join", 2, seed=0, refine=3)
    # One more trial, and up to three refining steps (a step back to a seen start is skipped).
    assert 1 + 1 < len(calls) <= 1 + 1 + 3


def test_search_names_unknown_scenarios():
    with pytest.raises(encircle.UnknownOptionError, match="paper-six"):
        search.search("random-annulus", 1)
