"""sim_robot: the simulated range-sensing robot (the true system)."""
