"""The tasks of a planner sweep and the pure functions that run them (issue 18, ``og-bench``).

A sweep is scenarios × planners × filters × replanning modes × Monte-Carlo runs. Its unit of
work is a :class:`SweepTask`:

* a **plan task** (``filter`` and ``replan`` empty): plan one scenario with one planner of
  :data:`PLANNERS` (``initial`` is the problem's initial guess evaluated), with
  :func:`make_plan` (the solver settings of ``og-report-all``'s plans, with a per-plan
  time limit);
* a **Monte-Carlo task**: execute that plan ``runs`` times in closed loop with one filter and
  one replanning mode (:func:`~og_planner.core.evaluation.monte_carlo.monte_carlo`, in the
  worker's process: ``MonteCarloSettings.workers = 1``, no nested process pool). It takes the
  plan task's result line as its argument, so that each plan is made once.

Both functions (:func:`run_plan_task`, :func:`run_mc_task`) are pure functions of the task
and of the plan line: the Monte-Carlo seed comes from the task's scenario, runs and base seed
through a hash (:func:`derive_seed`, SHA-256 of a string), never from the order of the tasks
or the worker that runs them, so a sweep gives the same numbers with 1 or N workers. Every
plan and filter of a scenario gets the same seed (common random numbers, as in
``og-report-all``: the comparison between planners sees the same noise). Each returns one
JSON-able result line (:mod:`og_planner.sweep.results`); an exception becomes a line with
``status: failed`` and its message, never an exception out of the task.

No rclpy here (the planning core, the report's pure helpers).
"""
from __future__ import annotations

import hashlib
import time
import traceback
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from og_planner.core.evaluation.monte_carlo import MonteCarloSettings, monte_carlo
from og_planner.core.evaluation.promise import promise_verdict
from og_planner.core.execution.run import ExecutionSettings
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import PlanningProblem
from og_planner.core.models.scenario_library import KINDS, LIBRARY, generate, library_kind
from og_planner.core.models.scenarios import SCENARIOS, load_scenario
from og_planner.core.planning.optimizer import PlanSettings, plan
from og_planner.core.planning.plan_result import PlanResult, evaluate
from og_planner.report.records import REPLAN_POLICIES
from og_planner.report.summary import clean

__all__ = ['PLANNERS', 'PLAN_FILTERS', 'FILTERS', 'GENERATED_PREFIX', 'PLAN_MAX_ITERATIONS',
           'PLAN_TIME_LIMIT', 'REPLAN_MODES', 'SCENARIO_SETS', 'SweepTask', 'derive_seed',
           'failed_line', 'generated_name', 'load_sweep_problem', 'make_plan',
           'plan_from_line', 'run_mc_task', 'run_plan_task', 'scenario_kind', 'scenario_names',
           'sweep_tasks']

#: The planners of a sweep: name -> (objective, Gramian measure); ``initial`` is evaluated.
#: ``mirror_aware`` (issue 22, :mod:`og_planner.core.planning.mirror`) is ``lin_aware`` plus
#: the mirror term where range beacons on a line leave a mirror hypothesis, and equals
#: ``lin_aware`` elsewhere.
PLANNERS: Dict[str, Tuple[str, str]] = {
    'initial': ('initial', ''), 'og': ('og', 'condition_number'),
    'sfim': ('sfim', 'condition_number'), 'tlqg': ('tlqg', ''), 'lin_aware': ('lin_aware', ''),
    'mirror_aware': ('mirror_aware', ''),
}

#: Solver iterations of a plan (the default of ``og-report-all``'s plans).
PLAN_MAX_ITERATIONS = 200

#: Default per-plan time limit [s] (``--plan-time-limit``; ``PlanSettings.time_limit``).
PLAN_TIME_LIMIT = 30.0

#: Filters every plan is executed with by default (``--filters``).
FILTERS: Tuple[str, ...] = ('ekf', 'iekf')

#: Filters a planner's plans are executed with besides ``--filters``: the filter its promise
#: assumes when that is not the EKF (``PlanResult.filter``: the SLR filter for lin_aware and
#: mirror_aware, whose promise is lin_aware's covariances).
PLAN_FILTERS: Dict[str, Tuple[str, ...]] = {'lin_aware': ('slr',), 'mirror_aware': ('slr',)}

