"""Layer 5 of the core: does a plan hold in execution (imports the layers below).

* :mod:`.monte_carlo` — N closed-loop executions of a plan and their statistics;
* :mod:`.promise` — executed against planned: the verdict "promise kept" per plan and filter;
* :mod:`.seed_blocks` — a Monte Carlo's interval against independent seed blocks (heavy tails).
"""
