"""Planner sweeps on Dask distributed (``og-bench``): tasks, results table, runner, report."""