#: Replanning modes: ``none`` (follow the plan) and the report's policies
#: (:data:`og_planner.report.records.REPLAN_POLICIES`).
REPLAN_MODES: Tuple[str, ...] = ('none',) + tuple(REPLAN_POLICIES)


#: Named scenario selections of ``--scenarios``: the bundled scenarios, the library, both.
SCENARIO_SETS: Dict[str, Tuple[str, ...]] = {
    'all': SCENARIOS, 'library': LIBRARY, 'everything': SCENARIOS + LIBRARY}


def scenario_names(selection: str) -> List[str]:
    """Return the scenarios of a ``--scenarios`` value: the one place scenarios are listed.

    A key of :data:`SCENARIO_SETS`: ``all`` (the bundled scenarios,
    :data:`~og_planner.core.models.scenarios.SCENARIOS`), ``library`` (the scenario library,
    :data:`~og_planner.core.models.scenario_library.LIBRARY`) or ``everything`` (both);
    otherwise a comma-separated list of names, problem files, generated problems
    ``generated:<kind>:<seed>`` or set names (``library,generated:room:101``). Each name is
    loaded by :func:`load_sweep_problem`.

    Raises
    ------
    ProblemError
        An empty selection.
    """
    text = str(selection).strip()
    if text in SCENARIO_SETS:
        return list(SCENARIO_SETS[text])
    names = []
    for part in (s.strip() for s in text.split(',') if s.strip()):
        names += list(SCENARIO_SETS[part]) if part in SCENARIO_SETS else [part]
    if not names:
        raise ProblemError.for_field('scenarios', selection, 'names no scenario')
    return list(dict.fromkeys(names))


#: Prefix of a generated (held-out) problem's name: ``generated:<kind>:<seed>``.
GENERATED_PREFIX = 'generated'


def generated_name(name: str) -> Optional[Tuple[str, int]]:
    """Return ``(kind, seed)`` of ``generated:<kind>:<seed>``, None for any other name.

    Raises
    ------
    ProblemError
        A ``generated:`` name whose kind is not one of
        :data:`~og_planner.core.models.scenario_library.KINDS` or whose seed is not an
        integer >= 0.
    """
    parts = str(name).split(':')
    if parts[0] != GENERATED_PREFIX:
        return None
    if len(parts) != 3 or parts[1] not in KINDS or not parts[2].isdigit():
        raise ProblemError.for_field('scenarios', name, f'expected {GENERATED_PREFIX}:KIND:SEED '
                                     f'with KIND one of {KINDS} and SEED an integer >= 0')
    return parts[1], int(parts[2])


def load_sweep_problem(name: str) -> PlanningProblem:
    """Load and validate a sweep's scenario.

    A bundled scenario or library problem name, a problem file, or a generated (held-out)
    problem ``generated:<kind>:<seed>``
    (:func:`~og_planner.core.models.scenario_library.generate` of that kind and seed,
    default options: deterministic, the same on every worker).
    """
    gen = generated_name(name)
    if gen is not None:
        return generate(*gen).validate()
    return load_scenario(name).validate()


def scenario_kind(name: str) -> str:
    """Return a scenario's group for the report: its library kind, else ``bundled``.

    ``generated:<kind>:<seed>`` and library problems
    (:func:`~og_planner.core.models.scenario_library.library_kind`) give their kind
    (``room``, ``corridor``, ...); the bundled scenarios and problem files ``bundled``.
    """
    gen = generated_name(name)
    if gen is not None:
        return gen[0]
    return library_kind(name) if name in LIBRARY else 'bundled'


def derive_seed(text: str) -> int:
    """Return a seed in ``[0, 2**31)`` from a string (SHA-256; the same on every machine)."""
    return int.from_bytes(hashlib.sha256(text.encode('utf-8')).digest()[:4], 'big') >> 1


