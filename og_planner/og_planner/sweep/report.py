"""The report of a sweep (``og-bench report DIR``): ``DIR/report.md`` and ``DIR/*.png``.

Read from ``DIR/results.jsonl`` (:func:`~og_planner.sweep.results.read_results`), the
finished Monte Carlos (``status: ok``) only:

* per scenario the best plan + filter (+ replanning mode): the lowest executed
  ``Σ_{t=1}^K tr MSE_t``, with its planned ``Σ tr P⁺``, their ratio and the promise verdict;
* the win rate of each planner: the fraction of the scenarios (with a finished Monte Carlo)
  whose best execution is that planner's (``win_rates.png``);
* the executed/planned ratio ``Σ tr MSE / Σ tr P⁺`` per planner and filter (the
  distribution over the scenarios: table of quartiles, box plot ``ratio.png``);
* the executed collision fraction next to the plan's planned collision bound and δ where
  the Monte Carlo counts collisions (its summary has ``collision_fraction``: problems with
  obstacles);
* the plans per planner and solver status (``time_limit``: stopped at the sweep's per-plan
  time limit, executed as returned);
* the plans' solve times per planner (table, box plot ``solve_times.png``);
* the README's compact table per scenario group (:func:`readme_table`);
* every Monte Carlo per scenario, and the tasks that failed or were skipped, with messages.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from og_planner.report.claims import fmt
from og_planner.report.records import FILTER_TITLES, TITLES
from og_planner.sweep.results import RESULTS_FILE, read_results
from og_planner.sweep.tasks import GENERATED_PREFIX, PLANNERS, generated_name, scenario_kind

__all__ = ['HELD_OUT', 'REPORT_FILE', 'FIGURE_FILES', 'best_executions', 'readme_table',
           'scenario_group', 'sweep_report', 'win_rates']

#: The report's file name inside the sweep's folder.
REPORT_FILE = 'report.md'
#: The figures: name -> file.
FIGURE_FILES = {'win_rates': 'win_rates.png', 'ratio': 'ratio.png',
                'solve_times': 'solve_times.png'}


def _label(line: Mapping[str, Any]) -> str:
    """``planner + FILTER`` (and the replanning mode when the plan is replanned)."""
    out = f'{line["planner"]} + {FILTER_TITLES.get(line["filter"], line["filter"])}'
    return out + (f' (replan {line["replan"]})' if line.get('replan') not in (None, 'none')
                  else '')


def _ordered(names: Sequence[str]) -> List[str]:
    known = [p for p in PLANNERS if p in names]
    return known + sorted(set(names) - set(known))


def _executed(line: Mapping[str, Any]) -> Optional[float]:
    v = (line.get('summary') or {}).get('sum_mse_trace')
    return float(v) if isinstance(v, (int, float)) and np.isfinite(v) else None


def best_executions(mcs: Sequence[Mapping[str, Any]]) -> Dict[str, Mapping[str, Any]]:
    """Return ``{scenario: line}``: the finished Monte Carlo of least executed ``Σ tr MSE``.

    Ties go to the first in the order of the lines' keys (deterministic).
    """
    best: Dict[str, Mapping[str, Any]] = {}
    for line in sorted(mcs, key=lambda m: m['key']):
        v = _executed(line)
        if v is None:
            continue
        cur = best.get(line['scenario'])
        if cur is None or v < _executed(cur):
            best[line['scenario']] = line
    return best


def win_rates(mcs: Sequence[Mapping[str, Any]]) -> Dict[str, Tuple[int, int]]:
    """Return ``{planner: (wins, scenarios)}``: in how many scenarios its execution is best.

    ``scenarios`` counts the scenarios where that planner has a finished Monte Carlo.
    """
    best = best_executions(mcs)
    out = {}
    for planner in _ordered(list({m['planner'] for m in mcs})):
        scenarios = {m['scenario'] for m in mcs if m['planner'] == planner
                     and _executed(m) is not None}
        wins = sum(1 for s in scenarios if best.get(s, {}).get('planner') == planner)
        out[planner] = (wins, len(scenarios))
    return out


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout='constrained')
    FigureCanvasAgg(fig)
    return fig


def _boxes(groups: Dict[str, List[float]], ylabel: str, title: str, path: Path,
           log: bool = False) -> None:
    names = [k for k, v in groups.items() if v]
    fig = _figure(max(6.0, 0.9 * len(names) + 2.0), 4.5)
    ax = fig.subplots()
    if names:
        ax.boxplot([groups[k] for k in names], tick_labels=names, showmeans=True)
        ax.tick_params(axis='x', labelrotation=30)
    if log and names and all(v > 0 for k in names for v in groups[k]):
        ax.set_yscale('log')
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, axis='y', alpha=0.3)
    fig.savefig(path)


def _win_figure(rates: Dict[str, Tuple[int, int]], path: Path) -> None:
    fig = _figure(max(5.0, 0.9 * len(rates) + 2.0), 3.8)
    ax = fig.subplots()
    names = list(rates)
    ax.bar(names, [w / n if n else 0.0 for w, n in rates.values()], color='tab:blue')
    ax.set_ylim(0.0, 1.0)
    ax.set_ylabel('fraction of scenarios best-executed')
    ax.set_title('Win rates')
    ax.grid(True, axis='y', alpha=0.3)
    fig.savefig(path)


def _quartiles(values: Sequence[float]) -> str:
    if not values:
        return '— | — | — | 0'
    q = np.percentile(np.asarray(values, dtype=float), [25, 50, 75])
    return f'{fmt(q[0], 3)} | {fmt(q[1], 3)} | {fmt(q[2], 3)} | {len(values)}'


def _collision_rows(mcs: Sequence[Mapping[str, Any]],
                    plans: Mapping[Tuple[str, str, Any], Mapping[str, Any]]) -> List[str]:
    """Return the rows of the collision table: planned bound (the plan's line) next to executed."""
    rows = []
    for m in sorted(mcs, key=lambda m: m['key']):
        s = m.get('summary') or {}
        if s.get('collision_fraction') is None:
            continue
        p = plans.get(_plan_of(m)) or {}
        frac, delta = s.get('collision_fraction'), s.get('collision_probability')
        within = ('—' if delta is None else ('yes' if frac <= delta else '**no**'))
        lo, hi = (s.get('collision_interval') or [None, None])[:2]
        rows.append(f'| {m["scenario"]} | {_label(m)} | {fmt(p.get("max_collision_bound"), 3)} '
                    f'| {fmt(p.get("obstacle_margin"), 3)} | {fmt(frac, 3)} | [{fmt(lo, 3)}, '
                    f'{fmt(hi, 3)}] | {fmt(s.get("runs_with_collision"), 3)} | '
                    f'{fmt(delta, 3)} | {within} | {s.get("collision_verdict") or "—"} |')
    return rows


def _plan_of(line: Mapping[str, Any]) -> Tuple[str, str, Any]:
    """Return the plan a line belongs to: ``(scenario, planner, time_limit)``."""
    return (line['scenario'], line['planner'], line.get('time_limit'))


def _status_table(plans: Sequence[Mapping[str, Any]]) -> List[str]:
    """Return the markdown table ``planner x plan status`` (counts) of the plan lines."""
    counts: Dict[str, Dict[str, int]] = {}
    for p in plans:
        st = str(p.get('plan_status') or p.get('status'))
        row = counts.setdefault(p['planner'], {})
        row[st] = row.get(st, 0) + 1
    statuses = sorted({st for row in counts.values() for st in row})
    if not statuses:
        return ['No plans.']
    out = ['| planner | ' + ' | '.join(statuses) + ' |',
           '|---|' + '---|' * len(statuses)]
    for planner in _ordered(list(counts)):
        out.append(f'| {TITLES.get(planner, planner)} | '
                   + ' | '.join(str(counts[planner].get(st, 0)) for st in statuses) + ' |')
    return out


#: The group of the generated (held-out) problems in the README table.
HELD_OUT = 'held-out'


def scenario_group(name: str) -> str:
    """Return a scenario's group in the README table.

    :data:`HELD_OUT` for a generated problem (``generated:<kind>:<seed>``), else its
    :func:`~og_planner.sweep.tasks.scenario_kind` (the library kind, or ``bundled``).
    """
    return HELD_OUT if generated_name(name) is not None else scenario_kind(name)


def readme_table(lines: Sequence[Mapping[str, Any]]) -> str:
    """Return the README's compact markdown table of a sweep's result lines.

    One row per scenario group (:func:`scenario_group`: the library kind, the bundled
    scenarios, the held-out generated problems): the number of scenarios; the plan + filter
    whose execution is best (least executed ``Σ tr MSE``) in most of the group's scenarios
    (with its count); each planner's win rate in the group (:func:`win_rates`); the median
    executed/planned ratio ``Σ tr MSE / Σ tr P⁺`` of the best executions; for groups with
    obstacles the largest collision fraction of those best executions next to δ and how many
    of all the group's Monte Carlos exceed δ. The held-out problems are listed below it.
    """
    mcs = [m for m in lines if m.get('kind') == 'mc' and m.get('status') == 'ok'
           and _executed(m) is not None]
    planners = _ordered(list({m['planner'] for m in mcs}))
    groups: Dict[str, List[Mapping[str, Any]]] = {}
    for m in sorted(mcs, key=lambda m: m['key']):
        groups.setdefault(scenario_group(m['scenario']), []).append(m)
    head = (['group', 'scenarios', 'best plan + filter (scenarios)']
            + [f'{TITLES.get(p, p)} wins' for p in planners]
            + ['median executed / planned (best)', 'collision fraction (best, max) / δ',
               'Monte Carlos above δ'])
    out = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
    for group in sorted(groups, key=lambda g: (g == HELD_OUT, g == 'bundled', g)):
        rows = groups[group]
        best = best_executions(rows)
        counts: Dict[str, int] = {}
        for b in best.values():
            counts[_label(b)] = counts.get(_label(b), 0) + 1
        top = max(sorted(counts), key=lambda k: counts[k]) if counts else '—'
        rates = win_rates(rows)
        ratios = [float(b['summary']['sum_ratio']) for b in best.values()
                  if isinstance(b['summary'].get('sum_ratio'), (int, float))]
        fracs = [(b['summary'].get('collision_fraction'), b['summary'].get(
            'collision_probability')) for b in best.values()
            if b['summary'].get('collision_fraction') is not None]
        checked = [m['summary'] for m in rows if m['summary'].get('collision_fraction')
                   is not None and m['summary'].get('collision_probability') is not None]
        above = sum(1 for sm in checked
                    if sm['collision_fraction'] > sm['collision_probability'])
        deltas = sorted({d for _, d in fracs if d is not None})
        collision = (f'{fmt(max(f for f, _ in fracs), 3)} / '
                     f'{", ".join(fmt(d, 3) for d in deltas) or "—"}' if fracs else '—')
        cells = ([group, str(len(best)), f'{top} ({counts.get(top, 0)})']
                 + [f'{rates[p][0]}/{rates[p][1]}' if p in rates else '—' for p in planners]
                 + [fmt(float(np.median(ratios)) if ratios else None, 3), collision,
                    f'{above}/{len(checked)}' if checked else '—'])
        out.append('| ' + ' | '.join(cells) + ' |')
    held = sorted({m['scenario'] for m in mcs if generated_name(m['scenario']) is not None})
    out += ['', ('Held-out problems (`og-scenarios generate --kind KIND --seed SEED`, not in '
                 'the library): ' + ', '.join(f'`{h}`' for h in held) + '.') if held else
            f'No held-out problems (`--scenarios ...,{GENERATED_PREFIX}:KIND:SEED`).']
    return '\n'.join(out) + '\n'


def sweep_report(output: os.PathLike) -> Path:
    """Write ``output/report.md`` and the figures :data:`FIGURE_FILES` from its results.

    Returns
    -------
    Path
        The report.

    Raises
    ------
    FileNotFoundError
        No ``output/results.jsonl``.
    """
    root = Path(output)
    if not (root / RESULTS_FILE).exists():
        raise FileNotFoundError(f'{root / RESULTS_FILE}: no results table (run og-bench run '
                                f'--output {root} first)')
    lines = list(read_results(root).values())
    plans = [ln for ln in lines if ln.get('kind') == 'plan']
    mcs = [ln for ln in lines if ln.get('kind') == 'mc']
    ok = [m for m in mcs if m.get('status') == 'ok' and _executed(m) is not None]
    scenarios = list(dict.fromkeys(ln['scenario'] for ln in sorted(lines, key=lambda x: x['key'])))
    statuses: Dict[str, int] = {}
    for ln in lines:
        statuses[ln.get('status', '?')] = statuses.get(ln.get('status', '?'), 0) + 1
    runs = sorted({m.get('runs') for m in mcs if m.get('runs')})
    seeds = sorted({m.get('seed') for m in mcs if m.get('seed') is not None})
    md = ['# Planner sweep (og-bench)', '',
          f'{len(lines)} tasks in `{RESULTS_FILE}` ({len(plans)} plans, {len(mcs)} Monte '
          f'Carlos; ' + ', '.join(f'{v} {k}' for k, v in sorted(statuses.items())) + f'); '
          f'{", ".join(map(str, runs)) or "—"} runs per Monte Carlo, base seed '
          f'{", ".join(map(str, seeds)) or "—"} (each scenario\'s Monte Carlos share their '
          f'seeds: common random numbers). Σ over t = 1..K; executed = Σ tr MSE of the '
          f'Monte Carlo, planned = Σ tr P⁺ of the plan.', '']

    solver = {_plan_of(p): p.get('plan_status') or p.get('status') for p in plans}

    def plan_status(m: Mapping[str, Any]) -> str:
        return str(solver.get(_plan_of(m)) or '—')

    best = best_executions(ok)
    md += ['## Best plan + filter per scenario', '',
           'Any plan the solver returned counts (as in `og-report-all`), whatever its status.',
           '', '| scenario | best | plan status | executed Σ tr MSE | planned Σ tr P⁺ | ratio | '
           'promise kept |', '|---|---|---|---|---|---|---|']
    for s in scenarios:
        b = best.get(s)
        if b is None:
            md.append(f'| {s} | — (no finished Monte Carlo) | | | | | |')
            continue
        sm, verdict = b['summary'], b.get('verdict') or {}
        kept = {True: 'yes', False: 'no'}.get(verdict.get('kept'), '—')
        md.append(f'| {s} | {_label(b)} | {plan_status(b)} | {fmt(sm.get("sum_mse_trace"))} | '
                  f'{fmt(sm.get("sum_planned_trace"))} | {fmt(sm.get("sum_ratio"), 3)} | '
                  f'{kept} |')

    rates = win_rates(ok)
    md += ['', '## Win rates', '',
           'The fraction of the scenarios (where the planner has a finished Monte Carlo) '
           'whose best execution (any filter) is the planner\'s.', '',
           '| planner | wins | scenarios | win rate |', '|---|---|---|---|']
    for planner, (w, n) in rates.items():
        md.append(f'| {TITLES.get(planner, planner)} | {w} | {n} | '
                  f'{fmt(w / n if n else None, 3)} |')
    md += ['', f'![win rates]({FIGURE_FILES["win_rates"]})', '']
    _win_figure(rates, root / FIGURE_FILES['win_rates'])

    ratios: Dict[str, List[float]] = {}
    for m in sorted(ok, key=lambda m: m['key']):
        r = m['summary'].get('sum_ratio')
        if isinstance(r, (int, float)) and np.isfinite(r):
            ratios.setdefault(_label(m), []).append(float(r))
    rank = {p: i for i, p in enumerate(PLANNERS)}
    order = sorted(ratios, key=lambda k: (rank.get(k.split(' + ')[0], len(rank)), k))
    ratios = {k: ratios[k] for k in order}
    md += ['## Executed / planned', '',
           'Σ tr MSE / Σ tr P⁺ over the scenarios (1: the plan\'s promise is what it '
           'executes; above: it executes worse than it promises).', '',
           '| plan + filter | 25 % | median | 75 % | scenarios |', '|---|---|---|---|---|']
    md += [f'| {k} | {_quartiles(v)} |' for k, v in ratios.items()]
    md += ['', f'![executed / planned]({FIGURE_FILES["ratio"]})', '']
    _boxes(ratios, 'Σ tr MSE / Σ tr P⁺', 'Executed / planned over the scenarios',
           root / FIGURE_FILES['ratio'], log=True)

    collisions = _collision_rows(ok, {_plan_of(p): p for p in plans})
    md += ['## Collisions', '']
    if collisions:
        md += ['Planned: the plan\'s largest per-step bound on the collision probability '
               '(`max_collision_bound`) and its least chance-constraint margin [m] '
               '(`obstacle_margin`, ≥ 0: every constraint holds). Executed: the largest '
               'per-step fraction of runs in collision, with the Monte Carlo\'s interval and '
               'verdict where it gives them, next to δ (the chance constraint\'s bound per '
               'step).', '',
               '| scenario | plan + filter | planned bound | margin | collision fraction | '
               'interval | runs with a collision | δ | ≤ δ | verdict |',
               '|---|---|---|---|---|---|---|---|---|---|'] + collisions
    else:
        md.append('No Monte Carlo counts collisions (no scenario with obstacles, or a core '
                  'without collision counts).')

    md += ['', '## Plans by solver status', '',
           'Per planner, how its plans ended (`time_limit`: stopped at `--plan-time-limit`, '
           'the iterate it had is executed; `iteration_limit`: at 200 iterations).', '']
    md += _status_table(plans)

    times: Dict[str, List[float]] = {}
    for p in sorted(plans, key=lambda p: p['key']):
        if p.get('status') == 'ok' and isinstance(p.get('solve_time'), (int, float)):
            times.setdefault(p['planner'], []).append(float(p['solve_time']))
    times = {k: times[k] for k in _ordered(list(times))}
    md += ['', '## Solve times', '', 'Wall time of each plan [s] (`initial`: its evaluation).',
           '', '| planner | 25 % | median | 75 % | plans | max |', '|---|---|---|---|---|---|']
    md += [f'| {TITLES.get(k, k)} | {_quartiles(v)} | {fmt(max(v), 3)} |'
           for k, v in times.items()]
    md += ['', f'![solve times]({FIGURE_FILES["solve_times"]})', '']
    _boxes(times, 'solve time [s]', 'Solve times', root / FIGURE_FILES['solve_times'],
           log=True)

    md += ['## README table', '', 'Per scenario group (`og-bench report DIR --readme-table` '
           'prints it).', '', readme_table(lines), '## Every Monte Carlo', '']
    for s in scenarios:
        rows = sorted((m for m in ok if m['scenario'] == s), key=_executed)
        if not rows:
            continue
        md += [f'### {s}', '', '| plan + filter | plan status | executed Σ tr MSE | 95 % band | '
               'planned Σ tr P⁺ | ratio | promise kept | used runs |',
               '|---|---|---|---|---|---|---|---|']
        for m in rows:
            sm, verdict = m['summary'], m.get('verdict') or {}
            band = sm.get('sum_mse_trace_band') or [None, None]
            kept = {True: 'yes', False: 'no'}.get(verdict.get('kept'), '—')
            md.append(f'| {_label(m)} | {plan_status(m)} | {fmt(sm.get("sum_mse_trace"))} | '
                      f'[{fmt(band[0])}, {fmt(band[1])}] | {fmt(sm.get("sum_planned_trace"))} | '
                      f'{fmt(sm.get("sum_ratio"), 3)} | {kept} | {sm.get("used_runs")} |')
        md.append('')
    bad = sorted((ln for ln in lines if ln.get('status') not in ('ok',)),
                 key=lambda x: x['key'])
    md += ['## Failed, refused and skipped tasks', '']
    md += ([f'- `{ln["key"]}`: {ln.get("status")}: {ln.get("message", "")}' for ln in bad]
           or ['None.'])
    path = root / REPORT_FILE
    path.write_text('\n'.join(md) + '\n', encoding='utf-8')
    return path
