"""Layer 1 of the core: what a planning problem is (imports numpy, scipy and PyYAML only).

* :mod:`.errors` — :class:`~.errors.ProblemError`, the one error of bad input;
* :mod:`.checks` — finite-array input checks;
* :mod:`.motion_model`, :mod:`.observation_model` — ``f, A, B, G, Q`` and ``h, H, M, R``
  (paper Sections II–III);
* :mod:`.problem` — Problems 2/3 (:class:`~.problem.PlanningProblem`) and their validation;
* :mod:`.scenarios` — the paper's Section V scenarios and problem files
  (``scenario_files/``);
* :mod:`.geometry` — covariance ellipses and planar quaternions.
"""
