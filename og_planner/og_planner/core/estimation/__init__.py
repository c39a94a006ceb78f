"""Layer 2 of the core: estimating the state from measurements (imports :mod:`..models`).

* :mod:`.ekf` — :class:`~.ekf.BeliefBatch`, the filters of N runs at once (predict, the
  Mahalanobis gate, the update, each run's status), and :class:`~.ekf.BeliefEKF`, the
  tracker's, a batch of one;
* :mod:`.filters` — the choice of measurement update and the updates on stacks of runs
  (EKF, iterated EKF, SLR);
* :mod:`.regression` — the statistical linear regression of a measurement model and its
  quadrature rules (shared with the ``lin_aware`` objective);
* :mod:`.consistency` — NEES, NIS quantiles, the mean-NEES band and the consistency
  monitor and verdicts of N executions;
* :mod:`.plausibility` — the physical plausibility of a measurement value.
"""
