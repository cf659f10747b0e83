# encircle/random_annulus_6: keywords of encircle.EnvConfig (docs/environment.md); anything left
# out keeps its default (residual control on the paper's law, 120 s episodes of 0.25 s decisions).
scenario: random-annulus
n_pursuers: 6
