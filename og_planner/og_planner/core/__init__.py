"""Pure-Python planning core of og_planner (no ROS: numpy, scipy, filterpy, PyYAML, tqdm).

Implements Rafieisakhaei, Chakravorty & Kumar, "On the Use of the
Observability Gramian for Partially Observed Robotic Path Planning Problems":

* :mod:`.motion_model`, :mod:`.observation_model` - models and analytic
  Jacobians (Sections II-III);
* :mod:`.problem` - Problems 2/3 data and validation;
* :mod:`.riccati` - Kalman update and covariance evolution, eq. (riccati);
* :mod:`.gramian` - eq. (OG), eq. (SFIM) and the six OG measures;
* :mod:`.objectives` - T-LQG / OG / SFIM / ``lin_aware`` objectives with adjoint gradients,
  and the one check of objective/measure names (:func:`.objectives.check_objective`);
* :mod:`.lin_aware` - the linearization-aware objective: measurement information over the
  closed-loop spread of the true state (``docs/LINEARIZATION_AWARE.md``);
* :mod:`.hessian` - the exact T-LQG Hessian (second-order adjoint) of the interior point;
* :mod:`.optimizer` - Problems 2 and 3 (interior-point Newton with the exact
  T-LQG Hessian, :mod:`.ipm`; SLSQP with exact gradients otherwise);
* :mod:`.lqg` - LQR gains and the LQG controller of the T-LQG tracker (and its default
  weights);
* :mod:`.ekf` - the tracker's EKF (filterpy's predict and Joseph-form update), with the
  iterated EKF and the statistically linearized update as options;
* :mod:`.consistency` - NEES, the NIS gate quantile, the mean-NEES band, and the
  consistency monitor and verdict of an execution;
* :mod:`.closed_loop` - the closed-loop step (control, then EKF predict and update) that
  the tracker node and the Monte Carlo both run;
* :mod:`.replanning` - that loop replanning from the belief (replanner, events;
  :mod:`.replan_policy`: the policy and its trigger);
* :mod:`.execution` - one offline execution of a plan (a Monte-Carlo run, :class:`RunTrace`);
* :mod:`.checks` - the shared finite-array input checks;
* :mod:`.simulation` - the true system (shared by sim_robot_node and the Monte Carlo);
* :mod:`.monte_carlo` - N closed-loop executions of a plan and their statistics;
* :mod:`.promise` - executed against planned: the verdict "promise kept" per plan and filter;
* :mod:`.scenarios` - the paper's Section V scenarios.
"""

from .errors import ObservationSingularityError, ProblemError
from .gramian import (
    MEASURES,
    all_measures,
    gramian_measure,
    is_singular,
    measure_value_and_gradient,
    observability_gramian,
    sfim,
)
from .lqg import clip_control, lqg_control, lqr_gains
from .motion_model import MOTION_MODELS, MotionModel, SingleIntegrator, Unicycle, make_motion_model
from .observation_model import OBSERVATION_KINDS, ObservationModel, make_observation_model
from .problem import PlanningProblem, controls_from_path, straight_line_controls
from .riccati import CovarianceEvolution, covariance_evolution, kalman_update, rollout, tlqg_cost
from .scenarios import SCENARIOS, list_scenarios, load_problem_file, load_scenario
from .objectives import OBJECTIVES, PlanFunctions
from .optimizer import STATUSES, Evaluation, PlanResult, evaluate, plan

__all__ = [
    "ProblemError",
    "ObservationSingularityError",
    "MotionModel",
    "SingleIntegrator",
    "Unicycle",
    "make_motion_model",
    "MOTION_MODELS",
    "ObservationModel",
    "make_observation_model",
    "OBSERVATION_KINDS",
    "PlanningProblem",
    "straight_line_controls",
    "controls_from_path",
    "rollout",
    "kalman_update",
    "CovarianceEvolution",
    "covariance_evolution",
    "tlqg_cost",
    "observability_gramian",
    "sfim",
    "MEASURES",
    "gramian_measure",
    "all_measures",
    "measure_value_and_gradient",
    "is_singular",
    "lqr_gains",
    "clip_control",
    "lqg_control",
    "SCENARIOS",
    "load_scenario",
    "list_scenarios",
    "load_problem_file",
    "OBJECTIVES",
    "PlanFunctions",
    "STATUSES",
    "PlanResult",
    "Evaluation",
    "plan",
    "evaluate",
]
