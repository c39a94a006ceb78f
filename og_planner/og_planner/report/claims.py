"""The paper's Section V claims and their verdicts on a run's numbers.

:data:`CLAIMS` lists the claims per scenario; :func:`evaluate_claims` judges them on the
planned ``Σ tr P⁺`` (what the paper's Figs. 2 and 4 show) or on the Monte-Carlo
``Σ tr MSE`` of the executions. "Close" means a relative spread ``(max − min) / min`` of at
most :data:`CLOSE_THRESHOLD` (10 %). :func:`fmt` is how the report writes a number.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Dict, List, Mapping, Optional, Tuple

from og_planner.report.records import TITLES

__all__ = ['CLAIMS', 'CLAIM_METRICS', 'CLAIM_SOURCES', 'CLAIM_STATEMENTS', 'CLOSE_THRESHOLD',
           'ClaimVerdict', 'evaluate_claims', 'fmt']

#: Relative spread ``(max - min) / min`` of ``Σ tr P⁺`` up to which plans count as close.
CLOSE_THRESHOLD = 0.10

#: The paper's Section V claims per scenario (ids, see :data:`CLAIM_STATEMENTS`).
CLAIMS: Mapping[str, Tuple[str, ...]] = {
    'paper_range_squared': ('og_worse_than_initial', 'tlqg_best'),
    'paper_range': ('og_worse_than_initial', 'tlqg_best'),
    'paper_range_low_noise': ('all_close',),
}

#: What each claim says, with ``{metric}`` for the quantity compared.
CLAIM_STATEMENTS = {
    'og_worse_than_initial': 'the OG-based (condition-number) trajectory has a larger '
                             '{metric} than the initial path',
    'tlqg_best': 'the T-LQG trajectory has the smallest {metric} of the three',
    'all_close': 'the three trajectories are close: (max − min) / min of {metric} '
                 f'≤ {CLOSE_THRESHOLD:.0%}',
}

#: The paper's words for each claim (Section V), quoted in the report.
CLAIM_SOURCES = {
    'og_worse_than_initial': 'Sec. V-A: "the OG-based trajectory actually under-performs the '
                             'initial trajectory as well" (V-B: "resembles the results of '
                             'Fig. 2a")',
    'tlqg_best': 'Sec. V-A: "the trajectory designed based on the covariance evolution '
                 'performs better than the other ones"',
    'all_close': 'Sec. V-C: "the trace of covariance evolution ... indicates only a slight '
                 'difference between the three trajectories"',
}

#: Metrics the claims are judged on: key in the table rows -> display name.
CLAIM_METRICS = {'sum_planned_trace': 'Σ tr P⁺ (planned)',
                 'mc_sum_mse_trace': 'Σ tr MSE (Monte Carlo)'}


@dataclass
class ClaimVerdict:
    """The verdict on one claim of the paper for one metric.

    Attributes
    ----------
    scenario, claim : str
        Scenario and claim id (:data:`CLAIMS`).
    metric : str
        Key of the compared quantity (:data:`CLAIM_METRICS`).
    statement : str
        The claim in words, for that metric.
    confirmed : bool or None
        ``None`` when it cannot be judged (a plan or number missing).
    values : dict
        ``{label: value}`` compared.
    detail : str
        The comparison with its numbers.
    """

    scenario: str
    claim: str
    metric: str
    statement: str
    confirmed: Optional[bool]
    values: Dict[str, Optional[float]]
    detail: str

    @property
    def verdict(self) -> str:
        """``confirmed``, ``not confirmed`` or ``not evaluable``."""
        return {True: 'confirmed', False: 'not confirmed', None: 'not evaluable'}[self.confirmed]

    def to_dict(self) -> Dict[str, Any]:
        """Plain data."""
        return {'scenario': self.scenario, 'claim': self.claim, 'metric': self.metric,
                'statement': self.statement, 'confirmed': self.confirmed,
                'verdict': self.verdict, 'values': dict(self.values), 'detail': self.detail,
                'source': CLAIM_SOURCES.get(self.claim, '')}


def fmt(v: Optional[float], digits: int = 4) -> str:
    """Write a number as the report does.

    ``digits`` significant digits, ``—`` for a missing or non-finite value.
    """
    if v is None or not isinstance(v, (int, float)) or not math.isfinite(v):
        return '—'
    return f'{v:.{digits}g}'


def evaluate_claims(scenario: str, values: Mapping[str, Optional[float]],
                    metric: str = 'sum_planned_trace',
                    threshold: float = CLOSE_THRESHOLD) -> List[ClaimVerdict]:
    """Judge the paper's claims for ``scenario`` on the given numbers.

    Parameters
    ----------
    scenario : str
        A key of :data:`CLAIMS`; other scenarios have no claims (empty list).
    values : mapping
        ``{'initial': v, 'og': v, 'tlqg': v}`` of the metric (missing or ``None`` / NaN:
        the claims needing it are not evaluable).
    metric : str, optional
        Key of :data:`CLAIM_METRICS` (default the planned ``Σ tr P⁺``).
    threshold : float, optional
        Relative spread for "close" (default :data:`CLOSE_THRESHOLD`).

    Returns
    -------
    list of ClaimVerdict
    """
    name = CLAIM_METRICS.get(metric, metric)
    out: List[ClaimVerdict] = []

    def get(label: str) -> Optional[float]:
        v = values.get(label)
        return float(v) if v is not None and math.isfinite(float(v)) else None

    for claim in CLAIMS.get(scenario, ()):
        statement = CLAIM_STATEMENTS[claim].format(metric=name)
        if claim == 'all_close':
            statement = statement.replace(f'{CLOSE_THRESHOLD:.0%}', f'{threshold:.0%}')
        vals = {k: get(k) for k in ('initial', 'og', 'tlqg')}
        missing = [k for k, v in vals.items() if v is None]
        if claim == 'og_worse_than_initial':
            vals = {k: vals[k] for k in ('initial', 'og')}
            missing = [k for k in missing if k in vals]
        if missing:
            out.append(ClaimVerdict(scenario, claim, metric, statement, None, vals,
                                    f'no value for {", ".join(missing)}'))
            continue
        if claim == 'og_worse_than_initial':
            og, ini = vals['og'], vals['initial']
            ok = og > ini
            detail = (f'OG {fmt(og)} {">" if ok else "≤"} initial {fmt(ini)} '
                      f'(OG/initial = {og / ini:.3f})' if ini > 0 else
                      f'OG {fmt(og)}, initial {fmt(ini)}')
        elif claim == 'tlqg_best':
            tl = vals['tlqg']
            others = {k: v for k, v in vals.items() if k != 'tlqg'}
            ok = all(tl < v for v in others.values())
            best = min(vals, key=lambda k: vals[k])
            detail = (f'T-LQG {fmt(tl)}, OG {fmt(vals["og"])}, initial '
                      f'{fmt(vals["initial"])}: smallest is {TITLES.get(best, best)}')
        else:  # all_close
            lo, hi = min(vals.values()), max(vals.values())
            spread = (hi - lo) / lo if lo > 0 else float('inf')
            ok = spread <= threshold
            detail = (f'initial {fmt(vals["initial"])}, OG {fmt(vals["og"])}, T-LQG '
                      f'{fmt(vals["tlqg"])}: spread (max − min)/min = {spread:.1%} '
                      f'{"≤" if ok else ">"} {threshold:.0%}')
        out.append(ClaimVerdict(scenario, claim, metric, statement, bool(ok), vals, detail))
    return out
