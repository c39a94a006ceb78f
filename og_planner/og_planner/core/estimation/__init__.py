"""Layer 2 of the core: estimating the state from measurements (imports :mod:`..models`).

* :mod:`.ekf` — :class:`~.ekf.BeliefEKF`, the filter of the tracker and of the Monte Carlo
  (filterpy's predict and Joseph-form update; the Mahalanobis gate);
* :mod:`.filters` — the choice of measurement update (EKF, iterated EKF, SLR);
* :mod:`.regression` — the statistical linear regression of a measurement model and its
  quadrature rules (shared with the ``lin_aware`` objective);
* :mod:`.consistency` — NEES, NIS quantiles, the mean-NEES band and the consistency
  monitor and verdict of an execution;
* :mod:`.plausibility` — the physical plausibility of a measurement value.
"""
