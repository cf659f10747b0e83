"""Learning: experiment files (:mod:`~encircle.learning.experiment`), PPO training
(:mod:`~encircle.learning.training`), saved policies (:mod:`~encircle.learning.policy`), the
Monte Carlo evaluation of controllers (:mod:`~encircle.learning.evaluation`), sweeps on Ray
Tune (:mod:`~encircle.learning.sweep`) and statistics over seeds
(:mod:`~encircle.learning.aggregate`)."""
