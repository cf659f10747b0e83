"""Tests of encircle.analysis on hand-built runs (numbers worked by hand) and on engine runs."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

import encircle
from encircle import analysis
from encircle.exceptions import ConfigError
from encircle.learning import evaluation


def run_like(dt: float = 0.5, **arrays: Any) -> SimpleNamespace:
    """A hand-built run of the given arrays, with times, n and steps to match, steps of dt [s]."""
    steps, n = next(np.shape(arrays[k]) for k in ("accel", "sliding", "nearest") if k in arrays)
    run = SimpleNamespace(dt=dt, n=n, steps=steps, times=np.arange(steps + 1) * dt)
    for key, value in arrays.items():
        setattr(run, key, np.asarray(value))
    return run


class Collided(SimpleNamespace):
    """A hand-built run whose engine metrics say who collided when."""

    def metrics(self) -> dict[str, Any]:
        times = [t for t in self.collision_times if t is not None]
        return {"first_collision_time": min(times) if times else None, "min_distance": 0.5}

    def agent_metrics(self) -> list[dict[str, Any]]:
        return [{"collision_time": t} for t in self.collision_times]


# --- Wilson interval ---------------------------------------------------------------------------


def test_wilson_interval_hand_values():
    # z^2 = 3.8415; k = 0, n = 10: hi = (z^2/20 + z sqrt(z^2/400)) / (1 + z^2/10) = 0.2775.
    assert analysis.wilson_interval(0, 10) == (0.0, pytest.approx(0.2775, abs=1e-4))
    # k = 5: centre 0.5, half-width 1.96 sqrt(0.025 + 0.0096) / 1.3842 = 0.2634.
    assert analysis.wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert analysis.wilson_interval(10, 10) == (pytest.approx(0.7225, abs=1e-4), 1.0)
    # p = 0.54, n = 50: centre 0.5371, half-width 0.1332.
    assert analysis.wilson_interval(27, 50) == pytest.approx((0.4040, 0.6703), abs=1e-4)
    assert analysis.wilson_interval(0, 50)[1] == pytest.approx(0.0713, abs=1e-4)
    # z = 1 (a 68 % interval) at k = 5, n = 10: 0.5 -+ sqrt(0.025 + 0.0025) / 1.1 = 0.1508.
    assert analysis.wilson_interval(5, 10, z=1.0) == pytest.approx((0.3492, 0.6508), abs=1e-4)
    assert analysis.wilson_interval(0, 0) == (0.0, 1.0)
    assert analysis.Z95 == pytest.approx(1.959963984540054, abs=1e-15)


def test_wilson_interval_bounds_are_exact_at_zero_and_all():
    # The textbook formula leaves round-off there for about half of these n, such as
    # 2.8e-17 at 0/10 and 0.9999999999999999 at 13/13.
    for n in range(1, 201):
        assert analysis.wilson_interval(0, n)[0] == 0.0
        assert analysis.wilson_interval(n, n)[1] == 1.0


def test_wilson_interval_is_evaluations():
    assert evaluation.wilson_interval is analysis.wilson_interval


@pytest.mark.parametrize(
    ("args", "named"),
    [((11, 10), "successes"), ((-1, 10), "successes"), ((1.5, 10), "successes"),
     ((0, -1), "trials"), ((True, 1), "successes"), ((1, 2, 0.0), "z"),
     ((1, 2, math.nan), "z")],
)  # fmt: skip
def test_wilson_interval_rejects_bad_input(args, named):
    with pytest.raises(ConfigError, match=named):
        analysis.wilson_interval(*args)


# --- angles and orders -------------------------------------------------------------------------


def test_wrap_angle():
    assert analysis.wrap_angle(math.pi) == -math.pi
    assert analysis.wrap_angle(-math.pi) == -math.pi
    assert analysis.wrap_angle(1.5 * math.pi) == pytest.approx(-0.5 * math.pi)
    np.testing.assert_allclose(analysis.wrap_angle(np.array([0.1, 2 * math.pi + 0.1])), [0.1, 0.1])


def paper_start() -> SimpleNamespace:
    # Clockwise from P2: P2 -0.5, P1 -1.5, P3 -2.5, then across -pi/pi to P4 2.9, P5 1.9, P6 0.9.
    return SimpleNamespace(los_angle=np.array([[-1.5, -0.5, -2.5, 2.9, 1.9, 0.9]]))


def test_clockwise_order_hand_checked_configuration():
    assert analysis.clockwise_order(paper_start(), 0) == [1, 0, 2, 3, 4, 5]
    assert analysis.format_order(analysis.clockwise_order(paper_start(), -1)) == (
        "P2-P1-P3-P4-P5-P6"
    )


def test_clockwise_order_ignores_how_angles_are_wrapped():
    traj = paper_start()
    traj.los_angle = traj.los_angle + np.array([0, 2 * np.pi, -4 * np.pi, 0, 2 * np.pi, 0])
    assert analysis.clockwise_order(traj, 0) == [1, 0, 2, 3, 4, 5]


def test_clockwise_order_single_pursuer():
    assert analysis.clockwise_order(SimpleNamespace(los_angle=np.array([[1.0]])), 0) == [0]


def test_clockwise_order_of_the_engine_matches_the_papers_start():
    traj = encircle.Scenario("paper-six").run(duration=0.1)
    assert analysis.format_order(analysis.clockwise_order(traj, 0)) == "P2-P1-P3-P4-P5-P6"


def test_same_cycle():
    start = [1, 0, 2, 3, 4, 5]
    assert analysis.same_cycle(start, [3, 4, 5, 1, 0, 2])
    assert analysis.same_cycle(start, start)
    assert analysis.same_cycle([], [])
    assert not analysis.same_cycle(start, start[::-1])
    # The paper's final arrangement, P2-P3-P1-P4-P6-P5.
    assert not analysis.same_cycle(start, [1, 2, 0, 3, 5, 4])
    assert not analysis.same_cycle(start, [1, 0, 2, 3, 4])
    assert not analysis.same_cycle([0, 1], [2, 3])


def test_format_order():
    assert analysis.format_order([1, 0, 2]) == "P2-P1-P3"
    assert analysis.format_order([]) == ""


# --- time windows and chattering ---------------------------------------------------------------


def test_last_steps_and_steady_accel():
    # 10 steps of 0.5 s; P1 holds 1, 2, ..., 10 m/s^2, P2 the negatives.
    a = np.arange(1.0, 11.0)
    run = run_like(accel=np.stack([a, -2 * a], axis=1))
    assert run.steps == 10
    # The last 2 s are the last 4 steps: (7 + 8 + 9 + 10 - 14 - 16 - 18 - 20) / 8 = -4.25.
    assert analysis.last_steps(run, 2.0) == slice(6, 10)
    assert analysis.steady_accel(run, 2.0) == pytest.approx(-4.25)
    assert analysis.last_steps(run, 100.0) == slice(0, 10)
    assert analysis.last_steps(run, 0.01) == slice(9, 10)
    # The whole run: mean of a is 5.5, of -2a is -11.
    assert analysis.steady_accel(run, 100.0) == pytest.approx(-2.75)


def test_reach_time():
    sliding = [[3.0, 0.0], [0.5, -2.0], [0.2, 0.1], [0.1, 0.1], [0.0, 0.0]]
    # Step 1 is the last with some |S_i| >= 1 m/s, so from the start of step 2 (t = 1 s) on.
    assert analysis.reach_time(run_like(sliding=sliding), 1.0) == 1.0
    assert analysis.reach_time(run_like(sliding=sliding), 5.0) == 0.0
    assert analysis.reach_time(run_like(sliding=sliding), 0.15) == 1.5
    # Nothing is below a band of 0 m/s, not even the last step.
    assert analysis.reach_time(run_like(sliding=sliding), 0.0) is None


def test_accel_total_variation():
    # P1: |2 - 0| + |1 - 2| = 3 m/s^2, P2: 0, mean 1.5 m/s^2 over 3 steps of 0.5 s = 1 m/s^3.
    run = run_like(accel=[[0.0, 1.0], [2.0, 1.0], [1.0, 1.0]])
    assert analysis.accel_total_variation(run) == pytest.approx(1.0)


# --- nearest colliding pursuers ----------------------------------------------------------------


def test_nearest_sets():
    nearest = [[-1, 0, 1], [2, 0, -1], [2, -1, -1], [1, -1, 0]]
    assert analysis.nearest_sets(run_like(nearest=nearest)) == [[1, 2], [0], [0, 1]]


def test_knife_edge_switches():
    # P1 takes P2 at step 1 with e_1 - e_2 = 1e-9 m (round-off) and keeps it at step 2; P3 takes
    # P2 at step 0 with a 5 m gap; P2 never avoids.
    nearest = [[-1, -1, 1], [1, -1, 1], [1, -1, -1]]
    error = [[0.0, 0.0, 5.0], [3.0, 3.0 - 1e-9, 5.0], [3.0, 3.0, 5.0], [0.0, 0.0, 0.0]]
    run = run_like(nearest=nearest, range_error=error)
    assert analysis.knife_edge_switches(run) == 1
    assert analysis.knife_edge_switches(run, gap=10.0) == 2
    assert analysis.knife_edge_switches(run, gap=1e-12) == 0


def test_avoidance_episodes():
    # dt = 0.5 s. P1 avoids P2 in steps 1-2 (0.5 s to 1.5 s), P2 avoids P1 in step 4.
    nearest = [[-1, -1], [1, -1], [1, -1], [-1, -1], [-1, 0]]
    error = [[9.0, 1.0], [8.0, 2.0], [12.0, 2.0], [11.0, 2.0], [7.0, 1.0], [6.0, 1.0]]
    sliding = [[0.0, 0.0], [-5.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.5]]
    run = run_like(nearest=nearest, range_error=error, sliding=sliding)
    # Pushed: the largest e_1 from sample 1 to one step (0.5 s) past the end, max(8, 12, 11).
    first = analysis.AvoidanceEpisode(i=0, j=1, start=0.5, end=1.5, gap=6.0, sliding=-5.0,
                                      pushed=12.0)  # fmt: skip
    second = analysis.AvoidanceEpisode(i=1, j=0, start=2.0, end=2.5, gap=-6.0, sliding=0.5,
                                       pushed=1.0)  # fmt: skip
    assert analysis.avoidance_episodes(run, after=0.5) == [first, second]
    assert analysis.avoidance_episodes(run, after=0.5, limit=1) == [first]
    # Looking 1 s past the end reaches e_1 = 11 m at sample 3 only; the maximum stays 12 m.
    assert analysis.avoidance_episodes(run, after=0.0)[0].pushed == 12.0


def collided(collision_times, xy, nearest, bearing, dt=0.5):
    steps = len(nearest)
    states = np.zeros((steps + 1, len(collision_times), 3))
    states[:, :, :2] = xy
    return Collided(
        dt=dt,
        steps=steps,
        n=len(collision_times),
        times=np.arange(steps + 1) * dt,
        states=states,
        nearest=np.asarray(nearest),
        bearing=np.asarray(bearing),
        collision_times=collision_times,
    )


def test_colliding_pair_is_the_engines_pair():
    # P1 and P3 collide in the step starting at 1 s (sample 2); P2 is closer to P1 there but
    # never collides, so geometry alone would pick the wrong pair.
    xy = [[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]]
    run = collided([1.0, None, 1.0], xy, [[-1] * 3] * 4, np.ones((5, 3)))
    assert analysis.colliding_pair(run) == (2, 0, 2)
    # Two pairs in the same step: the closer at its start.
    xy = [[0.0, 0.0], [10.0, 0.0], [50.0, 0.0], [54.0, 0.0]]
    run = collided([1.0, 1.0, 1.0, 1.0], xy, [[-1] * 4] * 4, np.ones((5, 4)))
    assert analysis.colliding_pair(run) == (2, 2, 3)
    assert (
        analysis.colliding_pair(collided([None, None], xy[:2], [[-1] * 2], np.ones((2, 2)))) is None
    )


def test_classify_collision():
    xy = [[0.0, 0.0], [3.0, 0.0]]
    clockwise = np.full((9, 2), 1.0)
    # Contact at sample 6 (3 s); P2 had P1 as its C_i at step 4, within 1 s before.
    nearest = [[-1, -1]] * 8
    nearest[4] = [-1, 0]
    assert analysis.classify_collision(collided([3.0, 3.0], xy, nearest, clockwise), 1.5) == (
        "selected"
    )
    # Outside a 0.5 s look-back, and both turning clockwise: neither.
    assert analysis.classify_collision(collided([3.0, 3.0], xy, nearest, clockwise), 0.5) == (
        "neither"
    )
    reversed_ = clockwise.copy()
    reversed_[6, 1] = -0.3
    assert analysis.classify_collision(collided([3.0, 3.0], xy, nearest, reversed_), 0.5) == (
        "counter-rotating"
    )
    assert analysis.classify_collision(collided([None, None], xy, nearest, clockwise)) is None


def test_collision_anatomy_of_an_engine_run():
    """random-annulus seed 29 (n = 6): the collision that docs/reproduction.md dissects."""
    params = encircle.GuidanceParams()
    traj = encircle.Scenario("random-annulus").with_n_pursuers(6).run(seed=29)
    assert analysis.classify_collision(traj) == "selected"
    k, i, j = analysis.colliding_pair(traj)
    info = analysis.collision_anatomy(traj, params.speed)
    assert info is not None and {info.avoider, info.other} == {i, j} and info.k == k
    a, b, k_on = info.avoider, info.other, info.k_on
    # k_on starts the last stretch with C_a = b before contact.
    assert (traj.nearest[k_on:k, a] == b).all() and traj.nearest[k_on - 1, a] != b
    assert info.t_on == pytest.approx(k_on * traj.dt) and info.t_hit == pytest.approx(k * traj.dt)
    # The range rate on S = 0 is the law's -lambda e_i + (eta / Delta^2) G(d) d, d = e_i - e_j.
    e = traj.range_error[k_on]
    d = e[a] - e[b]
    w2 = params.width**2
    law = -params.lam * e[a] + params.eta / w2 * math.exp(-(d**2) / (2 * w2)) * d
    assert info.demand_on == pytest.approx(law, rel=1e-12)
    assert info.gap_on == pytest.approx(d) and info.sigma_on == traj.bearing[k_on, a]
    assert info.closest == traj.metrics()["min_distance"]
    # No collision, no anatomy.
    calm = encircle.Scenario("paper-six").run(duration=5.0)
    assert analysis.collision_anatomy(calm, params.speed) is None
