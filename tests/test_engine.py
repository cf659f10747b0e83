"""The engine through its Python API, against hand-derived numbers."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest

import encircle
from conftest import polar_states


def law_by_hand(r, sigma, r_j=None, *, v=40.0, rd=100.0, k=10.0, lam=0.9, eta=7e4, w=100.0):
    """eqn:ctrl written out independently (no saturation)."""
    e = r - rd
    s_var = -v * math.cos(sigma) + lam * e
    bracket = -(v**2) * math.sin(sigma) ** 2 / r + lam * v * math.cos(sigma)
    if r_j is not None:
        diff = e - (r_j - rd)
        g = math.exp(-(diff**2) / (2 * w**2))
        s_var -= eta / w**2 * g * diff
        bracket += eta * v / w**2 * g * (diff**2 / w**2 - 1) * math.cos(sigma)
    bracket -= k * math.copysign(1.0, s_var)
    return bracket / math.sin(sigma)


def test_orbit_acceleration_on_the_circle():
    p = encircle.GuidanceParams(boundary_layer=1.0)
    a = encircle.guidance_accel(polar_states([(100.0, 0.3, math.pi / 2)]), p)
    assert a.shape == (1,) and a.dtype == np.float64
    assert a[0] == pytest.approx(-16.0, abs=1e-9)
    assert p.orbit_accel() == -16.0


def test_law_matches_hand_derivation_with_and_without_repulsion():
    p = encircle.GuidanceParams(accel_max=1e9)
    # P0 outside P1, P1 trailing it clockwise within 50 m: P1 is P0's nearest colliding pursuer.
    states = polar_states([(150.0, 0.0, 1.0), (120.0, 0.2, 0.3)])
    assert encircle.nearest_colliding(states, 50.0).tolist() == [1, -1]
    a = encircle.guidance_accel(states, p)
    assert a[0] == pytest.approx(law_by_hand(150.0, 1.0, 120.0), rel=1e-9)
    assert a[1] == pytest.approx(law_by_hand(120.0, 0.3), rel=1e-9)
    free = encircle.guidance_accel(states, p.replace(avoidance=False))
    assert free[0] == pytest.approx(law_by_hand(150.0, 1.0), rel=1e-9)


def test_saturation_bounds_every_command():
    rng = np.random.default_rng(0)
    states = np.column_stack(
        [rng.uniform(-600, 600, 200), rng.uniform(-600, 600, 200), rng.uniform(-np.pi, np.pi, 200)]
    )
    a = encircle.guidance_accel(states, encircle.GuidanceParams(accel_max=30.0))
    assert np.all(np.abs(a) <= 30.0) and np.all(np.isfinite(a))
    assert np.any(np.abs(a) == 30.0)


def test_nearest_colliding_ties_and_wrap():
    # Equal d and psi for P1 and P2 (same point): the smaller index wins.
    states = polar_states([(120.0, 0.0, 1.0), (115.0, 0.1, 1.0), (115.0, 0.1, 1.0)])
    assert encircle.nearest_colliding(states, 50.0)[0] == 1
    # Across the -x axis: P1 (inner) trails P0 clockwise though their polar angles differ by ~2pi.
    states = polar_states([(110.0, math.pi - 0.05, 1.0), (100.0, -math.pi + 0.05, 1.0)])
    assert encircle.nearest_colliding(states, 50.0).tolist() == [1, -1]
    # The target can be anywhere.
    shifted = states + np.array([1000.0, -50.0, 0.0])
    assert encircle.nearest_colliding(shifted, 50.0, target=(1000.0, -50.0)).tolist() == [1, -1]


def test_simulate_shapes_and_metrics(params):
    scenario = encircle.Scenario("paper-join")
    traj = encircle.simulate(scenario.initial_states(), params, dt=0.01, steps=500)
    n = scenario.n_pursuers
    assert traj.states.shape == (501, n, 3)
    assert traj.accel.shape == traj.sliding.shape == traj.nearest.shape == (500, n)
    assert traj.range_error.shape == traj.los_angle.shape == (501, n)
    assert traj.min_distance.shape == traj.times.shape == (501,)
    assert traj.nearest.dtype == np.int64
    assert np.allclose(traj.times[-1], 5.0)
    # The recorded ranges are those of the recorded states.
    r = np.hypot(traj.states[..., 0], traj.states[..., 1])
    np.testing.assert_allclose(traj.range_error, r - 100.0, atol=1e-9)
    # Speed is constant: each step moves a chord of at most v dt.
    step = np.hypot(*(np.diff(traj.states[..., :2], axis=0)).transpose(2, 0, 1))
    assert np.all(step <= 0.4 + 1e-9) and np.all(step > 0.39)
    m = traj.metrics()
    for key in (
        "collision",
        "min_distance",
        "time_to_enclose",
        "mean_effort_l1",
        "saturation_fraction",
    ):
        assert key in m
    assert len(traj.agent_metrics()) == n
    # Deterministic to the bit.
    again = encircle.simulate(scenario.initial_states(), params, dt=0.01, steps=500)
    assert np.array_equal(traj.states, again.states)


def test_paper_scenarios_run_collision_free():
    for name in ("paper-six", "paper-join"):
        m = encircle.Scenario(name).run().metrics()
        assert not m["collision"], (name, m["min_distance"])
        assert m["time_to_enclose"] is not None and m["time_to_enclose"] < 60.0


def test_scenarios_builtin_toml_and_seeds(tmp_path):
    assert encircle.Scenario.builtin_names() == [
        "paper-six",
        "paper-join",
        "swarm-10",
        "swarm-20",
        "random-annulus",
        "obstacles",
    ]
    rand = encircle.Scenario("random-annulus").with_n_pursuers(8)
    assert rand.is_random and rand.n_pursuers == 8
    np.testing.assert_array_equal(rand.initial_states(5), rand.initial_states(5))
    assert not np.array_equal(rand.initial_states(5), rand.initial_states(6))
    r = np.hypot(*rand.initial_states(5)[:, :2].T)
    assert np.all((r >= 200.0) & (r <= 700.0))

    path = tmp_path / "pair.toml"
    path.write_text(
        'name = "pair"\nduration = 5.0\n[params]\nk = 20.0\n'
        "[[pursuers]]\nrange = 400.0\nangle = 0.0\nbearing = 0.3\n"
        "[[pursuers]]\nx = 0.0\ny = 500.0\nheading = -1.2\n"
    )
    s = encircle.Scenario(str(path))
    assert (s.name, s.n_pursuers, s.duration, s.params.k) == ("pair", 2, 5.0, 20.0)
    np.testing.assert_allclose(s.initial_states()[1], [0.0, 500.0, -1.2])
    assert s.run().steps == 500


def test_params_pickle_and_replace():
    p = encircle.GuidanceParams(k=210.0, boundary_layer=2.0)
    assert pickle.loads(pickle.dumps(p)) == p
    assert p.replace(k=5.0).k == 5.0 and p.replace(k=5.0).boundary_layer == 2.0
    assert p.sufficient_gain() == pytest.approx(210.0)
    assert p.to_dict()["avoidance"] is True


def test_simulate_records_the_bearing(params):
    """sigma_i = chi_i - theta_iT in [-pi, pi), as the engine uses it (paper-join: P1..P4 start
    on the circle heading clockwise along it, sigma = pi/2)."""
    traj = encircle.simulate(
        encircle.Scenario("paper-join").initial_states(), params, dt=0.01, steps=300
    )
    sigma = traj.bearing
    assert sigma.shape == traj.los_angle.shape == (301, 6)
    np.testing.assert_allclose(sigma[0, :4], math.pi / 2, atol=1e-12)
    assert np.all((sigma >= -math.pi) & (sigma < math.pi))
    turned = np.mod(traj.states[..., 2] - traj.los_angle - sigma + math.pi, 2 * math.pi) - math.pi
    np.testing.assert_allclose(turned, 0.0, atol=1e-12)
