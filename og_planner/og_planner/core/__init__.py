"""The planning core of og_planner: pure Python (numpy, scipy, filterpy, PyYAML), no ROS.

Implements and extends Rafieisakhaei, Chakravorty & Kumar, "On the Use of the Observability
Gramian for Partially Observed Robotic Path Planning Problems" (CDC 2017), in five layers.
A module imports only from its own layer and the layers below it (checked by
``og_planner/test/test_layers.py``); every name is imported from the module that defines it.

1. :mod:`.models` — the problem: motion and observation models with their Jacobians
   (Sections II–III), Problems 2/3 and their validation, the scenarios, errors, geometry.
2. :mod:`.estimation` — the filters (EKF, iterated EKF, statistically linearized update),
   the statistical linear regression and its quadrature rules, consistency statistics and
   the verdict of an execution, measurement plausibility.
3. :mod:`.planning` — the Riccati belief evolution (eq. riccati), the Gramian and its
   measures (eqs. OG, SFIM), the objectives (T-LQG, OG/SFIM measures, ``lin_aware``) with
   their derivatives, the LQR feedback the plans assume, the solvers and the plan result.
4. :mod:`.execution` — LQG tracking along a plan, the closed-loop step, replanning and its
   policy, the simulated true system, one offline execution.
5. :mod:`.evaluation` — the Monte Carlo of a plan and the promise verdict.
"""
