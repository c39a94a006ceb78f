"""Layer 3 of the core: the plans (imports :mod:`..models` and :mod:`..estimation`).

* :mod:`.riccati` — the Kalman update and covariance evolution (paper eq. riccati), the
  T-LQG cost;
* :mod:`.gramian` — the observability Gramian (eq. OG), the SFIM (eq. SFIM), their measures;
* :mod:`.feedback` — the LQR gains along a nominal path that every plan assumes;
* :mod:`.objectives` — T-LQG, OG/SFIM measures and ``lin_aware`` with adjoint gradients;
  :mod:`.lin_aware`, :mod:`.hessian`, :mod:`.quasi_newton` — the linearization-aware
  objective, the exact T-LQG Hessian and the SR1 correction;
* :mod:`.optimizer` — Problems 2 and 3: check, choose a solver (:mod:`.ipm`,
  :mod:`.stagewise`, SLSQP), solve, and the result (:mod:`.plan_result`).
"""
