"""Run reports: planned vs executed covariance, Monte Carlo, the paper's claims, figures.

From a plain-data :class:`RunRecord` (per plan: label, objective, measure, solver status,
iterations, solve time, the planned states / controls / ``P^+`` and the filter they
assume, the executed beliefs and the ground truth when there are any, and the Monte Carlo
with each filter and its promise verdict; the scenario, its
problem and the seeds) :func:`write_report` writes into one folder ``summary.json`` (every
number of the report and everything needed to redraw each figure), ``report.md`` and the
figures :data:`FIGURES`.

Modules, one concept each:

- :mod:`~og_planner.report.records` — the run and plan records (plain data), the Monte
  Carlo of a record.
- :mod:`~og_planner.report.bag_reader` — a recorded bag into a record: read → match →
  evaluate.
- :mod:`~og_planner.report.bag_read` — reading a bag (never writing into it; an unfinished
  one from a repaired copy), decoded into plain data.
- :mod:`~og_planner.report.bag_matching` — a bag's plans matched to run info, its
  executions to the plans: the run record.
- :mod:`~og_planner.report.bag_executions` — a bag's executions matched to their plans:
  by the ids of the tracker's ``execution_events``, else (older bags) in order.
- :mod:`~og_planner.report.run_info` — the run-info record ``og-demo`` writes into the bag.
- :mod:`~og_planner.report.claims` — the paper's Section V claims and their verdicts.
- :mod:`~og_planner.report.summary` — a record as JSON-able data (``summary.json``).
- :mod:`~og_planner.report.figures` — the figures, drawn from the summary.
- :mod:`~og_planner.report.markdown` — ``report.md`` and the top-level overview.
- :mod:`~og_planner.report.writer` — a report folder.
- :mod:`~og_planner.report.experiments` — the offline runs of ``og-report-all``.
- :mod:`~og_planner.report.cli` — ``og-report`` and ``og-report-all``.

No rclpy import here; matplotlib draws with the Agg canvas (no display needed). Reading a
bag needs the sourced workspace (message definitions, :mod:`og_planner.ros.conversions`).
"""
