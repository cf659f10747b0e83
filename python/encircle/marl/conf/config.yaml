# The Hydra configuration of `python -m encircle.marl.run`: BenchMARL's own (benchmarl/conf,
# found through the search path) with the encircle tasks of conf/task/encircle beside it.
defaults:
  - experiment: base_experiment
  - algorithm: ???
  - task: ???
  - model: layers/mlp
  - model@critic_model: layers/mlp
  - _self_

hydra:
  searchpath:
    - pkg://benchmarl/conf

seed: 0
