"""The markdown of the reports: one run's ``report.md`` and the top-level overview.

:func:`render_markdown` writes a run's report from its summary
(:func:`og_planner.report.summary.summarize`): the table of the plans (initial / OG /
T-LQG / lin_aware) — planned ``Σ tr P⁺``, executed ``Σ tr P``, EKF Monte Carlo
``Σ tr MSE`` (with its bootstrap band), executed/planned ratio, NEES summary, solve time,
status — the promise verdicts of every plan with every filter (:func:`promise_table`: EKF,
IEKF and the plan's own filter), per-step tables, and the verdicts on the paper's claims. A
cell whose interval failed its check against independent seed blocks
(:mod:`og_planner.core.evaluation.seed_blocks`) is marked ``⚠ heavy-tailed`` with the
blocks' range and the mean of all their runs (:func:`heavy_tail_flag`,
:func:`seed_blocks_text`).
:func:`top_level_markdown` and :func:`sweep_markdown` write the overview of several
scenarios (claim verdicts, the best executed plan and filter, numbers, every Gramian
measure). For a problem with obstacles both add the executed collisions
(:func:`collision_table`: per plan and filter the Monte Carlo's collision fraction next
to δ with its interval and verdict).
"""
from __future__ import annotations

from typing import Any, Dict, List, Mapping, Sequence, Tuple

from og_planner.core.evaluation.seed_blocks import DOMINANCE_SHARE
from og_planner.core.models.scenarios import PAPER_SCENARIOS
from og_planner.report.claims import CLAIM_METRICS, CLOSE_THRESHOLD, fmt
from og_planner.report.records import FILTER_TITLES, PAPER_LABELS

__all__ = ['ambiguity_lines', 'best_execution_text', 'collision_intro', 'collision_section',
           'collision_table', 'collision_target_text',
           'executions_markdown', 'heavy_tail_flag', 'no_claim_text', 'obstacles_text',
           'promise_table', 'readme_table',
           'render_markdown', 'replanning_section', 'seed_blocks_text', 'sweep_markdown',
           'top_level_markdown']


def _interval(lo_hi: Any, digits: int = 4) -> str:
    return '' if not lo_hi else f' [{fmt(lo_hi[0], digits)}, {fmt(lo_hi[1], digits)}]'


def heavy_tail_flag(check: Any, digits: int = 4) -> str:
    """Return the mark of a cell whose interval failed its seed-block check (else ``''``).

    ``check``: a ``SeedBlockCheck.to_dict()`` (:mod:`og_planner.core.evaluation.seed_blocks`)
    or None. The mark gives the further blocks' range and the mean of every block's runs
    with the robust interval: `` ⚠ heavy-tailed: blocks range a–b; all n runs m [lo, hi]``.
    """
    if not check or not check.get('heavy_tailed'):
        return ''
    lo, hi = check['block_range']
    return (f' ⚠ heavy-tailed: blocks range {fmt(lo, digits)}–{fmt(hi, digits)}; all '
            f'{check["pooled_runs"]} runs {fmt(check["pooled_sum_mse_trace"], digits)}'
            f'{_interval(check["pooled_band"], digits)}')


def seed_blocks_text(checks: Sequence[Any]) -> str:
    """Say how the intervals were checked against seed blocks (``''`` when none was).

    ``checks``: the ``SeedBlockCheck.to_dict()`` of the cells (None: unchecked).
    """
    done = [c for c in checks if c]
    if not done:
        return ''
    c0 = done[0]
    heavy = sum(1 for c in done if c['heavy_tailed'])
    outside = sum(c['outside_blocks'] for c in done)
    return (f'Every interval here was checked against {c0["blocks"]} further independent '
            f'blocks of {c0["runs"]} runs (block b from seed {c0["seed"]} + {c0["runs"]} b; '
            f'og_planner.core.evaluation.seed_blocks). *⚠ heavy-tailed*: the blocks scatter '
            f'more than the band allows (χ² test at {100 * c0["false_alarm"]:g} % false '
            f'alarm) or one run holds more than {100 * DOMINANCE_SHARE:g} % of the pooled '
            f'squared deviations (and more than an exponential tail would); the mark gives '
            f'the blocks\' range and the mean of all '
            f'{c0["pooled_runs"]} runs with its robust interval (the hull of their bootstrap '
            f'band and the batch-means t interval). Heavy-tailed: {heavy} of {len(done)} '
            f'cells; {outside} of {len(done) * c0["blocks"]} blocks lie outside their 95 % '
            f'band (about 17 % do by chance: a block is not the true mean).')


def _filter_list(summary: Mapping[str, Any]) -> str:
    """Name the filters every plan is executed with (``summary['filters']``) in words."""
    names = {'ekf': 'the EKF', 'iekf': 'the iterated EKF (IEKF)', 'slr': 'the SLR filter',
             'gsf': 'the Gaussian-sum filter (GSF)', 'pf': 'the particle filter (PF)'}
    words = [names.get(f, f) for f in summary.get('filters') or ('ekf', 'iekf')]
    return words[0] if len(words) == 1 else ', '.join(words[:-1]) + ' and ' + words[-1]


def _promise_intro(summary: Mapping[str, Any]) -> str:
    factor = summary.get('promise_factor', 1.5)
    return (f'The promise of a plan is its planned Σ tr P⁺: for the paper\'s plans the '
            f'Riccati recursion linearized at the nominal path (it assumes the EKF), for '
            f'lin_aware the linearization-aware covariances (they assume the SLR filter). '
            f'Each plan is executed in the closed loop with {_filter_list(summary)}, and '
            f'with the filter its promise assumes (same seeds for every filter: '
            f'common random numbers). *Promise kept*: MC Σ tr MSE ≤ {factor:g} × planned '
            f'Σ tr P⁺; *kept surely*: the whole 95 % bootstrap interval of the ratio is '
            f'≤ {factor:g}; else *not kept*.' + (
                ' With obstacles the plan also promises a collision probability ≤ δ at '
                'every step: *kept* also needs the Monte-Carlo collision fraction not '
                'significantly above δ (its 95 % interval not wholly above δ), *kept '
                'surely* its whole interval ≤ δ (see "Executed collisions").'
                if summary.get('collisions') else ''))


