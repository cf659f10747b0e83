"""The environment page: one text, shown by ``help(encircle.parallel_env)`` and committed as
``docs/environment.md``. Its argument table is generated from the one schema
(``EnvConfig.fields()``) and its list of infos from the engine's output table, so the page
cannot drift from the defaults or the outputs.

Regenerate the committed file with ``python -m encircle.envs.page docs/environment.md``
(``tests/test_env_page.py`` fails while it is out of date).
"""

from __future__ import annotations

import sys
from pathlib import Path

from encircle import _native
from encircle.config import fields_table

__all__ = ["page"]

_PAGE = """\
# The encircle environment (`encircle_v1`)

n constant-speed unicycle pursuers (40 m/s by default) must settle on a circle of radius r_d
(100 m) about a stationary target without colliding. Each pursuer is driven by the analytic
sliding-mode law of Ranjan, Sinha & Cao (2024), by that law plus a learned residual
acceleration, or by a learned acceleration alone. The physics, the law, the observations and
the rewards are computed in Rust (`encircle._native.EnvBatch`); the Python classes arrange calls.

| Import | `from encircle import encircle_v1` (or `encircle.parallel_env`) |
|---|---|
| Actions | Continuous |
| Parallel API | Yes |
| Manual control | No |
| Agents | `agents = ["pursuer_0", ..., "pursuer_{n-1}"]` |
| Agents count | n (default 6, or the scenario's) |
| Action shape | (1,) |
| Action values | Box(-1, 1, (1,), float32) |
| Observation shape | (8 + 5 k,), k = `neighbours` (default 4: 28); + 2 with the target's velocity |
| Observation values | Box(float32), normalised, bounded as in the observation table |
| State shape | (4 n,): `state()`, `state_space` |

The same environment is offered as

- `encircle.parallel_env(...)` / `encircle_v1.parallel_env(...)`: a PettingZoo `ParallelEnv`;
  `encircle_v1.env(...)` is its AEC form;
- `gymnasium.make("encircle/Encircle-v0", ...)` (registered by `import encircle`): one
  learning pursuer (`learner`, default 0) and the others under the law, a single-agent
  `gymnasium.Env` whose observation and action are that pursuer's;
- `encircle.BatchEnv(E, ...)`: E environments stepped in one call on (E, n, ...) arrays;
- `encircle.sb3.EncircleVecEnv(E, ...)`: a stable-baselines3 `VecEnv` of E x n slots.

`BatchEnv` is not a `gymnasium.vector.VectorEnv`, because the semantics differ: a VectorEnv's
sub-environment has one reward, one `terminated` and one `truncated` per step and restarts
when that one flag is set, while a `BatchEnv` environment has n of each ((E, n) arrays), its
pursuers finish at different steps, and it restarts only when all have finished. Taking each
environment as one sub-environment would need an episode-end flag that none of n agents
carries; taking each pursuer as one (as `EncircleVecEnv` does for SB3) would need slots that
are done before their sub-environment restarts, which the VectorEnv autoreset contract does not
allow. `gymnasium.make_vec("encircle/Encircle-v0", num_envs=E)` is the Gymnasium vector
environment of the single-agent form.

**Control modes** (`control`, one for all pursuers or a list, one per pursuer):

- `"residual"` (the default): a = sat(a_law + action * residual_scale), `residual_scale` in
  m/s^2. A zero action is exactly the paper's law (bit for bit), so a rollout of zeros
  reproduces the paper;
- `"direct"`: a = action * accel_max;
- `"analytic"`: the law drives the pursuer and its action is ignored; it may be omitted, and a
  non-zero one issues `encircle.IgnoredActionWarning` (once per environment).

The law is evaluated at every physics step `dt`; a learned action is held for `decision_dt`.
Pursuers under `"residual"` or `"direct"` need an action at every step.

**Observation** of pursuer i, relative information only, as the paper's law uses. The
neighbour block m = 0..k-1 lists the m-th nearest pursuer within r_s in pursuer i's own frame
(x ahead, y to the left; dchi its heading minus i's), nearest first, mask 0 beyond the count:
local traffic beyond the one pursuer the law watches. Every entry lies in [-1, 1] (flags, masks
and r_ij / r_s in [0, 1]) except e_i / r_d, in [-1, float32 max]: the space's bounds.

| index | meaning | why |
|---|---|---|
| 0 | e_i / r_d, range error | how far from the circle |
| 1-2 | cos sigma_i, sin sigma_i, bearing to the target | direction without the wrap at +-pi |
| 3 | 1 if a nearest colliding pursuer exists, else 0 | the law's delta_i |
| 4 | d_ij / r_s to it | its radial separation |
| 5 | psi_ij / pi to it | its angular spacing |
| 6 | r_ij / r_s to it | its distance |
| 7 | a_law / a_max | the law's command, which a residual corrects |
| 8+5m .. 12+5m | m-th neighbour: mask, x/r_s, y/r_s, cos dchi, sin dchi | local traffic |
| 8+5k, 9+5k | `observe_target_velocity` only: target velocity, own frame / v | moving targets |

**Dynamic obstacles** (`obstacles`, off by default; the `obstacles` scenario and a scenario
file's `[obstacles]` table set them too): discs of radius R [m] whose centres move on straight
lines at constant velocity, `{list = [{radius, x, y, vx, vy}]}`, or on circles,
`{list = [{radius, cx, cy, orbit_radius, angular_speed, phase}]}` (orbit radius [m], angular
speed [rad/s], > 0 counter-clockwise, phase [rad]), their positions exact functions of time.
`{count, radius, speed, motion = "line" | "circle"}` draws `count` of them at each reset from
the environment's seeded stream, after the pursuers (so the pursuers are those of the run
without obstacles), at `speed` times the pursuers' v: a line passes a point drawn uniformly in
the disc of radius r_d about the target, in a uniform direction, at a time uniform in
[0, the scenario's duration]; a circle has its centre drawn the same way, an orbit radius
uniform in [r_d / 2, r_d], either sense with probability 1/2 and a uniform phase, so both
cross the desired circle. A pursuer **collides** with an obstacle when the closest approach of
its centre to the disc's inside a physics step is below `collision_radius` + R: that sets the
step output `collided`, is acted on by `on_collision` and penalised like a collision between
pursuers, and counts in the summary's `collision` (and `first_collision_time`,
`colliding_pursuers`); `obstacle_collisions` counts the pursuers that hit an obstacle.
`min_distance` stays the pairwise separation of pursuers. Obstacles are **sensed** like
pursuers: one fills a neighbour slot above with the nearest point of its disc (x/r_s, y/r_s),
ranked with the pursuers by distance and listed when that point is within r_s, dchi the
direction of its velocity (0 for a resting disc) minus i's heading; obs_dim does not change,
so policies trained without obstacles can be evaluated among them. The paper's law (entries
3-7) does not know them; the safety filter treats each as a neighbour that keeps its sensed
velocity, its radius added to the margin (`docs/safety.md`, the `safety` module docs). The
`obstacles` preset is the paper's six pursuers among three discs of 10 m crossing at v / 2
([animation](figures/obstacles.gif), `encircle run obstacles --gif`: the law, which does not
know them, runs into them).

**State** (`state()`, for centralised critics): [x, y, cos chi, sin chi] of every pursuer,
positions relative to the target over r_d, float32, in `state_space` = Box(-inf, inf, (4 n,)).

**Reward** per pursuer and decision (the engine's `env::reward` module, one term each):
`range_weight * (1 - min(|e_i| / r_d, 1)) - collision_penalty * collided
- effort_weight * mean((a_i / a_max)^2) - proximity_weight * max(0, 1 - d_i / proximity_radius)^2`
with d_i the pursuer's closest approach to any other during the decision. The range term is
positive, so an early exit by collision never pays; the near-miss term is off by default.

**Episode end.** Truncation after `max_time` seconds. A collision is any pair closer than
`collision_radius` (closest approach inside each physics step included); `on_collision`
decides: `"terminate"` the colliding pursuers (they leave `agents` and the simulation),
`"end"` the episode for everyone, or `"penalize"` only. Stepping a finished episode (no agents
left) with no actions returns five empty dicts, as PettingZoo's converted environments do;
actions for finished agents are an `ActionError`.

**Pursuers joining and leaving** (`schedule`, or the scenario's `[[schedule]]` tables; the
`join-leave` preset; off by default). A list of events `{time = 40.0, join = 2}`,
`{time = 60.0, leave = 1}` (drawn from the env's stream), `{time = 70.0, leave = [0, 3]}`;
a `join` may give its entry as `range` [m], `angle` and `bearing` [rad] (else drawn: range in
[3 r_d, 5 r_d], polar angle uniform, bearing in [0.05, pi/2]). `possible_agents` are the
scenario's pursuers plus every joiner (joiners numbered after them, in time order). An event
acts at the first physics step boundary at or after its time, inside the decision that spans
it. A joiner is in `agents`, with its first observation, reward 0 and `terminated=False`, in
the outputs of the step it joins in, and acts from the next step; before that it is not
sensed, does not move and is not in the metrics. A leaver gets `terminated=True` and
`infos[agent]["left"] = True` (every agent's infos carry `"left"` when there is a schedule),
and is removed as a collided pursuer is. An episode ends only when no pursuer is alive and no
join is pending: if every agent is gone before a join, the step goes on without actions until
the joiners come in (with that step's outputs). `EpisodeSummary.reenclose_times` [s] gives,
per event, the time until every active pursuer is within `enclose_tolerance` again (None if
never).

**Sensing noise, dropout and delay, and actuator lag** (off by default: the paper's exact,
instantaneous sensing and actuator). The keywords `sensing_range_std` [m], `sensing_bearing_std`
[rad], `sensing_dropout`, `sensing_delay` [physics steps] and `actuator_tau` [s] (the
configuration table below), or a scenario file's `[sensing]` table (`range_std`, `bearing_std`,
`dropout`, `delay`) and `[actuator]` table (`tau`), set them; a keyword that is set replaces the
table, as every world feature that the configuration sets (target motion, obstacles, schedule,
sensing, actuator) replaces the scenario's. Each observer perceives its neighbours and the
target through its own noisy, lossy, delayed measurements (the engine's `perturbations::sensing`
docs); the law and the observation read that picture, while the reward, the metrics, the safety
filter and the collision test use the true state. Under the actuator lag the applied
acceleration follows the command as da/dt = (a_cmd - a) / tau, solved exactly over each physics
step (the engine's `perturbations::actuator` docs). The draws come from a sensing stream of
their own, so the episode's start is that of the run without them.

**With SuperSuit** (tested in `tests/test_supersuit.py`; SuperSuit 3.11):

| `on_collision` | `to_vec_env` alone | `black_death_v3`, then `to_vec_env` | `EncircleVecEnv` |
|---|---|---|---|
| `"terminate"` (default) | fails: agents leave mid-episode | works | works (its own black death) |
| `"end"` | works | works | works |
| `"penalize"` | works | works | works |

(`to_vec_env` is SuperSuit's `pettingzoo_env_to_vec_env_v1`, `EncircleVecEnv` is
`encircle.sb3.EncircleVecEnv`.)

SuperSuit 3.11's `black_death_v3` reports an episode done only when every agent is terminated
*and* truncated (fixed upstream in SuperSuit PR 265, not yet released), so through it an
episode ends one step late: after its last real step comes one step of zero observations and
zero rewards, reported as terminated (never as a time-limit truncation, so PPO does not
bootstrap there). `EncircleVecEnv` ends episodes on time and reports truncation, and is faster.
The recipe of PettingZoo's SB3 tutorial:

```python
import supersuit as ss
from stable_baselines3 import PPO
import encircle

env = ss.black_death_v3(encircle.parallel_env())
env = ss.pettingzoo_env_to_vec_env_v1(env)
env = ss.concat_vec_envs_v1(env, 4, num_cpus=1, base_class="stable_baselines3")
PPO("MlpPolicy", env).learn(100_000)  # no seed=: SuperSuit's SB3 wrapper has no seed()
```

**Arguments** (keyword-only): `render_mode` (None, "rgb_array" or "human"; "human" needs an
interactive matplotlib backend and warns `encircle.RenderWarning` once on another), `config` (an
`encircle.EnvConfig`), and the keywords of `EnvConfig`, which change `config`; unknown keywords
are errors that list these. `None` for a keyword means its default. The single-agent Gymnasium
environment also takes `learner` (the index of the learning pursuer, default 0).

{ARGUMENTS}

**Infos** per pursuer, at reset and at every step (the same keys, the engine's per-pursuer
outputs of its table, `EnvBatch.output_names("info")`). At reset they hold what the reset
leaves: 0 and False for what a decision writes, `min_distance` inf (no pair came near) and
`law_accel` the law's command at the start.

{INFOS}

**Snapshots.** `env.state_dict()` returns the environment mid-episode as a dict (the engine's
bytes under `"engine"`: pursuer states, clock, step counters, the agents still in the episode,
the position of the random stream, the metrics accumulators, the last outputs, the
configuration; a versioned format) and `env.load_state_dict(d)` puts an environment of the same
configuration back into it: from there both give the same observations, rewards, terminations,
truncations and infos, bit for bit. `pickle` and `copy.deepcopy` keep the episode the same way
(not, as `EzPickle` alone does, a fresh environment). A dict that does not fit (another
configuration, another format version, corrupt bytes) raises `encircle.SnapshotError` naming
what differs. One environment may be used by one thread at a time; a call from a second thread
during a step raises `encircle.ConcurrentUseError`.

**Version history**

- v1 (encircle 0.3): `control` defaults to `"residual"` (was `"analytic"`, under which a
  learner's actions were silently ignored): a zero action is still the paper's law, but every
  pursuer now needs an action. Reset infos carry the step infos' keys; `state_space`,
  `observation_spaces` and `action_spaces`; stepping a finished episode with no actions returns
  empty dicts (SuperSuit's `black_death_v3` does that). The observation space has the bounds
  of the observation table (e_i / r_d up to the largest float32) instead of +-inf;
  `state_dict()` / `load_state_dict()`, and pickling that keeps the episode; observations,
  actions and rewards are those of v0.
- v0: initial release. Since encircle 0.2 configured through `EnvConfig` (the same keywords),
  with the near-miss term computed (earlier releases accepted `proximity_weight` and ignored
  it), a `saturated` info, and `min_distance` inf when no pair came near.
"""


def infos_list() -> str:
    """One markdown line per info of an agent, from the engine's docstrings (the core's output
    table), without their "(E, n)" shape."""
    return "\n".join(
        f"- `{name}`: {getattr(_native.EnvBatch, name).__doc__.split(') ', 1)[1]}"
        for name in _native.EnvBatch.output_names("info")
    )


def page() -> str:
    """The environment page in markdown, with the schema's argument table and the infos of the
    output table."""
    return _PAGE.replace("{ARGUMENTS}", fields_table()).replace("{INFOS}", infos_list())


def main(argv: list[str] | None = None) -> int:
    """``python -m encircle.envs.page [PATH]``: writes the page to PATH (default stdout)."""
    args = sys.argv[1:] if argv is None else argv
    if args:
        Path(args[0]).write_text(page(), encoding="utf-8")
    else:
        sys.stdout.write(page())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