@dataclass(frozen=True)
class SweepTask:
    """One task of a sweep: a plan (``filter == ''``) or a Monte Carlo of that plan.

    Attributes
    ----------
    scenario : str
        A scenario name of :func:`scenario_names`.
    planner : str
        A key of :data:`PLANNERS`.
    filter : str
        ``''`` for the plan task; else the Monte Carlo's filter (``ekf``, ``iekf``, ``slr``).
    replan : str
        ``''`` for the plan task; else one of :data:`REPLAN_MODES`.
    runs : int
        Monte-Carlo runs (0 for the plan task).
    seed : int
        The sweep's base seed (``--seed``; 0 for the plan task): the Monte Carlo's own seed
        is :attr:`mc_seed`.
    time_limit : float or None
        The plan's time limit [s] (``PlanSettings.time_limit``; None: none). It changes a
        plan that reaches it, so it is part of the keys of the plan and of its Monte Carlos
        (:attr:`limit_tag`), except for ``initial`` (evaluated, not solved).
    """

    scenario: str
    planner: str
    filter: str = ''
    replan: str = ''
    runs: int = 0
    seed: int = 0
    time_limit: Optional[float] = None

    @property
    def is_plan(self) -> bool:
        """Whether this is the plan task of its (scenario, planner)."""
        return not self.filter

    @property
    def limit_tag(self) -> str:
        """``/limit=<S>s`` when the plan has a time limit and is solved, else ``''``."""
        if self.time_limit is None or self.planner == 'initial':
            return ''
        return f'/limit={float(self.time_limit):g}s'

    @property
    def key(self) -> str:
        """The stable identity of the task (its results line's ``key``).

        ``plan/<scenario>/<planner>[/limit=<S>s]`` or
        ``mc/<scenario>/<planner>/<filter>/<replan>/runs=<runs>/seed=<seed>[/limit=<S>s]``
        (:attr:`limit_tag`: a resume with another time limit makes new keys, never mixes).
        """
        if self.is_plan:
            return f'plan/{self.scenario}/{self.planner}{self.limit_tag}'
        return (f'mc/{self.scenario}/{self.planner}/{self.filter}/{self.replan}/'
                f'runs={self.runs}/seed={self.seed}{self.limit_tag}')

    @property
    def plan_task(self) -> 'SweepTask':
        """The plan task this task depends on (itself for a plan task)."""
        return SweepTask(self.scenario, self.planner, time_limit=self.time_limit)

    @property
    def mc_seed(self) -> int:
        """The Monte Carlo's seed: :func:`derive_seed` of ``<scenario>/runs=<N>/seed=<s>``.

        The same for every planner, filter and replanning mode of a scenario (common random
        numbers); run ``i`` resets the robot with ``mc_seed + i``.
        """
        return derive_seed(f'{self.scenario}/runs={self.runs}/seed={self.seed}')


def sweep_tasks(scenarios: Sequence[str], planners: Sequence[str] = tuple(PLANNERS),
                filters: Sequence[str] = FILTERS, replan: Sequence[str] = ('none',),
                runs: int = 2000, seed: int = 0,
                time_limit: Optional[float] = PLAN_TIME_LIMIT) -> List[SweepTask]:
    """Return the tasks of a sweep: per (scenario, planner) its plan task, then its Monte Carlos.

    Each plan is executed with every filter of ``filters`` plus its own
    (:data:`PLAN_FILTERS`) and every mode of ``replan``. ``time_limit``: every plan's time
    limit [s] (None: none).

    Raises
    ------
    ProblemError
        An unknown planner or replanning mode, ``runs < 1`` / ``seed < 0``, or a time limit
        that is not a positive number.
    """
    for name in planners:
        if name not in PLANNERS:
            raise ProblemError.for_field('planners', name, f'expected some of {tuple(PLANNERS)}')
    for mode in replan:
        if mode not in REPLAN_MODES:
            raise ProblemError.for_field('replan', mode, f'expected some of {REPLAN_MODES}')
    if isinstance(runs, bool) or int(runs) != runs or runs < 1:
        raise ProblemError.for_field('runs', runs, 'must be an integer >= 1')
    if isinstance(seed, bool) or int(seed) != seed or seed < 0:
        raise ProblemError.for_field('seed', seed, 'must be an integer >= 0')
    if time_limit is not None:
        if isinstance(time_limit, bool) or not np.isfinite(float(time_limit)) \
                or float(time_limit) <= 0:
            raise ProblemError.for_field('plan_time_limit', time_limit,
                                         'must be a number of seconds > 0')
        time_limit = float(time_limit)
    tasks = []
    for scenario in dict.fromkeys(scenarios):
        for planner in dict.fromkeys(planners):
            tasks.append(SweepTask(scenario, planner, time_limit=time_limit))
            own = list(dict.fromkeys(list(filters) + list(PLAN_FILTERS.get(planner, ()))))
            for flt in own:
                for mode in dict.fromkeys(replan):
                    tasks.append(SweepTask(scenario, planner, flt, mode, int(runs), int(seed),
                                           time_limit))
    return tasks


