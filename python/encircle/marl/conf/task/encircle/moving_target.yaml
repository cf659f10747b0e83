# encircle/moving_target: six pursuers from the random annulus about a target moving at 0.2 v
# (docs/moving-target.md), which each pursuer observes (encircle.EnvConfig keywords).
scenario: random-annulus
n_pursuers: 6
target_motion: {kind: constant-velocity, speed: 0.2}
observe_target_velocity: true
