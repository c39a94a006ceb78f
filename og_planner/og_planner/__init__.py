"""og_planner: planning under observation uncertainty (OG, SFIM, T-LQG)."""