def failed_line(task: SweepTask, exc: BaseException,
                t0: Optional[float] = None) -> Dict[str, Any]:
    """Return the result line of a task that raised ``exc`` (``status: failed``).

    Call it in the ``except`` block (the line keeps the traceback); ``t0``: the task's start
    (``time.perf_counter()``) for its ``elapsed``.
    """
    return {'key': task.key, 'kind': 'plan' if task.is_plan else 'mc', **_fields(task),
            'status': 'failed', 'message': f'{type(exc).__name__}: {exc}',
            'traceback': traceback.format_exc(limit=8),
            'elapsed': 0.0 if t0 is None else time.perf_counter() - t0}


def _fields(task: SweepTask) -> Dict[str, Any]:
    out: Dict[str, Any] = {'scenario': task.scenario, 'planner': task.planner}
    if task.limit_tag:
        out['time_limit'] = float(task.time_limit)
    if not task.is_plan:
        out.update(filter=task.filter, replan=task.replan, runs=task.runs, seed=task.seed,
                   mc_seed=task.mc_seed)
    return out


def make_plan(problem: PlanningProblem, planner: str,
              time_limit: Optional[float] = None) -> PlanResult:
    """Return the plan of ``planner`` for ``problem`` (``initial``: its initial guess evaluated).

    As ``og-report-all``'s plans (:func:`og_planner.report.experiments.plan_record`):
    :func:`~og_planner.core.planning.optimizer.plan` with ``PlanSettings(objective, measure,
    max_iterations=PLAN_MAX_ITERATIONS)``, here with ``time_limit`` too (a plan that reaches
    it has status ``time_limit`` and holds the solver's last strictly feasible / best
    feasible iterate, which is executed like the plan of any other status).

    Raises
    ------
    ProblemError
        The core has not this objective for the problem's models (the task is ``refused``).
    """
    objective, measure = PLANNERS[planner]
    if objective == 'initial':
        return evaluate(problem, problem.initial_guess())
    return plan(problem, PlanSettings(objective, measure or None,
                                      max_iterations=PLAN_MAX_ITERATIONS,
                                      time_limit=time_limit))


def run_plan_task(task: SweepTask) -> Dict[str, Any]:
    """Make the plan of a plan task and return its result line.

    The line holds the solver's statistics (``plan_status``: one of
    :data:`~og_planner.core.planning.plan_result.STATUSES` or ``evaluated``; ``iterations``,
    ``solve_time`` [s], ``objective_value``, ``sum_planned_trace`` = ``Σ_{t=1}^K tr P⁺_t``),
    the plan's own ``plan_filter``, the time limit it had (``time_limit``, when it has one),
    for a problem with obstacles the plan's ``min_clearance`` [m] (nominal path),
    ``obstacle_margin`` [m] (least chance-constraint value), ``collision_bound`` (per step
    t = 1..K, the planned bound on the collision probability), its maximum
    ``max_collision_bound`` and ``collision_probability`` (δ) (:class:`PlanResult`'s fields),
    and the plan itself (``states``, ``controls``, ``covariances`` as nested lists: JSON
    floats round-trip exactly, so a resumed sweep executes the same plan).
    ``status``: ``ok`` (whatever the solver's status, as in ``og-report-all``), ``refused``
    (the core has not this objective for the problem's models: no numbers) or ``failed``
    (an exception; ``message`` says which).
    """
    t0 = time.perf_counter()
    try:
        if task.planner not in PLANNERS:
            raise ProblemError.for_field('planner', task.planner,
                                         f'expected one of {tuple(PLANNERS)}')
        objective, _ = PLANNERS[task.planner]
        problem = load_sweep_problem(task.scenario)
        base = {'key': task.key, 'kind': 'plan', **_fields(task), 'objective': objective,
                'horizon': int(problem.horizon)}
        try:
            res = make_plan(problem, task.planner, task.time_limit)
        except ProblemError as exc:  # an objective the core has not for this problem
            return clean({**base, 'status': 'refused', 'message': str(exc),
                          'measure': PLANNERS[task.planner][1], 'plan_status': 'refused',
                          'plan_filter': ('slr' if objective in ('lin_aware', 'mirror_aware')
                                          else 'ekf'),
                          'elapsed': time.perf_counter() - t0})
        covs = res.planned_P
        finite = covs is not None and bool(np.all(np.isfinite(covs)))
        line = {**base, 'status': 'ok', 'message': str(res.message),
                'measure': res.measure or '', 'plan_status': res.status,
                'iterations': int(res.iterations), 'solve_time': float(res.solve_time),
                'objective_value': float(res.objective_value),
                'sum_planned_trace': (float(np.trace(covs, axis1=1, axis2=2)[1:].sum())
                                      if finite else None),
                'plan_filter': res.filter,
                'states': np.asarray(res.states).tolist() if finite else None,
                'controls': np.asarray(res.controls).tolist() if finite else None,
                'covariances': np.asarray(covs).tolist() if finite else None,
                **_obstacle_fields(problem, res), 'elapsed': time.perf_counter() - t0}
        return clean(line)
    except Exception as exc:  # a failed task is a result line, not a crash
        return failed_line(task, exc, t0)


