"""Is a Monte-Carlo interval a lucky draw? Independent seed blocks of the same cell.

A Monte Carlo of ``N`` runs from seed ``s`` (runs ``s .. s + N - 1``;
:func:`~og_planner.core.evaluation.monte_carlo.monte_carlo`) gives the executed
``m_0 = sum_{t=1}^K tr MSE_t`` and its 95 % percentile-bootstrap band ``[lo, hi]``
(:attr:`~og_planner.core.evaluation.monte_carlo.MonteCarloResult.sum_mse_trace_band`). When the
per-run error is heavy-tailed (a few runs whose filter loses the truth carry most of the
squared error), that band is set by whether such runs landed in the block: it under-covers.
:func:`check_seed_blocks` runs the same cell (problem, plan, execution settings) ``B`` more
times as blocks of the same size, block ``b = 1..B`` from seed ``s + N b`` (so no block
shares a run with another or with the main one, :func:`block_seeds`), and
:func:`assess_blocks` compares them with the band. The statistics, with ``s_{b,i}`` the
per-run summed squared error ``sum_{t=1}^K ||x_t - x_hat_t||^2`` of run ``i`` of block ``b``
(``b = 0``: the main block; the mean of a block's ``s`` is its ``sum_mse_trace``), ``m_b``
the block means, ``z = Phi^-1((1 + level) / 2)`` and ``se_0 = (hi - lo) / (2 z)`` the standard
error the main band claims:

* **inside**: per further block, ``lo <= m_b <= hi``. Reported, but no criterion by itself:
  the band is an interval for the true mean, and an independent block mean scatters around
  it with the same spread as ``m_0``, so even for light tails a block lies outside with
  probability ``P(|Z| > z / sqrt 2)`` ≈ 17 % (``level`` 0.95), and at least one of 4 blocks
  in about half of all cells (docs/RESULTS.md, "Honest intervals").
* **dispersion** (criterion a): ``Q = sum_{b=0}^B (m_b - m_bar)^2 / se_0^2``,
  ``m_bar = mean_b m_b``. If the band is honest, the block means are ``B + 1`` independent
  draws of spread ``se_0`` and ``Q ~ chi2(B)`` (Cochran's test of homogeneity with the
  variance the band claims); ``Q > chi2.ppf(1 - false_alarm, B)`` (default 1 %) says the
  blocks scatter more than the band allows: it under-covers. ``sqrt(Q / B)`` is reported
  as the ratio of the block spread to the band's standard error.
* **dominance** (criterion b): the largest run's share of the pooled sum of squared
  deviations, ``share = max (s - s_bar)^2 / sum (s - s_bar)^2`` over all ``n`` pooled runs.
  Every interval of a mean rests on the central limit theorem, which needs that no single
  run dominates the variance (Lindeberg's condition): when one run holds more than
  ``dominance`` (default 10 %) of it, the width of a block's band depends on whether that
  run is in the block. A small sample has a large share by chance, so the threshold is
  also at least what an exponential tail gives (the boundary of heavy tails: a tail is
  heavy when it is heavier than every exponential) at the same false-alarm probability:
  the maximum of ``n`` standard exponentials is ``ln n + G`` with ``G`` Gumbel, so
  ``share_exp = (ln n - ln(-ln(1 - false_alarm)) - 1)^2 / n`` (1.6 % for ``n = 10,000``,
  33 % for ``n = 250``; :func:`dominance_limit`). The largest run's share of the pooled
  summed squared error, ``max s / sum s``, is reported beside it.

A cell is **heavy-tailed** when (a) or (b) holds (:attr:`SeedBlockCheck.reasons` says which).
The **robust interval** over all ``B + 1`` blocks pooled (``n = sum_b N_b`` runs, pooled mean
``s_bar``, the figure a table should give for a heavy-tailed cell) is the hull of

* the percentile bootstrap band of the pooled mean (``scipy.stats.bootstrap``, the main
  band's method and level on ``B + 1`` times the runs), and
* the batch-means interval ``m_bar -+ t_{B, (1 + level) / 2} sd_b(m_b) / sqrt(B + 1)`` (the
  block means as ``B + 1`` independent batches; Law & Kelton, *Simulation Modeling and
  Analysis*, batch means): it uses the spread the blocks actually show, so it is not
  narrower than the disagreement between independent blocks, whatever the band of each;

its lower end is at least 0 when every value is (a mean of squared errors).

The ratios (``sum_ratio``) are the same values over the plan's ``sum_{t=1}^K tr P^+_t``.
Everything is deterministic: the blocks' seeds are fixed, the pooled bootstrap's generator
is seeded by ``[seed, runs, B, 0x5EEDB]``.

No rclpy import here (numpy, scipy).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import scipy.stats

from og_planner.core.evaluation.monte_carlo import (
    BOOTSTRAP_LEVEL,
    DEFAULT_BOOTSTRAP,
    MonteCarloResult,
    MonteCarloSettings,
    monte_carlo,
)
from og_planner.core.models.errors import ProblemError
from og_planner.core.models.problem import PlanningProblem

__all__ = ['DEFAULT_SEED_BLOCKS', 'DISPERSION_FALSE_ALARM', 'DOMINANCE_SHARE',
           'SeedBlockCheck', 'assess_blocks', 'block_seeds', 'check_seed_blocks',
           'dominance_limit', 'run_squared_errors']

#: Further blocks of a check (og-report-all's default).
DEFAULT_SEED_BLOCKS = 4
#: False-alarm probability of the dispersion test (criterion a) for an honest band.
DISPERSION_FALSE_ALARM = 0.01
#: Criterion (b): the largest run's share of the pooled squared deviations above this
#: (and above an exponential tail's, :func:`dominance_limit`).
DOMINANCE_SHARE = 0.1


@dataclass
class SeedBlockCheck:
    """One cell's Monte Carlo against ``B`` independent blocks (see the module docstring).

    Per-block lists have ``B + 1`` entries, the main block first (``b = 0``).

    Attributes
    ----------
    runs : int
        Runs per block (the main Monte Carlo's ``N``).
    seed : int
        The main Monte Carlo's seed ``s``.
    block_seeds : list of int
        First seed of each block, ``s + N b``; block ``b`` runs seeds
        ``s + N b .. s + N (b + 1) - 1``.
    used_runs : list of int
        Runs in each block's statistics (the finite, not aborted ones).
    sum_mse_trace : list of float
        ``m_b``: each block's ``sum_{t=1}^K tr MSE_t``.
    sum_ratio : list of float
        ``m_b / sum_{t=1}^K tr P^+_t``.
    band : (float, float)
        The main block's bootstrap band of ``sum_mse_trace``.
    level : float
        Its coverage (0.95).
    inside : list of bool
        Per further block (``b = 1..B``): ``lo <= m_b <= hi``.
    dispersion : float
        ``Q`` of criterion (a).
    dispersion_limit : float
        ``chi2.ppf(1 - false_alarm, B)``.
    false_alarm : float
    largest_run_share : float
        Criterion (b): the largest run's share of the pooled sum of squared deviations.
    largest_run_sum_share : float
        The largest run's share of the pooled summed squared error ``max s / sum s``.
    largest_run_block : int
        The block that holds that run.
    dominance : float
        Threshold of criterion (b) (:func:`dominance_limit`).
    heavy_tailed : bool
        Criterion (a) or (b).
    reasons : list of str
        Which criteria hold, in words.
    pooled_runs : int
        Runs of all blocks together.
    pooled_sum_mse_trace : float
        Their mean ``s_bar``.
    pooled_band : (float, float)
        The robust interval: the hull of :attr:`pooled_bootstrap_band` and
        :attr:`batch_means_band`.
    pooled_bootstrap_band, batch_means_band : (float, float)
    planned_sum_trace : float
        ``sum_{t=1}^K tr P^+_t`` of the plan (the ratios' denominator).
    elapsed : float
        Wall time of the further blocks [s] (0 when only assessed).
    """

    runs: int
    seed: int
    block_seeds: List[int]
    used_runs: List[int]
    sum_mse_trace: List[float]
    sum_ratio: List[float]
    band: Tuple[float, float]
    level: float
    inside: List[bool]
    dispersion: float
    dispersion_limit: float
    false_alarm: float
    largest_run_share: float
    largest_run_sum_share: float
    largest_run_block: int
    dominance: float
    heavy_tailed: bool
    reasons: List[str]
    pooled_runs: int
    pooled_sum_mse_trace: float
    pooled_band: Tuple[float, float]
    pooled_bootstrap_band: Tuple[float, float]
    batch_means_band: Tuple[float, float]
    planned_sum_trace: float
    elapsed: float = 0.0

    @property
    def blocks(self) -> int:
        """``B``: the further blocks."""
        return len(self.sum_mse_trace) - 1

    @property
    def block_range(self) -> Tuple[float, float]:
        """Lowest and highest ``sum_mse_trace`` of the further blocks."""
        further = self.sum_mse_trace[1:]
        return (float(min(further)), float(max(further)))

    @property
    def outside_blocks(self) -> int:
        """Further blocks outside the main band."""
        return sum(1 for v in self.inside if not v)

    @property
    def pooled_sum_ratio(self) -> float:
        """``pooled_sum_mse_trace / planned_sum_trace``."""
        return _ratio(self.pooled_sum_mse_trace, self.planned_sum_trace)

    @property
    def pooled_ratio_band(self) -> Tuple[float, float]:
        """:attr:`pooled_band` over ``planned_sum_trace``."""
        lo, hi = self.pooled_band
        return (_ratio(lo, self.planned_sum_trace), _ratio(hi, self.planned_sum_trace))

    def to_dict(self) -> Dict[str, Any]:
        """JSON-able fields and the derived values (non-finite floats stay floats)."""
        d = dataclasses.asdict(self)
        for key in ('band', 'pooled_band', 'pooled_bootstrap_band', 'batch_means_band'):
            d[key] = [float(v) for v in d[key]]
        d.update({'blocks': self.blocks, 'block_range': list(self.block_range),
                  'outside_blocks': self.outside_blocks,
                  'pooled_sum_ratio': self.pooled_sum_ratio,
                  'pooled_ratio_band': list(self.pooled_ratio_band)})
        return d


def _ratio(value: float, planned: float) -> float:
    return float(value) / planned if np.isfinite(planned) and planned > 0 else float('nan')


def dominance_limit(n: int, dominance: float = DOMINANCE_SHARE,
                    false_alarm: float = DISPERSION_FALSE_ALARM) -> float:
    """Return criterion (b)'s threshold for ``n`` pooled runs.

    ``max(dominance, (ln n - ln(-ln(1 - false_alarm)) - 1)^2 / n)``: the share of the
    largest squared deviation that ``n`` exponential draws exceed with probability
    ``false_alarm`` (module docstring), and at least ``dominance``.
    """
    n = max(int(n), 2)
    excess = np.log(n) - np.log(-np.log1p(-float(false_alarm))) - 1.0
    return float(max(float(dominance), excess ** 2 / n))


def block_seeds(seed: int, runs: int, blocks: int) -> List[int]:
    """Return the first seed of blocks ``b = 0..blocks``: ``seed + runs * b``.

    Block ``b`` runs seeds ``seed + runs * b`` up to ``seed + runs * (b + 1) - 1``, so the
    blocks (the main one, ``b = 0``, included) share no run.
    """
    return [int(seed) + int(runs) * b for b in range(int(blocks) + 1)]


def run_squared_errors(mc: MonteCarloResult) -> np.ndarray:
    """Per used run, ``s_i = sum_{t=1}^K ||x_t - x_hat_t||^2``; their mean is ``sum_mse_trace``.

    Returns
    -------
    ndarray, shape (used_runs,)
    """
    E = np.asarray(mc.true_states, dtype=float) - np.asarray(mc.estimates, dtype=float)
    return np.einsum('rti,rti->r', E[:, 1:], E[:, 1:])


def _check_count(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ProblemError.for_field(name, value, f'must be an integer >= {low}')
    return int(value)


def _check_fraction(name: str, value: Any) -> float:
    v = float(value)
    if not (0.0 < v < 1.0):
        raise ProblemError.for_field(name, value, 'must be in (0, 1)')
    return v


def assess_blocks(samples: Sequence[Any], band: Sequence[float], *,
                  planned_sum_trace: float = float('nan'), runs: Optional[int] = None,
                  seed: int = 0, level: float = BOOTSTRAP_LEVEL,
                  bootstrap: int = DEFAULT_BOOTSTRAP,
                  false_alarm: float = DISPERSION_FALSE_ALARM,
                  dominance: float = DOMINANCE_SHARE) -> SeedBlockCheck:
    """Compare blocks of per-run values with the main block's band (the statistics alone).

    Parameters
    ----------
    samples : sequence of array_like
        ``B + 1 >= 2`` blocks of per-run values ``s_{b,i}`` (:func:`run_squared_errors`),
        the main block first; each non-empty and finite.
    band : (float, float)
        The main block's band of the mean at ``level`` (``lo <= hi``).
    planned_sum_trace : float, optional
        The ratios' denominator (default NaN: no ratios).
    runs : int, optional
        Runs per block (default: the main block's size).
    seed : int, optional
        The main seed (the block seeds and the pooled bootstrap's generator).
    level : float, optional
        Coverage of ``band`` and of the pooled intervals.
    bootstrap : int, optional
        Resamples of the pooled bootstrap.
    false_alarm : float, optional
        Criterion (a)'s false-alarm probability.
    dominance : float, optional
        Criterion (b)'s floor (:func:`dominance_limit`).

    Returns
    -------
    SeedBlockCheck

    Raises
    ------
    ProblemError
        Fewer than two blocks, an empty or non-finite block, a bad band or option.
    """
    blocks = [np.asarray(s, dtype=float).ravel() for s in samples]
    if len(blocks) < 2:
        raise ProblemError.for_field('samples', len(blocks), 'needs the main block and >= 1 more')
    for b, s in enumerate(blocks):
        if s.size == 0 or not np.all(np.isfinite(s)):
            raise ProblemError.for_field(f'samples[{b}]', s.size,
                                         'must be a non-empty block of finite values')
    lo, hi = (float(v) for v in band)
    if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
        raise ProblemError.for_field('band', (lo, hi), 'must be finite with lo <= hi')
    level = _check_fraction('level', level)
    false_alarm = _check_fraction('false_alarm', false_alarm)
    dominance = _check_fraction('dominance', dominance)
    bootstrap = _check_count('bootstrap', bootstrap, 1)
    n_runs = blocks[0].size if runs is None else _check_count('runs', runs, 1)
    B = len(blocks) - 1

    means = np.array([s.mean() for s in blocks])
    z = float(scipy.stats.norm.ppf(0.5 * (1.0 + level)))
    se0 = (hi - lo) / (2.0 * z)
    spread = float(np.sum((means - means.mean()) ** 2))
    Q = spread / se0 ** 2 if se0 > 0 else (0.0 if spread == 0 else float('inf'))
    limit = float(scipy.stats.chi2.ppf(1.0 - false_alarm, B))

    pooled = np.concatenate(blocks)
    dev2 = (pooled - pooled.mean()) ** 2
    k = int(np.argmax(dev2))
    share = float(dev2[k] / dev2.sum()) if dev2.sum() > 0 else 0.0
    total = float(pooled.sum())
    top = int(np.argmax(pooled))
    sum_share = float(pooled[top] / total) if total > 0 else 0.0
    owner = int(np.searchsorted(np.cumsum([s.size for s in blocks]), k, side='right'))

    dominance = dominance_limit(pooled.size, dominance, false_alarm)
    reasons = []
    if Q > limit:
        reasons.append(f'the {B + 1} block means scatter {np.sqrt(Q / B):.2g} times the '
                       f'standard error the band claims (chi-square test, '
                       f'{100 * false_alarm:g} % false alarm)')
    if share > dominance:
        reasons.append(f'one run (block {owner}) holds {100 * share:.0f} % of the pooled '
                       f'squared deviations (limit {100 * dominance:.0f} %)')

    a = 0.5 * (1.0 - level)
    rng = np.random.default_rng([int(seed), int(n_runs), B, 0x5EEDB])
    if pooled.size > 1 and np.ptp(pooled) > 0:
        res = scipy.stats.bootstrap((pooled,), np.mean, n_resamples=bootstrap, batch=100,
                                    method='percentile', confidence_level=level, rng=rng)
        boot = (float(res.confidence_interval.low), float(res.confidence_interval.high))
    else:
        boot = (float(pooled.mean()), float(pooled.mean()))
    half = (float(scipy.stats.t.ppf(1.0 - a, B)) * float(np.std(means, ddof=1))
            / np.sqrt(B + 1))
    batch = (float(means.mean() - half), float(means.mean() + half))
    if np.all(pooled >= 0):  # a mean of non-negative values (squared errors) is >= 0
        boot, batch = (max(boot[0], 0.0), boot[1]), (max(batch[0], 0.0), batch[1])
    planned = float(planned_sum_trace)
    return SeedBlockCheck(
        runs=int(n_runs), seed=int(seed), block_seeds=block_seeds(seed, n_runs, B),
        used_runs=[int(s.size) for s in blocks],
        sum_mse_trace=[float(m) for m in means],
        sum_ratio=[_ratio(m, planned) for m in means],
        band=(lo, hi), level=level,
        inside=[bool(lo <= m <= hi) for m in means[1:]],
        dispersion=float(Q), dispersion_limit=limit, false_alarm=false_alarm,
        largest_run_share=share, largest_run_sum_share=sum_share, largest_run_block=owner,
        dominance=dominance, heavy_tailed=bool(reasons), reasons=reasons,
        pooled_runs=int(pooled.size), pooled_sum_mse_trace=float(pooled.mean()),
        pooled_band=(min(boot[0], batch[0]), max(boot[1], batch[1])),
        pooled_bootstrap_band=boot, batch_means_band=batch, planned_sum_trace=planned)


def check_seed_blocks(problem: PlanningProblem, states: Any, controls: Any, planned_P: Any,
                      settings: MonteCarloSettings, blocks: int = DEFAULT_SEED_BLOCKS, *,
                      main: Optional[MonteCarloResult] = None,
                      false_alarm: float = DISPERSION_FALSE_ALARM,
                      dominance: float = DOMINANCE_SHARE, progress: bool = False,
                      label: str = 'seed blocks') -> SeedBlockCheck:
    """Run ``blocks`` further independent blocks of one cell and assess its interval.

    Block ``b = 1..blocks`` is :func:`~og_planner.core.evaluation.monte_carlo.monte_carlo` with
    ``settings`` and seed ``settings.seed + settings.runs * b`` (:func:`block_seeds`); the
    statistics are :func:`assess_blocks`'s on the per-run summed squared errors
    (:func:`run_squared_errors`) of the main block and the further ones.

    Parameters
    ----------
    problem : PlanningProblem
    states, controls, planned_P : array_like
        The plan (as for ``monte_carlo``).
    settings : MonteCarloSettings
        The main Monte Carlo's settings: runs, seed, noise, bootstrap, execution.
    blocks : int, optional
        ``B >= 1`` (default :data:`DEFAULT_SEED_BLOCKS`).
    main : MonteCarloResult, optional
        The main Monte Carlo if it was run already (its ``runs``, ``seed``, filter and
        noise must be those of ``settings``); default: run it here.
    false_alarm, dominance : float, optional
        The criteria's thresholds (:func:`assess_blocks`).
    progress : bool, optional
        The Monte Carlo's progress bars.
    label : str, optional
        Their description (``<label> block b/B``).

    Returns
    -------
    SeedBlockCheck

    Raises
    ------
    ProblemError
        Bad settings, a ``main`` of other settings, or a block whose every run diverged.

    Examples
    --------
    >>> from og_planner.core.planning.plan_result import evaluate
    >>> from og_planner.core.models.scenarios import load_scenario
    >>> p = load_scenario('paper_range_squared').validate()
    >>> ev = evaluate(p, p.initial_guess())
    >>> chk = check_seed_blocks(p, ev.states, ev.controls, ev.evolution.P_post,
    ...                         MonteCarloSettings(runs=5, seed=3), blocks=2)
    >>> chk.block_seeds
    [3, 8, 13]
    """
    if not isinstance(settings, MonteCarloSettings):
        raise ProblemError.for_field('settings', settings, 'must be a MonteCarloSettings')
    B = _check_count('blocks', blocks, 1)
    runs, seed = int(settings.runs), int(settings.seed)
    if main is None:
        main = monte_carlo(problem, states, controls, planned_P, settings, progress=progress,
                           label=f'{label} block 0/{B}')
    elif not isinstance(main, MonteCarloResult):
        raise ProblemError.for_field('main', main, 'must be a MonteCarloResult')
    else:
        for name, got, want in (('runs', main.runs, runs), ('seed', main.seed, seed),
                                ('filter', main.filter, settings.execution.filter),
                                ('simulate_noise', main.simulate_noise,
                                 settings.simulate_noise)):
            if got != want:
                raise ProblemError.for_field(f'main.{name}', got,
                                             f'must be that of the settings ({want!r})')
    t0 = time.perf_counter()
    samples = [run_squared_errors(main)]
    for b, first in enumerate(block_seeds(seed, runs, B)[1:], start=1):
        mc = monte_carlo(problem, states, controls, planned_P,
                         dataclasses.replace(settings, seed=first), progress=progress,
                         label=f'{label} block {b}/{B}')
        samples.append(run_squared_errors(mc))
    check = assess_blocks(samples, main.sum_mse_trace_band,
                          planned_sum_trace=main.sum_planned_trace, runs=runs, seed=seed,
                          level=main.bootstrap_level, bootstrap=main.bootstrap,
                          false_alarm=false_alarm, dominance=dominance)
    check.elapsed = time.perf_counter() - t0
    return check
