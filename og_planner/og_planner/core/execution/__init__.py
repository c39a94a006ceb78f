"""Layer 4 of the core: executing a plan (imports the layers below).

* :mod:`.lqg` — the LQG controller of the T-LQG tracker;
* :mod:`.closed_loop` — the closed-loop step (control, predict, update) of N runs at once;
  the tracker node runs a batch of one, the Monte Carlo thousands;
* :mod:`.replan_policy`, :mod:`.replanning` — when to replan and the loop that does;
* :mod:`.simulation` — the true system (shared by ``sim_robot`` and the Monte Carlo);
* :mod:`.run` — N offline closed-loop executions of a plan (the Monte Carlo's runs).
"""