def _obstacle_fields(problem: PlanningProblem, res: PlanResult) -> Dict[str, Any]:
    """Return the plan's obstacle fields for its line (``{}`` for a problem without obstacles)."""
    if not problem.obstacles:
        return {}
    bound = res.collision_bound
    return {'min_clearance': res.min_clearance, 'obstacle_margin': res.obstacle_margin,
            'max_collision_bound': (None if bound is None or np.size(bound) == 0
                                    else float(np.max(bound))),
            'collision_bound': None if bound is None else np.asarray(bound).tolist(),
            'collision_probability': (res.collision_probability
                                      if res.collision_probability is not None
                                      else float(problem.collision_probability))}


def plan_from_line(line: Dict[str, Any]) -> Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Return ``(states, controls, covariances)`` of a plan line, or None (no usable plan)."""
    if line.get('status') != 'ok' or line.get('covariances') is None:
        return None
    return (np.asarray(line['states'], dtype=float), np.asarray(line['controls'], dtype=float),
            np.asarray(line['covariances'], dtype=float))


def run_mc_task(task: SweepTask, plan_line: Dict[str, Any]) -> Dict[str, Any]:
    """Run the Monte Carlo of a task on the plan of ``plan_line`` and return its result line.

    ``runs`` closed-loop executions from seed :attr:`SweepTask.mc_seed`, with the task's
    filter, the tracker's default LQR weights, replanning per ``REPLAN_POLICIES[replan]``
    (with the plan's objective) unless ``none``, in this process (``workers = 1``). The line
    holds the Monte Carlo's :meth:`~og_planner.core.evaluation.monte_carlo.MonteCarloResult.summary`
    (with ``collision_fraction`` where the core gives it) and its promise verdict
    (:func:`~og_planner.core.evaluation.promise.promise_verdict`). ``status``: ``ok``,
    ``skipped`` (the plan task gave no plan: refused or failed) or ``failed``.
    """
    t0 = time.perf_counter()
    try:
        plan = plan_from_line(plan_line)
        if plan is None:
            return {'key': task.key, 'kind': 'mc', **_fields(task), 'status': 'skipped',
                    'message': f'no plan ({plan_line.get("status")}): '
                               f'{plan_line.get("message", "")}', 'elapsed': 0.0}
        objective = str(plan_line.get('objective') or PLANNERS[task.planner][0])
        measure = str(plan_line.get('measure') or '') or None
        if task.replan not in REPLAN_MODES:
            raise ProblemError.for_field('replan', task.replan, f'expected one of {REPLAN_MODES}')
        policy = None if task.replan == 'none' else REPLAN_POLICIES[task.replan]
        execution = ExecutionSettings(filter=task.filter, objective=objective, measure=measure,
                                      replan=policy)
        problem = load_sweep_problem(task.scenario)
        mc = monte_carlo(problem, *plan, MonteCarloSettings(
            runs=int(task.runs), seed=task.mc_seed, execution=execution, workers=1),
            label=task.key)
        line = {'key': task.key, 'kind': 'mc', **_fields(task), 'status': 'ok', 'message': '',
                'objective': objective, 'summary': mc.summary()}
        try:
            line['verdict'] = promise_verdict(mc, label=task.planner,
                                              objective=objective).to_dict()
        except ProblemError as exc:
            line['verdict'] = None
            line['message'] = f'no promise verdict: {exc}'
        line['elapsed'] = time.perf_counter() - t0
        return clean(line)
    except Exception as exc:  # a failed task is a result line, not a crash
        return failed_line(task, exc, t0)
