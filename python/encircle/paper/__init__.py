"""The paper study: the reproduction of Ranjan, Sinha and Cao (2024) with its sweeps, tables
and figures (:mod:`~encircle.paper.study`, :mod:`~encircle.paper.figures`), and the search for
initial conditions that reproduce the paper's final orderings
(:mod:`~encircle.paper.initial_search`)."""
