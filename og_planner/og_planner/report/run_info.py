"""The run-info record: what ``og-demo`` writes into the bag for ``og-report``.

:func:`make_run_info` builds the JSON text published on :data:`RUN_INFO_TOPIC`
(``std_msgs/String``): scenario, seeds, Monte-Carlo runs, LQR weights and the solver
statistics of each plan; :func:`parse_run_info` reads and checks it back.
"""
from __future__ import annotations

import json
from typing import Any, Dict, Mapping, Optional, Sequence

from og_planner.core.planning.feedback import DEFAULT_LQR_CONTROL_WEIGHT, DEFAULT_LQR_STATE_WEIGHT
from og_planner.core.evaluation.monte_carlo import DEFAULT_RUNS
from og_planner.report.records import ReportError
from og_planner.report.summary import clean

__all__ = ['RUN_INFO_FORMAT', 'RUN_INFO_TOPIC', 'RUN_INFO_TYPE', 'make_run_info',
           'parse_run_info']

#: The run-info record ``og-demo`` publishes for ``og-report``: topic and type.
RUN_INFO_TOPIC = 'run_info'
RUN_INFO_TYPE = 'std_msgs/msg/String'
RUN_INFO_FORMAT = 'og_planner/run_info'


def make_run_info(scenario: str, plans: Sequence[Mapping[str, Any]],
                  execution_seed: Optional[int], monte_carlo_runs: int = DEFAULT_RUNS,
                  monte_carlo_seed: int = 0,
                  lqr_state_weight: Sequence[float] = DEFAULT_LQR_STATE_WEIGHT,
                  lqr_control_weight: Sequence[float] = DEFAULT_LQR_CONTROL_WEIGHT,
                  **extra: Any) -> str:
    """Return the JSON text ``og-demo`` publishes on :data:`RUN_INFO_TOPIC` (``std_msgs/String``).

    Parameters
    ----------
    scenario : str
        Scenario name (claims are looked up by it).
    plans : sequence of mapping
        One entry per plan, in the order of the ``planned_trajectory`` messages: ``label``,
        ``objective``, ``measure``, ``status`` (the Plan response's ``solver_status``),
        ``iterations``, ``solve_time`` [s], ``objective_value``, ``message``, ``executed``
        (bool: was it sent to ``execute``; executions are matched to plans in this order),
        ``execution_seed`` (the ``reset_robot`` seed before it), ``execution_message``,
        ``plan_id`` (its ``BeliefTrajectory.plan_id``: og-report then matches the entry to
        the plan by it, whatever the order).
    execution_seed : int or None
        Default reset seed of the executions.
    monte_carlo_runs, monte_carlo_seed : int
        What ``og-report`` re-runs.
    lqr_state_weight, lqr_control_weight : sequence of float
        The tracker's parameters during the run.
    **extra
        Anything else worth keeping (``params_file``, ``simulate_noise``, versions).

    Returns
    -------
    str
        ``{"format": "og_planner/run_info", "version": 1, "scenario": ..., "execution_seed":
        ..., "monte_carlo": {"runs": ..., "seed": ...}, "lqr_state_weight": [...],
        "lqr_control_weight": [...], "plans": [...], ...}``.
    """
    data = {'format': RUN_INFO_FORMAT, 'version': 1, 'scenario': scenario,
            'execution_seed': execution_seed,
            'monte_carlo': {'runs': int(monte_carlo_runs), 'seed': int(monte_carlo_seed)},
            'lqr_state_weight': [float(v) for v in lqr_state_weight],
            'lqr_control_weight': [float(v) for v in lqr_control_weight],
            'plans': [dict(p) for p in plans], **extra}
    return json.dumps(clean(data))


def parse_run_info(text: str) -> Dict[str, Any]:
    """Parse and check a run-info JSON text (:func:`make_run_info`).

    Raises
    ------
    ReportError
        Not JSON, not an object, another format, or a field of the wrong type (named).
    """
    try:
        data = json.loads(text)
    except (json.JSONDecodeError, TypeError) as exc:
        raise ReportError(f'run_info is not JSON ({exc})') from None
    if not isinstance(data, dict):
        raise ReportError('run_info: expected a JSON object')
    if data.get('format', RUN_INFO_FORMAT) != RUN_INFO_FORMAT:
        raise ReportError(f'run_info: format {data.get("format")!r}, expected '
                          f'{RUN_INFO_FORMAT!r}')
    mc = data.get('monte_carlo', {})
    checks = [('scenario', data.get('scenario', ''), str),
              ('monte_carlo', mc, dict),
              ('monte_carlo.runs',
               mc.get('runs', DEFAULT_RUNS) if isinstance(mc, dict) else 0, int),
              ('monte_carlo.seed', mc.get('seed', 0) if isinstance(mc, dict) else 0, int),
              ('plans', data.get('plans', []), list),
              ('lqr_state_weight', data.get('lqr_state_weight', [1.0]), list),
              ('lqr_control_weight', data.get('lqr_control_weight', [1.0]), list)]
    for name, value, kind in checks:
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise ReportError(f'run_info: {name} = {value!r} is not a {kind.__name__}')
    seed = data.get('execution_seed')
    if seed is not None and (not isinstance(seed, int) or isinstance(seed, bool)):
        raise ReportError(f'run_info: execution_seed = {seed!r} is not an integer')
    for i, plan in enumerate(data.get('plans', [])):
        if not isinstance(plan, dict):
            raise ReportError(f'run_info: plans[{i}] = {plan!r} is not an object')
        if not isinstance(plan.get('plan_id', ''), str):
            raise ReportError(f'run_info: plans[{i}].plan_id = {plan["plan_id"]!r} is not a '
                              'string')
    return data