def obstacles_text(problem: Mapping[str, Any]) -> str:
    """Describe a problem's obstacles in one sentence (``''`` without obstacles)."""
    obstacles = problem.get('obstacles') or []
    if not obstacles:
        return ''
    discs = sum(1 for o in obstacles if o.get('type') == 'disc')
    polygons = len(obstacles) - discs
    return (f'Obstacles: {len(obstacles)} ({discs} disc{"" if discs == 1 else "s"}, '
            f'{polygons} convex polygon{"" if polygons == 1 else "s"}), robot radius '
            f'r = {fmt(problem.get("robot_radius", 0.0))} m, '
            f'collision bound δ = {fmt(problem.get("collision_probability"))} per step '
            '(walls do not occlude the beacons).')


def collision_table(rows: Sequence[Mapping[str, Any]], scenario: str = '') -> List[str]:
    """Return the markdown table lines of the executed collisions.

    ``rows`` are :func:`~og_planner.report.summary.collision_rows` data (per plan, filter
    and replanning mode); a scenario column when ``scenario`` is given.
    """
    head = ('| scenario ' if scenario else '') + \
        ('| plan | executed with | replanning | collision fraction (step) [95 %] | δ | '
         '≤ δ? | runs with a collision |')
    lines = [head, '|' + '---|' * (7 + bool(scenario))]
    for r in rows:
        verdict = r['collision_verdict']
        lines.append(
            (f'| {scenario} ' if scenario else '') +
            f'| {r["title"]} | {r["filter_title"]} | {r["mode"]} | '
            f'{fmt(r["collision_fraction"], 3)} (t = {r["collision_step"]})'
            f'{_interval(r["collision_interval"], 3)} | {fmt(r["collision_probability"])} | '
            f'{"**" + verdict + "**" if verdict == "refuted" else verdict} | '
            f'{100 * float(r["runs_with_collision"]):.3g} % |')
    return lines


def collision_intro(rows: Sequence[Mapping[str, Any]]) -> str:
    """Say how the collisions were counted and judged (the collision table's paragraph)."""
    runs = rows[0]['runs'] if rows else 0
    return ('Every Monte-Carlo run (N = ' + str(runs) + ', the same seeds as above) is '
            'in collision at step t when the robot, a disc of radius r at its true '
            'position, overlaps an obstacle (the simulation counts collisions, the robot '
            'is not stopped by a wall). *Collision fraction*: the largest over t = 1..K '
            'of the fraction of runs in collision at step t (the chance constraint bounds '
            'each step\'s probability by δ), with its step; [95 %]: simultaneous '
            'Clopper-Pearson intervals of every step (Bonferroni over the K steps), so the '
            'largest step probability lies in it with ≥ 95 %. *≤ δ?*: *confirmed* (the '
            'interval ≤ δ), *refuted* (the interval > δ: the plan breaks its collision '
            'promise) or *undecided* at this number of runs. *Runs with a collision*: at '
            'any step t = 1..K.')


def collision_target_text(promise: Sequence[Mapping[str, Any]]) -> str:
    """Sum up the issue's target: collision fraction ≤ δ where the promise is kept.

    ``promise``: :func:`~og_planner.report.summary.promise_rows` rows of problems with
    obstacles (rows without collision keys are skipped); ``''`` when there is none.
    """
    rows = [r for r in promise if r.get('collision_verdict') is not None]
    if not rows:
        return ''
    kept = [r for r in rows if r['ratio_kept']]
    below = sum(1 for r in kept if r['collision_fraction'] <= r['collision_probability'])
    counts = {v: sum(1 for r in rows if r['collision_verdict'] == v)
              for v in ('confirmed', 'undecided', 'refuted')}
    return (f'Of {len(rows)} plan × filter executions, the collision bound is confirmed in '
            f'{counts["confirmed"]}, undecided in {counts["undecided"]}, refuted in '
            f'{counts["refuted"]}; of the {len(kept)} whose covariance promise is kept '
            f'(ratio ≤ the factor), {below} have a collision fraction ≤ δ.')


def collision_section(summary: Mapping[str, Any]) -> List[str]:
    """Return the section "Executed collisions" (empty for a problem without obstacles)."""
    rows = summary.get('collisions') or []
    if not rows:
        return []
    lines = ['## Executed collisions', '', collision_intro(rows), '']
    lines += collision_table(rows)
    target = collision_target_text(summary.get('promise') or [])
    if target:
        lines += ['', target]
    truth = [(pl['title'], pl['truth_collision_steps']) for pl in summary['plans']
             if pl.get('truth_collision_steps') is not None]
    if truth:
        lines += [''] + [f'- {title}, the one execution (ground truth): '
                         + (f'in collision at steps {steps}' if steps else 'no collision')
                         + '.' for title, steps in truth]
    return lines


def promise_table(rows: Sequence[Mapping[str, Any]], scenario: str = '') -> List[str]:
    """Return the markdown table lines of promise verdicts.

    ``rows`` are :func:`~og_planner.report.summary.promise_rows` data; a scenario column
    when ``scenario`` is given.
    """
    head = ('| scenario ' if scenario else '') + \
        ('| plan | promise assumes | planned Σ tr P⁺ | executed with | MC Σ tr MSE [95 %] | '
         'ratio [95 %] | promise |')
    lines = [head, '|' + '---|' * (7 + bool(scenario))]
    for r in rows:
        lines.append(
            (f'| {scenario} ' if scenario else '') +
            f'| {r["title"]} | {FILTER_TITLES.get(r["plan_filter"], r["plan_filter"])} | '
            f'{fmt(r["planned_sum_trace"])} | {r["filter_title"]} | '
            f'{fmt(r["executed_sum_mse"])}{_interval(r["executed_interval"])}'
            f'{heavy_tail_flag(r.get("seed_blocks"))} | '
            f'{fmt(r["ratio"], 3)}{_interval(r["ratio_interval"], 3)}'
            f'{" ⚠" if heavy_tail_flag(r.get("seed_blocks")) else ""} | '
            f'{"**" + r["verdict"] + "**" if r["kept"] else r["verdict"]} |')
    return lines


