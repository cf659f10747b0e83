# encircle/random_annulus_12: twelve pursuers from the random annulus (encircle.EnvConfig keywords).
scenario: random-annulus
n_pursuers: 12
