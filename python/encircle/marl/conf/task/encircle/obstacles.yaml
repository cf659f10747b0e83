# encircle/obstacles: six pursuers from the random annulus among three discs of 10 m drawn at
# every reset, crossing the desired circle at v / 2 (docs/environment.md; EnvConfig keywords).
scenario: random-annulus
n_pursuers: 6
obstacles: {count: 3, radius: 10.0, speed: 0.5, motion: line}