def ambiguity_lines(rows: Sequence[Mapping[str, Any]]) -> List[str]:
    """Return the ambiguous steps per plan and filter (empty when no execution had one).

    ``rows``: :func:`~og_planner.report.summary.promise_rows` (``ambiguous_steps``,
    ``ambiguous_runs``); a step is ambiguous when a second mode of the belief carried weight
    (:func:`og_planner.core.estimation.gaussian_sum.ambiguous_modes`,
    :func:`og_planner.core.estimation.particle.cloud_ambiguous`: the multi-modal filters).
    """
    hit = [r for r in rows if r.get('ambiguous_steps')]
    if not hit:
        return []
    lines = ['', 'Ambiguous beliefs (a second mode carried ≥ 5 % of the weight after the '
             'step), per plan and filter:', '',
             '| plan | executed with | ambiguous (run, step) pairs | runs with one |',
             '|---|---|---|---|']
    for r in hit:
        lines.append(f'| {r["title"]} | {r["filter_title"]} | {int(r["ambiguous_steps"])} | '
                     f'{int(r.get("ambiguous_runs") or 0)} of {r.get("runs", "?")} |')
    return lines


def _fraction(v: Any) -> str:
    return '—' if v is None else f'{100 * float(v):.0f} %'


#: What each replanning mode of a report does (:data:`og_planner.report.records.REPLAN_POLICIES`).
_MODE_TEXT = {'deviation': '*deviation*: when the NIS of the last 5 updates leaves its '
                           'two-sided 99 % χ² band or the estimate is more than 3 σ of the '
                           'planned P from the plan',
              'every step': '*every step*: after every update',
              'deviation-always': '*deviation-always*: on deviation, following every '
                                  'successful replan and refusing a goal out of reach (the '
                                  'policy before issue 22)'}


def _replan_counts(r: Mapping[str, Any]) -> str:
    """Return ``attempted / accepted / rejected / failed (kinds)`` of a replanning row."""
    if 'attempted_replans' not in r:  # a summary written before issue 22
        return f'— / — / — / {r["failed_replans"]}'
    kinds = ', '.join(f'{k}: {v}' for k, v in (r.get('replan_failure_kinds') or {}).items())
    return (f'{r["attempted_replans"]} / {r["accepted_replans"]} / {r["rejected_replans"]} / '
            f'{r["failed_replans"]}' + (f' ({kinds})' if kinds else ''))


def _ambiguous_cell(r: Mapping[str, Any]) -> str:
    """Return the ambiguous (run, step) pairs of a multi-modal filter's cell, else ``—``."""
    if not r.get('multimodal'):
        return '—'
    return str(int(r.get('ambiguous_steps') or 0))


def _ratio_cell(r: Mapping[str, Any]) -> str:
    """Return ``ratio [95 %]: verdict`` of a replanning row (``—`` without a verdict)."""
    if r.get('ratio') is None:
        return '—'
    verdict = r['verdict']
    return (f'{fmt(r["ratio"], 3)}{_interval(r.get("ratio_interval"), 3)}: '
            + (f'**{verdict}**' if r.get('kept') else verdict))


