"""Every objective plans on the diff-drive scenarios (unicycle; range, range + bearing).

Pure core, no ROS. The planning times are in the planning stream's report, not here; this
checks that each objective returns a feasible plan whose covariances come from the
Riccati recursion with the heading column, and that the linearization-aware plan promises
more error than the nominal linearization of the same path (the spread only removes
information).
"""

import numpy as np
import pytest

from og_planner.core.models.scenarios import load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import evaluate
from og_planner.core.planning.riccati import covariance_evolution

SCENARIOS = ["diff_drive_range", "diff_drive_range_bearing"]
OBJECTIVES = [("og", "condition_number"), ("sfim", "condition_number"), ("tlqg", None),
              ("lin_aware", None)]


@pytest.fixture(scope="module", params=SCENARIOS)
def scenario(request):
    p = load_scenario(request.param).validate()
    return p, evaluate(p, p.initial_guess())


@pytest.mark.parametrize("objective,measure", OBJECTIVES)
def test_every_objective_plans(scenario, objective, measure):
    p, initial = scenario
    assert np.isfinite(initial.sum_trace) and initial.sum_trace > 0.0
    settings = PlanSettings(objective, measure)
    r = plan(p, settings)
    # og / sfim: the condition number of the 3 x 3 Gramian can take SLSQP all its iterations
    # (then the last iterate, nearly feasible)
    allowed = ("converged",) if objective in ("tlqg", "lin_aware") else (
        "converged", "iteration_limit")
    assert r.status in allowed, r.message
    tol = settings.feas_tol if r.status == "converged" else 1e-3
    assert r.constraint_violation <= tol, r.constraint_violation
    motion, obs = p.motion(), p.observation()
    ev = covariance_evolution(motion, obs, r.states, r.controls, p.initial_covariance,
                              p.process_noise, form="joseph")
    assert r.sum_trace == pytest.approx(ev.sum_trace, rel=1e-9)
    assert r.planned_P.shape == (p.horizon + 1, 3, 3)
    assert np.all(np.isfinite(r.planned_P))
    if objective in ("tlqg", "lin_aware"):
        assert r.sum_trace < initial.sum_trace
    if objective == "lin_aware":
        assert r.sum_trace < r.planned_sum_trace < 1.1 * r.sum_trace