def replanning_section(rows: Sequence[Mapping[str, Any]]) -> List[str]:
    """Return the section "Executed with and without replanning" (empty without rows).

    ``rows``: :func:`og_planner.report.summary.replanning_rows` (per plan × filter ×
    mode); one table row each.
    """
    if not rows:
        return []
    r0 = rows[0]
    modes = list(dict.fromkeys(r['mode'] for r in rows))
    filters = list(dict.fromkeys(r['filter_title'] for r in rows if r['mode'] != 'off'))
    lines = ['## Executed with and without replanning', '',
             f'Each plan executed {r0["runs"]} times (Monte-Carlo seed {r0["seed"]}, the same '
             'seeds in every mode and with every filter: common random numbers) with each '
             f'filter it replans with ({", ".join(filters)}): without replanning '
             "(*off*), and replanning from the current belief with the plan's objective "
             '(og_planner.core.execution.replanning; '
             + '; '.join(_MODE_TEXT.get(m, f'*{m}*') for m in modes if m != 'off')
             + '). *Ratio*: MC Σ tr MSE / the plan\'s planned Σ tr P⁺ (its promise, also '
             'when it replans), with the promise verdict. *Success*: the '
             "execution's verdict (NIS windows consistent, the final estimate inside the "
             'goal ball at 99 % confidence of the last prediction; docs/REPLANNING.md). '
             '*Within 3 σ*: runs whose final error x_K − x̂_K lies within 3 σ of the final P. '
             '*Replans*: attempted / accepted (followed) / rejected (the new plan predicted '
             'no better than continuing the current one from the same belief) / failed (the '
             'failures by kind in brackets). *Ambiguous*: (run, step) pairs whose belief had '
             'a second mode with ≥ 5 % of the weight (multi-modal filters only).',
             '',
             '| plan | filter | replanning | MC Σ tr MSE [95 % band] | ratio [95 %]: promise '
             '| success | within 3 σ | replans per run | replans: attempted / accepted / '
             'rejected / failed | ambiguous | median replan [ms] |',
             '|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        band = r.get('executed_interval')
        lat = r.get('replan_latency_median')
        lines.append(
            f'| {r["title"]} | {r["filter_title"]} | {r["mode"]} | '
            f'{fmt(r["executed_sum_mse"])}'
            f'{" [" + fmt(band[0]) + ", " + fmt(band[1]) + "]" if band else ""}'
            f'{heavy_tail_flag(r.get("seed_blocks"))} | {_ratio_cell(r)} | '
            f'{_fraction(r["success_fraction"])} | {_fraction(r["within_sigma_fraction"])} | '
            f'{r["replans_per_run"]:.2f} | {_replan_counts(r)} | {_ambiguous_cell(r)} | '
            f'{"—" if lat is None else f"{1e3 * lat:.1f}"} |')
    return lines


def _mode_text(mode: str) -> str:
    """Say how a cell was executed: ``without replanning`` or ``replanning on <mode>``."""
    return 'without replanning' if mode == 'off' else f'replanning on {mode}'


def best_execution_text(best: Mapping[str, Any]) -> str:
    """One sentence on the plan and filter with the lowest executed Σ tr MSE.

    With a ``mode`` (:func:`~og_planner.report.summary.lowest_executed`) it says how the
    cell was executed (without replanning or replanning on which mode).
    """
    mode = f', {_mode_text(best["mode"])}' if best.get('mode') else ''
    return (f'{best["title"]} executed with the {best["filter_title"]}{mode}: MC Σ tr MSE '
            f'{fmt(best["executed_sum_mse"])}{_interval(best["executed_interval"])}, planned '
            f'Σ tr P⁺ {fmt(best["planned_sum_trace"])}, ratio {fmt(best["ratio"], 3)}'
            f'{_interval(best["ratio_interval"], 3)}: promise {best["verdict"]}'
            f'{heavy_tail_flag(best.get("seed_blocks"))}')


def _promise_mark(r: Mapping[str, Any]) -> str:
    """``✓✓`` promise kept surely, ``✓`` kept, ``''`` not kept (:func:`readme_table`)."""
    return ' ✓✓' if r.get('kept_surely') else ' ✓' if r.get('kept') else ''


def _best_cell(cells: Sequence[Mapping[str, Any]], with_mode: bool,
               lowest: Any) -> str:
    """Return ``FILTER Σ tr MSE (ratio) marks`` of the lowest of ``cells`` (``—``: none)."""
    finite = [c for c in cells if c.get('executed_sum_mse') is not None]
    if not finite:
        return '—'
    c = min(finite, key=lambda r: float(r['executed_sum_mse']))
    value = fmt(c['executed_sum_mse'], 3)
    if lowest is not None and c['executed_sum_mse'] == lowest:
        value = f'**{value}**'
    mode = f', {c["mode"]}' if with_mode else ''
    return (f'{c["filter_title"]} {value} ({fmt(c["ratio"], 3)}{mode}){_promise_mark(c)}'
            f'{" ⚠" if heavy_tail_flag(c.get("seed_blocks")) else ""}')


def readme_table(scenarios: Mapping[str, Mapping[str, Any]]) -> List[str]:
    """Return the compact table of every plan × filter without and with replanning.

    For the README: per scenario and plan, the filter with the lowest executed Σ tr MSE
    without replanning and the one with replanning (over every filter and replanning
    mode), each as ``FILTER Σ tr MSE (executed / planned ratio)``; the scenario's lowest
    of all in bold.

    Parameters
    ----------
    scenarios : mapping
        Scenario name -> its summary, with ``promise``
        (:func:`~og_planner.report.summary.promise_rows`) and ``replanning``
        (:func:`~og_planner.report.summary.replanning_rows`): the ``scenarios`` of
        ``og-report-all``'s top-level ``summary.json``, or ``{name: summary.json}`` of
        scenario reports.

    Returns
    -------
    list of str
        A legend line, a blank line and the table (no lines without any cell).
    """
    rows = []
    modes = {r['mode'] for s in scenarios.values() for r in s.get('replanning') or []
             if r['mode'] != 'off'}
    filters = list(dict.fromkeys(r['filter_title'] for s in scenarios.values()
                                 for r in s.get('promise') or []))
    for name, s in scenarios.items():
        promise = [{**r, 'mode': 'off'} for r in s.get('promise') or []]
        replanned = [r for r in s.get('replanning') or []
                     if r['mode'] != 'off' and r.get('ratio') is not None]
        values = [float(r['executed_sum_mse']) for r in promise + replanned
                  if r.get('executed_sum_mse') is not None]
        lowest = min(values) if values else None
        for label in dict.fromkeys(r['label'] for r in promise):
            off = [r for r in promise if r['label'] == label]
            on = [r for r in replanned if r['label'] == label]
            rows.append(f'| {name} | {off[0]["title"]} | {fmt(off[0]["planned_sum_trace"], 3)} '
                        f'| {_best_cell(off, False, lowest)} | '
                        f'{_best_cell(on, len(modes) > 1, lowest) if modes else "—"} |')
    if not rows:
        return []
    r0 = next((r for s in scenarios.values() for r in s.get('promise') or []), {})
    runs, factor = r0.get('runs', '?'), float(r0.get('factor') or 1.5)
    legend = (f'Per plan, the filter (of {", ".join(filters)}) with the lowest Monte-Carlo '
              f'Σ tr MSE ({runs} runs, the same seeds for every cell), executed without and '
              'with replanning' + (f' ({", ".join(sorted(modes))})' if modes else '')
              + f'; brackets: executed / planned Σ tr P⁺; ✓ promise kept (ratio ≤ {factor:g}), '
              f'✓✓ kept surely (its 95 % interval ≤ {factor:g}); bold: the scenario\'s lowest; '
              '⚠: heavy-tailed (its seed blocks disagree with its interval).')
    head = ['| scenario | plan | planned Σ tr P⁺ | without replanning | with replanning |',
            '|---|---|---|---|---|']
    return [legend, ''] + head + rows


def no_claim_text(scenario: str) -> str:
    """Say that a scenario has no paper claim (it is not one of the paper's scenarios)."""
    return (f'No paper claim: {scenario} is not one of the paper\'s scenarios '
            f'({", ".join(PAPER_SCENARIOS)}), which its Section V claims are about; its plans '
            'are compared by their numbers and promises only.')


def _claims_table(claims: Sequence[Mapping[str, Any]], with_scenario: bool = False) -> List[str]:
    """Return the markdown table lines of claim verdicts (``ClaimVerdict.to_dict()`` data)."""
    head = ('| scenario |' if with_scenario else '|') + \
        ' claim (paper Sec. V) | judged on | verdict | numbers |'
    lines = [head, '|' + '---|' * (5 if with_scenario else 4)]
    for c in claims:
        verdict = {'confirmed': '**confirmed**', 'not confirmed': '**not confirmed**'}.get(
            c['verdict'], c['verdict'])
        metric = CLAIM_METRICS.get(c['metric'], c['metric'])
        lines.append(('| ' + c['scenario'] + ' ' if with_scenario else '') +
                     f'| {c["statement"]} | {metric} | {verdict} | {c["detail"]} |')
    return lines


def _replans_text(ex: Mapping[str, Any]) -> str:
    parts = [(f'step {r["step"]} → revision {r["revision"]}' if r['ok']
              else f'step {r["step"]}: failed, on revision {r["revision"]}')
             + (f' ({r["reason"]})' if r['reason'] else '')
             for r in ex.get('replans') or []]
    return '; '.join(parts) or 'none'


def executions_markdown(summary: Mapping[str, Any]) -> List[str]:
    """Return the "Executions" section: every recorded execution, by identity.

    Only for bags whose executions were matched by their events (``matched ==
    'identity'``); a report of a bag matched by order (one execution per plan, in the plan
    table already) has no such section, as before. Per execution: its id, plan and plan
    id, outcome, steps, the revisions followed and the replans (step, revision, reason),
    executed ``Σ tr P`` against the planned ``Σ tr P⁺`` of the revisions in force; for an
    execution with replans the per-step table of the revision in force; for a problem with
    obstacles the steps at which its ground truth is in collision.
    """
    rows = [e for e in summary.get('executions') or [] if e.get('matched') == 'identity']
    if not rows:
        return []
    lines = ['', '## Executions', '',
             f'{len(rows)} executions recorded, each matched to its plan by the ids of its '
             'execution_events (started … final event). Sums over the executed steps '
             't = 1..k; *planned Σ tr P⁺*: the plan revision in force at each step (a '
             'replan from step s covers s up to the next replan).', '',
             '| # | execution | plan | plan id | outcome | steps | revisions followed | '
             'replans (step → revision: reason) | executed Σ tr P | planned Σ tr P⁺ (in '
             'force) | ratio |', '|---|---|---|---|---|---|---|---|---|---|---|']
    for e in rows:
        lines.append(
            f'| {e["index"]} | `{e["execution_id"][:8]}` | {e["plan_title"] or "—"} | '
            f'`{e["plan_id"] or "—"}` | {e["outcome"]} | {e["steps"]} | '
            f'{", ".join(str(r) for r in e["revisions_followed"]) or "—"} | '
            f'{_replans_text(e)} | {fmt(e["sum_executed_trace"])} | '
            f'{fmt(e["sum_planned_trace"])} | {fmt(e["ratio"], 3)} |')
    for e in rows:
        extra = [f'Execution {e["index"]} (`{e["execution_id"]}`): {e["outcome"]}'
                 + (f': {e["message"]}' if e['message'] else '') + '.']
        if e.get('collision_steps') is not None:
            extra.append('Ground truth: ' + (f'in collision at steps {e["collision_steps"]}.'
                                             if e['collision_steps'] else 'no collision.'))
        elif 'collision_steps' in e:
            extra.append('Ground truth: not recorded (its collisions cannot be counted).')
        extra += [f'Note: {n}' for n in e.get('notes') or []]
        lines += [''] + extra
        if e.get('replans') and e.get('executed_trace'):
            lines += ['', '| t | revision in force | planned tr P⁺ | executed tr P |',
                      '|---|---|---|---|']
            for t, rev, pl, ex in zip(e['step_numbers'], e['revision_in_force'],
                                      e['planned_trace'], e['executed_trace']):
                lines.append(f'| {t} | {rev} | {fmt(pl)} | {fmt(ex)} |')
    return lines


def render_markdown(summary: Mapping[str, Any]) -> str:
    """Return the ``report.md`` text of a summary.

    Parameters
    ----------
    summary : mapping
        :func:`summarize` output.

    Returns
    -------
    str
    """
    p = summary['problem']
    horizon = int(p['horizon'])
    rows = summary['table']
    runs = summary['monte_carlo_runs']
    lines = [f'# Run report: {summary.get("scenario") or "custom problem"}', '',
             f'Source: {summary.get("source") or "—"}. Created {summary["created"]}.', '',
             f'Problem: {p["motion_model"]}, {p["observation_model"]} observations of '
             f'{len(p["landmarks"])} landmarks {p["landmarks"]}, K = {horizon}, '
             f'Σx0 = {p["initial_covariance"]}, Σω = {p["process_noise"]}, '
             f'σν = {p["measurement_noise"]} (variance per landmark).'
             + (' ' + obstacles_text(p) if p.get('obstacles') else ''), '',
             f'Seeds: execution {summary["seeds"].get("execution")}, Monte Carlo '
             f'{summary["seeds"].get("monte_carlo")} (run i is reset with seed + i); '
             f'{runs} Monte-Carlo runs per plan; tracker LQR weights W_x = '
             f'{summary["lqr_state_weight"]}, W_u = {summary["lqr_control_weight"]}.', '']
    timing = summary.get('timing') or {}
    if timing:
        lines += ['Wall time: ' + ', '.join(f'{k} {v:.2f} s' for k, v in timing.items()) +
                  '.', '']
    lines += ['## Planned vs executed', '',
              'Sums over t = 1..K. *Executed Σ tr P*: the one execution of the plan, with '
              'the filter named in the column (source in the per-plan section). *MC Σ tr '
              'MSE*: Monte-Carlo mean of Σ_t ‖x_t − x̂_t‖² with the EKF (the paper\'s '
              'execution) and its 95 % bootstrap band; the other filters follow below. '
              '*Ratio*: MC Σ tr MSE / planned Σ tr P⁺ (1 when the plan predicts the executed '
              'error). *NEES*: the per-step mean NEES over the runs, min–max over t = 1..K, '
              'against the two-sided 99 % band of the mean (consistent: inside, ≈ n_x).', '',
              '| plan | status | iterations | solve time [ms] | planned Σ tr P⁺ | executed '
              'Σ tr P (filter) | MC Σ tr MSE [95 % band] | MC mean-EKF Σ tr P | ratio | mean '
              'NEES (99 % band) | steps outside band |',
              '|---|---|---|---|---|---|---|---|---|---|---|']
    executed_filter = {pl['label']: (pl.get('executed') or {}).get('filter', 'ekf')
                       for pl in summary['plans']}
    for r in rows:
        band = r['mc_sum_mse_trace_band']
        nees = ('—' if r['mean_nees_min'] is None else
                f'{fmt(r["mean_nees_min"], 3)}–{fmt(r["mean_nees_max"], 3)} '
                f'({fmt(r["nees_band"][0], 3)}–{fmt(r["nees_band"][1], 3)})')
        outside = ('—' if r['nees_outside_steps'] is None
                   else f'{len(r["nees_outside_steps"])}/{horizon}')
        st = '—' if r['solve_time'] is None else f'{1e3 * r["solve_time"]:.1f}'
        lines.append(
            f'| {r["title"]} | {r["status"]} | '
            f'{r["iterations"] if r["iterations"] is not None else "—"}'
            f' | {st} | {fmt(r["sum_planned_trace"])} | {fmt(r["sum_executed_trace"])}'
            f'{_executed_filter(r, executed_filter)} | '
            f'{fmt(r["mc_sum_mse_trace"])}'
            f'{" [" + fmt(band[0]) + ", " + fmt(band[1]) + "]" if band else ""}'
            f'{heavy_tail_flag(r.get("mc_seed_blocks"))} | '
            f'{fmt(r["mc_sum_mean_P_trace"])} | {fmt(r["ratio"], 3)} | {nees} | {outside} |')
    promise = summary.get('promise') or []
    blocks = seed_blocks_text([r.get('seed_blocks') for r in promise])
    if blocks:
        lines += ['', blocks]
    lines += executions_markdown(summary)
    lines += ['', '## Promise kept? Every plan with every filter', '', _promise_intro(summary),
              '']
    if promise:
        lines += promise_table(promise)
        lines += ['', 'Lowest executed Σ tr MSE without replanning: ' +
                  best_execution_text(summary['best_execution']) + '.']
    else:
        lines.append('No Monte Carlo: no promise to judge.')
    section = collision_section(summary)
    if section:
        lines += [''] + section
    lines += ambiguity_lines(promise)
    section = replanning_section(summary.get('replanning') or [])
    if section:
        lines += [''] + section
    lowest = summary.get('lowest_executed')
    if lowest and section:
        lines += ['', 'Lowest executed Σ tr MSE of every plan × filter × replanning mode: '
                  + best_execution_text(lowest) + '.']
    lines += ['', '## The paper\'s claims', '']
    claims = summary['claims']
    if claims:
        lines += [f'Close means a relative spread (max − min)/min ≤ '
                  f'{summary["close_threshold"]:.0%}. Primary verdict: on the planned '
                  'Σ tr P⁺ (what the paper\'s Figs. 2/4 show); second row: the same claim '
                  'on the executed Monte-Carlo Σ tr MSE.', '']
        lines += _claims_table(claims)
        lines += [''] + [f'- {c["claim"]}: {c["source"]}' for c in claims
                         if c['metric'] == 'sum_planned_trace']
    else:
        lines.append(no_claim_text(summary.get('scenario') or 'this problem'))
    lines += ['', '## Consistency of the EKF', '']
    for r in rows:
        if r['mean_nees_min'] is None:
            continue
        out = r['nees_outside_steps']
        singular = (f'; {r["singular_steps"]} predict-only steps (state on a landmark)'
                    if r['singular_steps'] else '')
        verdict = ('consistent (every step inside the band)' if not out else
                   f'NOT consistent at steps {out}')
        lines.append(f'- {r["title"]}: mean NEES {fmt(r["mean_nees_min"], 3)}–'
                     f'{fmt(r["mean_nees_max"], 3)} over t = 1..{horizon} '
                     f'(n_x = {len(p["start_mean"])};'
                     f' band {fmt(r["nees_band"][0], 3)}–{fmt(r["nees_band"][1], 3)}): '
                     f'{verdict}; executed/planned ratio {fmt(r["ratio"], 3)}{singular}.')
    lines += ['', '## Per plan', '']
    for plan in summary['plans']:
        mc = plan.get('monte_carlo')
        ex = plan.get('executed')
        lines += [f'### {plan["title"]}', '',
                  f'objective `{plan["objective"]}`'
                  f'{" / " + plan["measure"] if plan["measure"] else ""},'
                  f' status {plan["status"]}, objective value {fmt(plan["objective_value"])}'
                  f'{": " + plan["message"] if plan["message"] else ""}.']
        flt = FILTER_TITLES.get(plan.get('filter', 'ekf'), plan.get('filter', 'ekf'))
        lines.append(f'Its planned covariances (the promise) assume the {flt} filter.')
        if ex is not None:
            eflt = ex.get('filter', 'ekf')
            lines.append(f'Execution: {ex["source"]} with the '
                         f'{FILTER_TITLES.get(eflt, eflt)} (reset seed '
                         f'{plan["execution_seed"]}), {ex["steps"]} steps'
                         f'{"; " + ex["message"] if ex["message"] else ""}.')
        rc = plan.get('replay_check')
        if rc:
            if 'error' in rc:
                lines.append(f'Offline replay of seed {rc["seed"]}: failed: {rc["error"]}.')
            else:
                lines.append(
                    f'Offline replay with seed {rc["seed"]} (the same true system, '
                    f'{FILTER_TITLES.get(rc.get("filter", "ekf"), rc.get("filter"))} and '
                    f'LQG offline): max |Δx̂| = {rc["max_abs_mean_diff"]:.3g}, max |ΔP| = '
                    f'{rc["max_abs_cov_diff"]:.3g}'
                    + (f', max |Δx_true| = {rc["max_abs_truth_diff"]:.3g}'
                       if 'max_abs_truth_diff' in rc else '') + '.')
        for note in plan.get('notes') or []:
            lines.append(f'Note: {note}')
        hits = (mc or {}).get('collision_fraction_per_step')
        lines += ['', '| t | planned tr P⁺ | executed tr P | MC tr MSE | MC mean tr P | '
                  'ratio | mean NEES |' + (' MC in collision |' if hits else ''),
                  '|---|---|---|---|---|---|---|' + ('---|' if hits else '')]
        for t in range(len(plan['planned_trace'])):
            et = ex['trace'][t] if ex is not None and t < len(ex['trace']) else None
            lines.append(
                f'| {t} | {fmt(plan["planned_trace"][t])} | {fmt(et)} | '
                f'{fmt(mc["mse_trace"][t]) if mc else "—"} | '
                f'{fmt(mc["mean_P_trace"][t]) if mc else "—"} | '
                f'{fmt(mc["ratio"][t], 3) if mc else "—"} | '
                f'{fmt(mc["mean_nees"][t], 3) if mc else "—"} |'
                + (f' {fmt(hits[t], 3)} |' if hits else ''))
        lines.append('')
    notes = summary.get('notes') or []
    if notes:
        lines += ['## Notes', ''] + [f'- {n}' for n in notes] + ['']
    lines += ['## Figures', '',
              '- `trajectories.png`: landmarks (light discs), start (green diamond), goal '
              'region (purple circle), initial path (dashed orange), optimized paths (solid), '
              '1-σ ellipses of P⁺ along each.',
              '- `trace_planned.png`: planned tr P⁺_t of the three plans.',
              '- `planned_vs_executed.png`: planned tr P⁺_t, Monte-Carlo tr MSE_t with its '
              '95 % bootstrap percentile band (1000 resamples of the runs) and the 10–90 % '
              'percentile range of the per-run ‖x_t − x̂_t‖², mean EKF tr P_t, executed EKF '
              'tr P_t.',
              '- `nees.png`: mean NEES per step and the 99 % band of the mean.']
    if 'replanning' in summary['figures']:
        lines.append('- `replanning.png`: Monte-Carlo Σ tr MSE of every plan without and '
                     'with replanning, its 95 % bootstrap band, the success fraction beside.')
    if 'collisions' in summary['figures']:
        lines.append('- `collisions.png`: the fraction of the Monte-Carlo runs in collision '
                     'at each step, per plan, filter and replanning mode, against δ (with '
                     'the 95 % interval of each maximum); `trajectories.png` draws the '
                     'obstacles (grey) and the robot disc at the start and at every planned '
                     'mean (dashed outlines).')
    lines.append('')
    for key, name in summary['figures'].items():
        lines.append(f'![{key}]({name})')
    return '\n'.join(lines) + '\n'


def _executed_filter(row: Mapping[str, Any], filters: Mapping[str, str]) -> str:
    """`` (EKF)`` after an executed sum: the filter of that execution."""
    if row['sum_executed_trace'] is None:
        return ''
    name = filters.get(row['label'], 'ekf')
    return f' ({FILTER_TITLES.get(name, name)})'


def _planning_time_text(summary: Dict[str, Any]) -> str:
    """Say how long the scenario's planning took.

    The offline report's wall time, or for a run through the ROS graph (planned by the
    planner node, no wall time of its own) the sum of the plans' solve times.
    """
    wall = (summary.get('timing') or {}).get('planning')
    if wall is not None:
        return f'planning {wall:.2f} s'
    solve = [p.get('solve_time') for p in summary.get('plans', [])]
    solve = [float(v) for v in solve if v is not None]
    if not solve:
        return 'planning time not recorded'
    return f'planner node solve time {sum(solve):.3f} s'


def top_level_markdown(results: Sequence[Tuple[str, Dict[str, Any]]], runs: int,
                       intro: str) -> str:
    """Return the top-level ``report.md`` of several scenarios (without the measure sweep).

    Parameters
    ----------
    results : sequence of (str, dict)
        ``(scenario, summary)`` pairs.
    runs : int
        Monte-Carlo runs per plan.
    intro : str
        How the runs were made (the first paragraph).

    Returns
    -------
    str
    """
    lines = ['# og_planner: the paper\'s Section V claims, re-run', '', intro, '',
             f'Claims are judged on the planned Σ_{{t=1..K}} tr P⁺_t (the quantity of the '
             f'paper\'s Figs. 2/4); the same claims on the Monte-Carlo Σ tr MSE of the '
             f'executions follow as a second check. "Close" means (max − min)/min ≤ '
             f'{CLOSE_THRESHOLD:.0%}.', '', '## Verdicts', '']
    primary = [c for _, s in results for c in s['claims'] if c['metric'] == 'sum_planned_trace']
    secondary = [c for _, s in results for c in s['claims']
                 if c['metric'] == 'mc_sum_mse_trace']
    no_claims = [f'| {name} | — | — | no paper claim | not one of the paper\'s scenarios |'
                 for name, s in results if not s['claims']]
    lines += _claims_table(primary, with_scenario=True) + no_claims
    lines += ['', '### The same claims on the executed error (Monte Carlo)', '']
    lines += _claims_table(secondary, with_scenario=True) + no_claims
    replanning = any(s.get('replanning') for _, s in results)
    lines += ['', '## Lowest executed error and the promise', '',
              'Per scenario, the plan, filter and replanning mode with the lowest Monte-Carlo '
              'Σ tr MSE among every plan executed with every filter'
              + (', without and with replanning' if replanning else '')
              + ', and whether it kept its plan\'s promise (ratio ≤ the factor; *kept '
              'surely*: its whole 95 % interval); '
              + ('then the lowest without replanning; ' if replanning else '')
              + 'last the best of the paper\'s three plans as the paper executes them (EKF, '
              'without replanning).', '',
              '| scenario | lowest executed | ' + ('lowest without replanning | '
                                                 if replanning else '')
              + 'best paper plan (EKF) |', '|---|---|---|' + ('---|' if replanning else '')]
    for name, s in results:
        rows = s.get('promise') or []
        best = s.get('best_execution')
        lowest = s.get('lowest_executed') or ({**best, 'mode': 'off'} if best else None)
        paper = [r for r in rows if r['filter'] == 'ekf' and r['label'] in PAPER_LABELS]
        paper_best = min(paper, key=lambda r: r['executed_sum_mse']) if paper else None
        lines.append(f'| {name} | {best_execution_text(lowest) if lowest else "—"} | '
                     + (f'{best_execution_text(best) if best else "—"} | ' if replanning
                        else '')
                     + f'{best_execution_text(paper_best) if paper_best else "—"} |')
    compact = readme_table({name: s for name, s in results})
    if compact and replanning:
        lines += ['', '### Each plan × filter without and with replanning (the best filter)',
                  ''] + compact
    lines += ['', '### Promise kept? Every plan with every filter', '',
              _promise_intro(results[0][1] if results else {}), '']
    for i, (name, s) in enumerate(results):
        lines += promise_table(s.get('promise') or [], scenario=name)[0 if i == 0 else 2:]
    blocks = seed_blocks_text([r.get('seed_blocks') for _, s in results
                               for r in s.get('promise') or []])
    if blocks:
        lines += ['', blocks]
    with_obstacles = [(name, s) for name, s in results if s.get('collisions')]
    if with_obstacles:
        lines += ['', '## Executed collisions', '',
                  collision_intro(with_obstacles[0][1]['collisions']), '']
        for i, (name, s) in enumerate(with_obstacles):
            lines += collision_table(s['collisions'], scenario=name)[0 if i == 0 else 2:]
        target = collision_target_text([r for _, s in with_obstacles
                                        for r in s.get('promise') or []])
        if target:
            lines += ['', target]
    lines += ['', '## Numbers (EKF executions)', '',
              '| scenario | plan | status | planned Σ tr P⁺ | MC Σ tr MSE [95 % band] | ratio '
              '| mean NEES t=1..K | steps outside 99 % band | MC time [s] |',
              '|---|---|---|---|---|---|---|---|---|']
    for name, s in results:
        horizon = int(s['problem']['horizon'])
        for r in s['table']:
            band = r['mc_sum_mse_trace_band']
            mc_time = next((p['monte_carlo']['elapsed'] for p in s['plans']
                            if p['label'] == r['label'] and p['monte_carlo']), None)
            lines.append(
                f'| {name} | {r["title"]} | {r["status"]} | {fmt(r["sum_planned_trace"])} | '
                f'{fmt(r["mc_sum_mse_trace"])}'
                f'{" [" + fmt(band[0]) + ", " + fmt(band[1]) + "]" if band else ""}'
                f'{heavy_tail_flag(r.get("mc_seed_blocks"))} | '
                f'{fmt(r["ratio"], 3)} | '
                f'{fmt(r["mean_nees_min"], 3)}–{fmt(r["mean_nees_max"], 3)} | '
                f'{"—" if r["nees_outside_steps"] is None else len(r["nees_outside_steps"])}'
                f'/{horizon}'
                f' | {fmt(mc_time, 3)} |')
    lines += ['', '## EKF consistency', '',
              'For a consistent EKF the mean NEES is ≈ n_x (the state dimension: '
              + ', '.join(f'{name} {len(s["problem"]["start_mean"])}' for name, s in results)
              + ') and inside the 99 % band of the mean over the runs at every step.', '']
    for name, s in results:
        for r in s['table']:
            if r['nees_outside_steps'] is None:
                continue
            horizon = int(s['problem']['horizon'])
            n_out = len(r['nees_outside_steps'])
            lines.append(f'- {name}, {r["title"]}: mean NEES {fmt(r["mean_nees_min"], 3)}–'
                         f'{fmt(r["mean_nees_max"], 3)} (band {fmt(r["nees_band"][0], 3)}–'
                         f'{fmt(r["nees_band"][1], 3)}), outside at {n_out}/{horizon} steps; '
                         f'executed/planned {fmt(r["ratio"], 3)}.')
    lines += ['', '## Reports', '']
    for name, s in results:
        t = s.get('timing') or {}
        lines.append(f'- [{name}]({name}/report.md) ({_planning_time_text(s)},'
                     f' Monte Carlo {t.get("monte_carlo", float("nan")):.2f} s for '
                     f'{len(s["plans"])} plans, {len(s.get("promise") or [])} plan × filter '
                     f'executions × {runs} runs)')
    return '\n'.join(lines) + '\n'


def sweep_markdown(sweeps: Sequence[Tuple[str, List[Dict[str, Any]]]]) -> List[str]:
    """Return the lines of the "every Gramian measure" table.

    ``sweeps`` are ``(scenario, measure_sweep rows)`` pairs
    (:func:`og_planner.report.experiments.measure_sweep`); no lines when empty.
    """
    if not sweeps:
        return []
    lines = ['', '## Every Gramian measure (planned Σ tr P⁺)', '',
             'The paper\'s figures use the condition number; here every measure of the OG and '
             'of the SFIM (Σν⁻¹-weighted), planned from the paper\'s initial path by the '
             'planning core. Worse than the initial path: ▲.', '']
    names = [f'{r["objective"]}/{r["measure"]}' if r['measure'] else r['objective']
             for r in sweeps[0][1]]
    lines.append('| plan | ' + ' | '.join(name for name, _ in sweeps) + ' |')
    lines.append('|---|' + '---|' * len(sweeps))
    for i, name in enumerate(names):
        cells = []
        for _, rows in sweeps:
            r, initial = rows[i], rows[0]['sum_trace']
            mark = ' ▲' if r['objective'] in ('og', 'sfim') and r['sum_trace'] > initial else ''
            status = '' if r['status'] in ('converged', 'evaluated') else f' ({r["status"]})'
            cells.append(f'{fmt(r["sum_trace"])}{mark}{status}')
        lines.append(f'| {name} | ' + ' | '.join(cells) + ' |')
    return lines
