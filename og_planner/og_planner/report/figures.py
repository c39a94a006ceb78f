"""The figures of a run report, drawn from its summary alone (after the JSON round trip).

``trajectories.png`` (:func:`plot_trajectories`)
    Paper Figs. 1 / 3: landmarks as light discs, start (green diamond), goal region
    (purple circle), the initial path (dashed orange) and each optimized path (solid: OG
    red, T-LQG cyan) with the 1-σ ellipses of the position block of ``P⁺_t``; one panel
    per optimized plan, as in the paper (executed EKF means dotted when recorded). A
    unicycle's paths carry arrows along the planned heading θ^p_t.
``trace_planned.png`` (:func:`plot_planned_traces`)
    Paper Figs. 2 / 4: ``tr P⁺_t`` over ``t`` for the three plans.
``planned_vs_executed.png`` (:func:`plot_planned_vs_executed`)
    Per plan: planned ``tr P⁺_t``, the Monte-Carlo ``tr MSE_t = mean_i ||x_t − x̂_t||²``
    with its 95 % bootstrap percentile band (1000 resamples of the runs), the 10–90 %
    percentile range of the per-run ``||x_t − x̂_t||²``, the mean EKF ``tr P_t``, and the
    executed EKF ``tr P_t`` of the (ROS or replayed) execution; of a bag with execution
    events also the later executions of the plan and the planned ``tr P⁺_t`` of the
    revision in force of an execution with replans.
``nees.png`` (:func:`plot_nees`)
    Mean NEES per step with the two-sided 99 % band of the mean over N runs.
``promise.png`` (:func:`plot_promise`)
    Per plan and filter: executed ``Σ tr MSE`` / planned ``Σ tr P⁺`` with its bootstrap
    interval, against the promise factor 1.5 (promise kept below it).
``collisions.png`` (:func:`plot_collisions`; only for a problem with obstacles)
    Per plan: the fraction of the Monte-Carlo runs in collision at each step (each filter,
    and each replanning mode), against ``δ``.

With obstacles the trajectory panels draw them (filled polygons and discs, gid
``obstacle:<i>``) and the robot's disc of radius ``r`` at the start and at every planned
mean (outlines, gid ``robot`` and ``robot:<label>``).

Each figure has one legend, below its axes (``fig.legend`` with constrained layout: never
over the data, never clipped); labels write the quantities in mathtext (``tr P⁺_t`` as a
subscripted, superscripted symbol), never a ROS topic; the trajectory panels share their axis
limits with equal aspect, so the paths compare directly. matplotlib draws with the Agg
canvas (no display needed); every function returns a :class:`matplotlib.figure.Figure`,
whose artists carry ``gid``s naming what they show.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from og_planner.report.claims import fmt

__all__ = ['COLORS', 'FIGURES', 'FILTER_MARKERS', 'LANDMARK_DISC_RADIUS', 'MAX_HEADING_ARROWS',
           'PLOTS', 'trace_unit',
           'COLLISION_FIGURE', 'REPLANNING_FIGURE', 'REPLAN_MARKERS', 'plot_collisions',
           'plot_replanning',
           'plot_nees', 'plot_planned_traces', 'plot_planned_vs_executed', 'plot_promise',
           'plot_trajectories']

#: the paper's colour of the optimized path, kept for T-LQG).
COLORS = {'initial': '#ff7f0e', 'og': '#d62728', 'tlqg': '#17becf', 'sfim': '#9467bd',
          'lin_aware': '#2ca02c'}
_FALLBACK_COLORS = ('#1f77b4', '#8c564b', '#e377c2', '#7f7f7f', '#bcbd22')

#: Radius [m] of the light disc drawn around each landmark (a drawing choice only).
LANDMARK_DISC_RADIUS = 0.15

#: The figures of a report: key -> file name.
FIGURES = {'trajectories': 'trajectories.png', 'trace_planned': 'trace_planned.png',
           'planned_vs_executed': 'planned_vs_executed.png', 'nees': 'nees.png',
           'promise': 'promise.png'}

#: The figure of the executions with and without replanning (in a report only when it has
#: them: ``summary['replanning']`` not empty): key -> file name.
REPLANNING_FIGURE = {'replanning': 'replanning.png'}

#: The figure of the executed collisions (in a report only for a problem with obstacles:
#: ``summary['collisions']`` not empty): key -> file name.
COLLISION_FIGURE = {'collisions': 'collisions.png'}

#: Marker of each replanning mode in :func:`plot_replanning`.
REPLAN_MARKERS = {'off': 'o', 'deviation': '^', 'every step': 's', 'deviation-always': 'v'}

#: Marker and display name of the executions of each filter model.
FILTER_MARKERS = {'ekf': ('o', 'EKF'), 'iekf': ('s', 'IEKF'), 'slr': ('^', 'SLR'),
                  'gsf': ('D', 'GSF'), 'pf': ('P', 'PF')}


def trace_unit(summary: Mapping[str, Any]) -> str:
    """Return the unit of a covariance trace: ``[m²]``, or ``[m² + rad²]`` with a heading."""
    start = (summary.get('problem') or {}).get('start_mean') or [0.0, 0.0]
    return '[m² + rad²]' if len(start) == 3 else '[m²]'


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=110, layout='constrained')
    FigureCanvasAgg(fig)
    return fig


def _grouped_axes(rows: Sequence[Mapping[str, Any]], group: str) -> tuple:
    """Labels and ``group`` values of summary rows (first-seen order), a figure sized for them.

    Returns ``(labels, groups, fig, ax, width)``: one axes, and the width of one group's
    bar or point offset within a label's slot.
    """
    labels = list(dict.fromkeys(r['label'] for r in rows))
    groups = list(dict.fromkeys(r[group] for r in rows))
    fig = _figure(max(6.0, 1.6 * len(labels) + 2.0), 4.8)
    return labels, groups, fig, fig.subplots(), 0.8 / max(1, len(groups))


def _color(label: str, index: int) -> str:
    return COLORS.get(label, _FALLBACK_COLORS[index % len(_FALLBACK_COLORS)])


def _arr(v: Any) -> np.ndarray:
    return np.asarray([np.nan if x is None else x for x in v], dtype=float) \
        if isinstance(v, list) and v and not isinstance(v[0], list) else \
        np.asarray(v, dtype=float)


#: Mathtext of the quantities in the labels.
TR_P_PLUS = r'$\mathrm{tr}\,P^+_t$'
TR_P = r'$\mathrm{tr}\,P_t$'
TR_MSE = r'$\mathrm{tr}\,\mathrm{MSE}_t$'
SUM_TR_P_PLUS = r'$\Sigma_t\,\mathrm{tr}\,P^+_t$'


def _figure_legend(fig, axes, ncol: int, neutral: Sequence[str] = ()) -> None:
    """One legend for the whole figure, below the axes (inside the figure, never clipped).

    Entries of all ``axes`` with the same label appear once. Artists whose ``gid`` starts
    with one of ``neutral`` (drawn in the colour of each panel's plan) are shown in grey.
    """
    from matplotlib.lines import Line2D

    handles, labels, seen = [], [], set()
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            if label in seen:
                continue
            seen.add(label)
            gid = (handle.get_gid() if hasattr(handle, 'get_gid') else None) or ''
            if isinstance(handle, Line2D) and any(gid.startswith(n) for n in neutral):
                handle = Line2D([], [], color='0.35', linestyle=handle.get_linestyle(),
                                linewidth=handle.get_linewidth(), marker=handle.get_marker(),
                                markersize=handle.get_markersize())
                label = f'{label} (colour of the plan)'
            handles.append(handle)
            labels.append(label)
    fig.legend(handles, labels, loc='outside lower center', ncol=ncol, fontsize=8,
               frameon=False)


def _plain_log_ticks(ax) -> None:
    """Write log-scaled y ticks as plain numbers (``3``, ``0.05``), not ``3 × 10⁰``.

    Of the minor ticks only the 2s, 3s and 5s are labelled (readable, not crowded).
    """
    from matplotlib.ticker import FuncFormatter

    def minor(v: float, _pos: Any) -> str:
        lead = round(v / 10.0 ** math.floor(math.log10(v))) if v > 0 else 0
        return f'{v:g}' if lead in (2, 3, 5) else ''

    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f'{v:g}'))
    ax.yaxis.set_minor_formatter(FuncFormatter(minor))


def _draw_obstacles(ax, problem: Mapping[str, Any]) -> None:
    """Draw the problem's obstacles as filled patches (gid ``obstacle:<i>``), if any."""
    from matplotlib.patches import Circle, Polygon

    for i, o in enumerate(problem.get('obstacles') or []):
        style = dict(facecolor='0.45', edgecolor='0.15', linewidth=0.8, alpha=0.8, zorder=2,
                     gid=f'obstacle:{i}', label='obstacle' if i == 0 else None)
        if o.get('type') == 'disc':
            ax.add_patch(Circle(tuple(o['center']), float(o['radius']), **style))
        else:
            ax.add_patch(Polygon(np.asarray(o['vertices'], dtype=float), closed=True,
                                 **style))


def _robot_radius(summary: Mapping[str, Any]) -> float:
    """Return the robot's radius of a problem with obstacles (0 without them)."""
    problem = summary.get('problem') or {}
    return float(problem.get('robot_radius') or 0.0) if problem.get('obstacles') else 0.0


def _draw_robot_discs(ax, xy: np.ndarray, radius: float, color: str, gid: str,
                      label: Optional[str]) -> None:
    """Outline the robot's disc of ``radius`` at each finite position of ``xy`` (N, >= 2)."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    pts = xy[np.all(np.isfinite(xy[:, :2]), axis=1), :2] if len(xy) else xy
    if radius <= 0 or not len(pts):
        return
    discs = PatchCollection([Circle((x, y), radius) for x, y in pts], facecolor='none',
                            edgecolor=color, linewidth=0.6, linestyle='--', alpha=0.7,
                            zorder=4, gid=gid, label=label)
    ax.add_collection(discs)


def _draw_scene(ax, summary: Mapping[str, Any]) -> None:
    from matplotlib.patches import Circle

    problem = summary['problem']
    _draw_obstacles(ax, problem)
    r = float(summary.get('landmark_disc_radius', LANDMARK_DISC_RADIUS))
    for i, (lx, ly) in enumerate(problem['landmarks']):
        ax.add_patch(Circle((lx, ly), r, facecolor='#f2c94c', alpha=0.35, edgecolor='none',
                            label='information source' if i == 0 else None, zorder=1))
        ax.plot([lx], [ly], marker='*', color='#b8860b', markersize=7, zorder=2,
                linestyle='none')
    gx, gy = problem['goal']
    ax.add_patch(Circle((gx, gy), float(problem['goal_radius']), facecolor='none',
                        edgecolor='purple', linewidth=2.0, label='goal region', zorder=3))
    sx, sy = problem['start_mean'][:2]
    ax.plot([sx], [sy], marker='D', color='green', markersize=9, linestyle='none',
            label=r'start $\hat{x}_0$', zorder=6)
    radius = _robot_radius(summary)
    _draw_robot_discs(ax, np.array([[sx, sy]]), radius, 'green', 'robot',
                      f'robot (radius r = {radius:g} m)')


def _draw_path(ax, plan: Mapping[str, Any], color: str, dashed: bool,
               radius: float = 0.0) -> None:
    from matplotlib.patches import Ellipse

    xy = _arr(plan['states'])
    ax.plot(xy[:, 0], xy[:, 1], linestyle='--' if dashed else '-', color=color,
            linewidth=1.8 if dashed else 2.2, marker='o', markersize=3,
            label=f'{plan["title"]} (planned)', zorder=5, gid=f'path:{plan["label"]}')
    for k, (cx, cy, a, b, yaw) in enumerate(plan['ellipses']):
        ax.add_patch(Ellipse((cx, cy), 2.0 * a, 2.0 * b, angle=math.degrees(yaw),
                             facecolor=color, alpha=0.12, edgecolor=color, linewidth=0.8,
                             zorder=4, gid=f'ellipse:{plan["label"]}:{k}',
                             label=(f'{plan["title"]}: ' + r'1-$\sigma$ ellipses of $P^+_t$'
                                    if k == 0 and not dashed else None)))
    if xy.ndim == 2 and xy.shape[1] == 3:
        _draw_headings(ax, xy, color, plan['label'], label_it=not dashed)
    if radius > 0 and xy.ndim == 2:
        _draw_robot_discs(ax, xy, radius, color, f'robot:{plan["label"]}',
                          None if dashed else f'{plan["title"]}: robot disc at ' + r'$x^p_t$')
    ex = plan.get('executed')
    if ex is not None:
        means = _arr(ex['means'])
        ax.plot(means[:, 0], means[:, 1], linestyle=':', color=color, linewidth=1.0,
                marker='x', markersize=3, alpha=0.6,
                label=f'{plan["title"]} (executed {_filter_name(ex.get("filter"))} '
                      + r'$\hat{x}_t$)', zorder=5,
                gid=f'executed:{plan["label"]}')


#: Most heading arrows drawn along one unicycle path (every ``ceil((K + 1) / this)``-th pose).
MAX_HEADING_ARROWS = 15


def _draw_headings(ax, states: np.ndarray, color: str, label: str, label_it: bool) -> None:
    """Draw arrows along the planned heading θ^p_t of a unicycle path (``states`` (K+1, 3)).

    At most :data:`MAX_HEADING_ARROWS` poses (evenly spaced, the last included), each
    arrow 8 % of the path's extent long (in data units: the panels share equal aspect),
    dark with an edge in the plan's colour (a heading lies along its path: a plain arrow in
    the path's colour would vanish in it); gid ``heading:<label>``.
    """
    finite = np.all(np.isfinite(states), axis=1)
    poses = states[finite]
    if not len(poses):
        return
    stride = max(1, math.ceil(len(poses) / MAX_HEADING_ARROWS))
    picked = np.unique(np.r_[np.arange(0, len(poses), stride), len(poses) - 1])
    x, y, theta = poses[picked].T
    span = float(np.ptp(poses[:, :2], axis=0).max()) or 1.0
    length = 0.08 * span
    ax.quiver(x, y, length * np.cos(theta), length * np.sin(theta), angles='xy',
              scale_units='xy', scale=1.0, color='0.15', edgecolor=color, linewidth=0.6,
              width=0.005, headwidth=4.0, headlength=5.0, zorder=7,
              gid=f'heading:{label}',
              label=r'planned heading $\theta^p_t$' if label_it else None)


def _share_limits(axes, margin: float = 0.05) -> None:
    """Give every axes the same x and y limits and equal aspect.

    The limits are the union of their data, plus ``margin`` of the larger span each side,
    so that the panels compare directly.
    """
    boxes = [ax.dataLim for ax in axes]
    x0, x1 = min(b.x0 for b in boxes), max(b.x1 for b in boxes)
    y0, y1 = min(b.y0 for b in boxes), max(b.y1 for b in boxes)
    pad = margin * max(x1 - x0, y1 - y0, 1e-9)
    for ax in axes:
        ax.set_xlim(x0 - pad, x1 + pad)
        ax.set_ylim(y0 - pad, y1 + pad)
        ax.set_aspect('equal', adjustable='box')


def plot_trajectories(summary: Mapping[str, Any]):
    """Paper Figs. 1 / 3: one panel per optimized plan, with the initial path in each.

    The panels share their axis limits (equal aspect) and one legend below them.

    Parameters
    ----------
    summary : mapping
        :func:`~og_planner.report.summary.summarize` output (or ``summary.json`` loaded).

    Returns
    -------
    matplotlib.figure.Figure
    """
    plans = summary['plans']
    initial = next((p for p in plans if p['label'] == 'initial'), None)
    optimized = [p for p in plans if p['label'] != 'initial'] or ([initial] if initial else [])
    fig = _figure(5.2 * max(1, len(optimized)), 6.0)
    axes = fig.subplots(1, max(1, len(optimized)), squeeze=False)[0]
    letters = 'abcdefgh'
    for i, (ax, plan) in enumerate(zip(axes, optimized)):
        _draw_scene(ax, summary)
        radius = _robot_radius(summary)
        if initial is not None and plan is not initial:
            _draw_path(ax, initial, _color('initial', 0), dashed=True)
        _draw_path(ax, plan, _color(plan['label'], i + 1), dashed=plan['label'] == 'initial',
                   radius=radius)
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.grid(True, alpha=0.3)
        ax.set_title(f'({letters[i]}) {summary.get("scenario") or "problem"}: {plan["title"]}'
                     f' [{plan["status"]}]', fontsize=10)
    _share_limits(axes)
    _figure_legend(fig, axes, ncol=3 if len(axes) > 1 else 2)
    return fig


def plot_planned_traces(summary: Mapping[str, Any]):
    """Paper Figs. 2 / 4: planned ``tr P⁺_t`` over ``t`` for every plan.

    Returns
    -------
    matplotlib.figure.Figure
        One axes; the line of each plan has ``gid = 'planned:<label>'``.
    """
    fig = _figure(6.0, 4.8)
    ax = fig.subplots()
    for i, plan in enumerate(summary['plans']):
        tr = _arr(plan['planned_trace'])
        ax.plot(np.arange(len(tr)), tr, marker='o', color=_color(plan['label'], i),
                linestyle='--' if plan['label'] == 'initial' else '-',
                label=f'{plan["title"]}: {SUM_TR_P_PLUS} = {fmt(plan["sum_planned_trace"])}',
                gid=f'planned:{plan["label"]}')
    ax.set_xlabel('time step t')
    ax.set_ylabel(f'planned {TR_P_PLUS} {trace_unit(summary)}')
    ax.set_title(f'{summary.get("scenario") or "problem"}: planned covariance evolution',
                 fontsize=10)
    ax.grid(True, alpha=0.3)
    _figure_legend(fig, [ax], ncol=1)
    return fig


def plot_planned_vs_executed(summary: Mapping[str, Any]):
    """Planned ``tr P⁺_t`` vs the executions, per plan (one panel each, one legend).

    Drawn per panel: planned ``tr P⁺_t`` (line), Monte-Carlo ``tr MSE_t`` of the EKF
    executions (circles) with its bootstrap percentile band (dark shade) and the 10–90 %
    range of the per-run squared error (light shade), the mean EKF ``tr P_t`` (dash-dot),
    the ``tr MSE_t`` of the executions with the other filters (dashed grey; squares IEKF,
    triangles SLR) and the executed ``tr P_t`` of the one execution (crosses).

    Returns
    -------
    matplotlib.figure.Figure
        Artists carry ``gid``s ``planned:<label>``, ``mse:<label>``,
        ``mse_band:<label>``, ``sq_band:<label>``, ``mean_P:<label>``,
        ``mse_<filter>:<label>``, ``executed:<label>`` (and ``executed:<label>:<n>``,
        ``in_force:<label>:<n>`` for the recorded executions, :func:`_draw_recorded_executions`).
    """
    plans = summary['plans']
    fig = _figure(4.6 * max(1, len(plans)), 4.9)
    axes = fig.subplots(1, max(1, len(plans)), squeeze=False, sharey=False)[0]
    for i, (ax, plan) in enumerate(zip(axes, plans)):
        color = _color(plan['label'], i)
        tr = _arr(plan['planned_trace'])
        t = np.arange(len(tr))
        ax.plot(t, tr, color=color, linewidth=2.0, label=f'planned {TR_P_PLUS}',
                gid=f'planned:{plan["label"]}')
        mc = plan.get('monte_carlo')
        if mc is not None:
            band = _arr(mc['mse_trace_band'])
            pct = mc['squared_error_percentiles']
            lo, hi = _arr(pct['10']), _arr(pct['90'])
            ax.fill_between(t, lo, hi, color='gray', alpha=0.15,
                            label=r'per-run $\|x_t - \hat{x}_t\|^2$, 10–90 %',
                            gid=f'sq_band:{plan["label"]}')
            ax.fill_between(t, band[0], band[1], color='black', alpha=0.25,
                            label=f'{TR_MSE}, {mc["bootstrap_level"]:.0%} bootstrap band',
                            gid=f'mse_band:{plan["label"]}')
            ax.plot(t, _arr(mc['mse_trace']), color='black', marker='o', markersize=4,
                    linewidth=1.0, label=f'Monte Carlo {TR_MSE} (N = {mc["used_runs"]})',
                    gid=f'mse:{plan["label"]}')
            ax.plot(t, _arr(mc['mean_P_trace']), color=color, linestyle='-.',
                    linewidth=1.2, label=f'mean EKF {TR_P}', gid=f'mean_P:{plan["label"]}')
        for flt, other in (plan.get('executions') or {}).items():
            if flt == 'ekf':
                continue
            marker, name = FILTER_MARKERS.get(flt, ('d', flt))
            ax.plot(t, _arr(other['mse_trace']), color='#555555', marker=marker,
                    markersize=4, linewidth=0.8, linestyle='--',
                    label=f'Monte Carlo {TR_MSE}, {name} executions',
                    gid=f'mse_{flt}:{plan["label"]}')
        ex = plan.get('executed')
        if ex is not None:
            et = _arr(ex['trace'])
            # The kind of execution only: the source's topic name is for the report text.
            kind = str(ex['source']).split(' (')[0]
            ax.plot(np.arange(len(et)), et, color='#333333', marker='x', linestyle='none',
                    markersize=7,
                    label=f'executed {TR_P} ({kind}, {_filter_name(ex.get("filter"))})',
                    gid=f'executed:{plan["label"]}')
        _draw_recorded_executions(ax, summary, i, plan['label'])
        _log_scale_if_wide(ax, tr, mc)
        ax.set_xlabel('time step t')
        ax.set_ylabel(f'trace {trace_unit(summary)}')
        ax.set_title(f'{plan["title"]}: planned vs executed', fontsize=10)
        ax.grid(True, alpha=0.3)
    _figure_legend(fig, axes, ncol=3, neutral=('planned:', 'mean_P:'))
    return fig


def _draw_recorded_executions(ax, summary: Mapping[str, Any], index: int, label: str) -> None:
    """Draw the other recorded executions of plan ``index`` and the replans in force.

    Of a bag matched by identity (``summary['executions']``): the executed ``tr P_t`` of
    every execution of the plan after its first (that one is ``plan['executed']``; gid
    ``executed:<label>:<n>``, n = the execution's index) and, for an execution with
    replans, the planned ``tr P⁺_t`` of the revision in force at each step (a step line,
    gid ``in_force:<label>:<n>``).
    """
    rows = [e for e in summary.get('executions') or []
            if e.get('matched') == 'identity' and e.get('plan_index') == index
            and e.get('executed_trace')]
    for k, e in enumerate(rows):
        steps = np.asarray(e['step_numbers'], dtype=float)
        if k:
            ax.plot(steps, _arr(e['executed_trace']), color='#333333',
                    marker='+', linestyle='none', markersize=7,
                    label=f'executed {TR_P}, later executions of the plan',
                    gid=f'executed:{label}:{e["index"]}')
        if e.get('replans'):
            ax.step(steps, _arr(e['planned_trace']), where='post', color='#9467bd',
                    linewidth=1.2, linestyle='--',
                    label=f'planned {TR_P_PLUS} of the revision in force (replans)',
                    gid=f'in_force:{label}:{e["index"]}')


def _filter_name(name: Optional[str]) -> str:
    return FILTER_MARKERS.get(name or 'ekf', ('', name))[1]


def plot_promise(summary: Mapping[str, Any]):
    """Promise kept? Executed ``Σ tr MSE`` / planned ``Σ tr P⁺`` per plan and filter.

    One group per plan (x), one marker per filter of the executions, with the bootstrap
    interval of the ratio as error bar; the promise factor (1.5) and 1 as horizontal
    lines; log y when the ratios spread widely. The plan whose promise assumes a filter
    other than the EKF says which in its tick label.

    Returns
    -------
    matplotlib.figure.Figure
        The point of each plan and filter has ``gid = 'ratio:<label>:<filter>'``, the
        factor line ``'factor'``.
    """
    rows = summary.get('promise') or []
    labels, filters, fig, ax, width = _grouped_axes(rows, 'filter')
    for j, flt in enumerate(filters):
        marker, name = FILTER_MARKERS.get(flt, ('d', flt))
        for r in (r for r in rows if r['filter'] == flt):
            x = labels.index(r['label']) + (j - (len(filters) - 1) / 2) * width
            lo, hi = r['ratio_interval']
            bars = ax.errorbar([x], [r['ratio']],
                               yerr=[[r['ratio'] - lo], [hi - r['ratio']]], marker=marker,
                               color=_color(r['label'], labels.index(r['label'])),
                               markeredgecolor='black', markersize=7, capsize=3,
                               linestyle='none')
            bars.lines[0].set_gid(f'ratio:{r["label"]}:{flt}')
        ax.plot([], [], marker=marker, color='0.35', markeredgecolor='black',
                linestyle='none', label=f'{name} executions')
    factor = float(summary.get('promise_factor', 1.5))
    ax.axhline(factor, color='red', linestyle='--', linewidth=1.2, gid='factor',
               label=f'promise factor {factor:g} (kept below)')
    ax.axhline(1.0, color='0.5', linestyle=':', linewidth=1.0, label='ratio 1')
    ticks = []
    for lab in labels:
        r = next(r for r in rows if r['label'] == lab)
        own = r['plan_filter']
        ticks.append(r['title'] + ('' if own == 'ekf' else f'\n(promise: {_filter_name(own)})'))
    ax.set_xticks(range(len(labels)), ticks, fontsize=8)
    ratios = [v for r in rows for v in r['ratio_interval'] if v is not None and v > 0]
    if ratios and max(ratios + [factor]) / min(ratios + [1.0]) > LOG_SCALE_RATIO:
        ax.set_yscale('log')
        _plain_log_ticks(ax)
    ax.set_ylabel(r'MC $\Sigma_t\,\mathrm{tr}\,\mathrm{MSE}_t$ / planned ' + SUM_TR_P_PLUS)
    ax.set_title(f'{summary.get("scenario") or "problem"}: promise kept? (N = '
                 f'{rows[0]["runs"] if rows else 0} runs per plan and filter)', fontsize=10)
    ax.grid(True, alpha=0.3, which='both', axis='y')
    _figure_legend(fig, [ax], ncol=2)
    return fig


#: Above this ratio of the largest Monte-Carlo value to the smallest planned trace the
#: planned-vs-executed panel uses a log scale (else the planned line is flattened).
LOG_SCALE_RATIO = 30.0


def _log_scale_if_wide(ax, planned: np.ndarray, mc: Optional[Mapping[str, Any]]) -> None:
    if mc is None:
        return
    low = np.nanmin(np.concatenate([planned, _arr(mc['mse_trace']), _arr(mc['mean_P_trace'])]))
    high = np.nanmax(np.concatenate([_arr(mc['mse_trace_band'])[1],
                                     _arr(mc['squared_error_percentiles']['90'])]))
    if low > 0 and high / low > LOG_SCALE_RATIO:
        ax.set_yscale('log')
        ax.set_ylim(0.3 * low, 2.0 * high)
        _plain_log_ticks(ax)


def plot_nees(summary: Mapping[str, Any]):
    """Mean NEES per step of every plan with the 99 % acceptance band of the mean.

    Returns
    -------
    matplotlib.figure.Figure
        Lines have ``gid = 'nees:<label>'``; the band ``gid = 'nees_band'``.
    """
    fig = _figure(6.0, 4.8)
    ax = fig.subplots()
    band = None
    for i, plan in enumerate(summary['plans']):
        mc = plan.get('monte_carlo')
        if mc is None:
            continue
        nees = _arr(mc['mean_nees'])
        ax.plot(np.arange(len(nees)), nees, marker='o', color=_color(plan['label'], i),
                label=plan['title'], gid=f'nees:{plan["label"]}')
        band = (mc['nees_band'], mc['band_probability'], mc['used_runs'], len(nees))
    if band is not None:
        (lo, hi), prob, runs, n = band
        ax.fill_between([0, n - 1], [lo, lo], [hi, hi], color='green', alpha=0.15,
                        label=f'{prob:.0%} band of the mean (N = {runs})', gid='nees_band')
        ax.set_yscale('log')
        _plain_log_ticks(ax)
    ax.set_xlabel('time step t')
    ax.set_ylabel(r'mean NEES ($n_x$ for a consistent EKF)')
    ax.set_title(f'{summary.get("scenario") or "problem"}: EKF consistency (Monte Carlo)',
                 fontsize=10)
    ax.grid(True, alpha=0.3, which='both')
    _figure_legend(fig, [ax], ncol=2)
    return fig


def plot_replanning(summary: Mapping[str, Any]):
    """Draw the executed ``Σ tr MSE`` of every plan and filter without and with replanning.

    Small multiples: one panel per filter (two or three per row, a shared y axis), in each
    one group per plan (x) and one marker per replanning mode (:data:`REPLAN_MARKERS`),
    with the bootstrap interval as error bar and the success fraction written next to each
    point; log y when the values spread widely. Data: ``summary['replanning']``
    (:func:`og_planner.report.summary.replanning_rows`).

    Returns
    -------
    matplotlib.figure.Figure
        The point of each plan, filter and mode has ``gid =
        'replan:<label>:<filter>:<mode>'``.
    """
    rows = summary.get('replanning') or []
    labels = list(dict.fromkeys(r['label'] for r in rows))
    modes = list(dict.fromkeys(r['mode'] for r in rows))
    filters = list(dict.fromkeys(r['filter'] for r in rows)) or ['ekf']
    ncols = 2 if len(filters) == 4 else min(3, len(filters))
    nrows = -(-len(filters) // ncols)
    fig = _figure(max(6.0, ncols * (0.9 * len(labels) + 1.4)), 1.4 + 3.0 * nrows)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, sharey=True, squeeze=False)).ravel()
    width = 0.8 / max(1, len(modes))
    values = []
    ticks = [next(r['title'] for r in rows if r['label'] == lab) for lab in labels]
    for ax, flt in zip(axes, filters):
        for j, mode in enumerate(modes):
            marker = REPLAN_MARKERS.get(mode, 'd')
            for r in (r for r in rows if r['mode'] == mode and r['filter'] == flt):
                i = labels.index(r['label'])
                x = i + (j - (len(modes) - 1) / 2) * width
                v = r['executed_sum_mse']
                lo, hi = r['executed_interval'] or (v, v)
                bars = ax.errorbar([x], [v], yerr=[[v - lo], [hi - v]], marker=marker,
                                   color=_color(r['label'], i), markeredgecolor='black',
                                   markersize=6, capsize=3, linestyle='none')
                bars.lines[0].set_gid(f'replan:{r["label"]}:{flt}:{mode}')
                if r.get('success_fraction') is not None:
                    ax.annotate(f'{100 * r["success_fraction"]:.0f}%', (x, v), fontsize=6,
                                xytext=(3, 3), textcoords='offset points')
                values += [lo, hi]
            ax.plot([], [], marker=marker, color='0.35', markeredgecolor='black',
                    linestyle='none', label=f'replanning {mode}')
        ax.set_xticks(range(len(labels)), ticks, fontsize=7, rotation=20, ha='right')
        ax.set_title(f'executed with the {_filter_name(flt)}', fontsize=9)
        ax.grid(True, alpha=0.3, which='both', axis='y')
    for ax in axes[len(filters):]:
        ax.set_visible(False)
    pos = [v for v in values if v is not None and v > 0]
    if pos and max(pos) / min(pos) > LOG_SCALE_RATIO:
        axes[0].set_yscale('log')
        for ax in axes[:len(filters)]:
            _plain_log_ticks(ax)
    for ax in axes[::ncols]:
        ax.set_ylabel(r'MC $\Sigma_t\,\mathrm{tr}\,\mathrm{MSE}_t$ ' + trace_unit(summary)
                      + ' (success % beside)', fontsize=8)
    fig.suptitle(f'{summary.get("scenario") or "problem"}: executed with and without '
                 f'replanning (N = {rows[0]["runs"] if rows else 0} runs per cell; planned '
                 + SUM_TR_P_PLUS + ' is each plan\'s promise)', fontsize=10)
    _figure_legend(fig, [axes[0]], ncol=max(1, len(modes)))
    return fig


#: Line style of the Monte Carlos of :func:`plot_collisions`: replanning mode -> style.
_MODE_STYLES = {'off': '-', 'deviation': '--', 'every step': ':'}


def plot_collisions(summary: Mapping[str, Any]):
    """Draw the fraction of the Monte-Carlo runs in collision at each step, per plan.

    One panel per plan: a line per filter of its executions (markers
    :data:`FILTER_MARKERS`) and per replanning mode (dashed / dotted), ``δ`` as a red
    horizontal line, and the simultaneous 95 % interval of each line's maximum as an error
    bar at its step. Data: ``summary['collisions']``
    (:func:`og_planner.report.summary.collision_rows`).

    Returns
    -------
    matplotlib.figure.Figure
        Lines have ``gid = 'collisions:<label>:<filter>:<mode>'``, the bound ``'delta'``
        (in every panel).
    """
    rows = summary.get('collisions') or []
    labels = list(dict.fromkeys(r['label'] for r in rows))
    fig = _figure(4.6 * max(1, len(labels)), 4.6)
    axes = fig.subplots(1, max(1, len(labels)), squeeze=False, sharey=True)[0]
    for i, (ax, label) in enumerate(zip(axes, labels)):
        color = _color(label, i)
        mine = [r for r in rows if r['label'] == label]
        for r in mine:
            frac = _arr(r['collision_fraction_per_step'])
            marker, name = FILTER_MARKERS.get(r['filter'], ('d', r['filter']))
            what = f'{name}' + ('' if r['mode'] == 'off' else f', replanning {r["mode"]}')
            ax.plot(np.arange(len(frac)), frac, color=color, marker=marker, markersize=4,
                    linestyle=_MODE_STYLES.get(r['mode'], '-.'), linewidth=1.2,
                    label=f'{what} executions',
                    gid=f'collisions:{label}:{r["filter"]}:{r["mode"]}')
            lo, hi = r['collision_interval']
            v, t = r['collision_fraction'], r['collision_step']
            ax.errorbar([t], [v], yerr=[[v - lo], [hi - v]], color='black', capsize=3,
                        linestyle='none',
                        label=f'{100 * r["collision_level"]:.0f} % interval of the maximum')
        delta = float(mine[0]['collision_probability'])
        ax.axhline(delta, color='red', linestyle='--', linewidth=1.2, gid='delta',
                   label=r'$\delta$ = ' + f'{delta:g} (bound per step)')
        ax.set_xlabel('time step t')
        ax.set_ylabel('fraction of runs in collision')
        ax.set_title(f'{mine[0]["title"]}: executed collisions (N = {mine[0]["runs"]})',
                     fontsize=10)
        ax.grid(True, alpha=0.3)
    _figure_legend(fig, axes, ncol=3, neutral=('collisions:',))
    return fig


#: Figure key (:data:`FIGURES`, :data:`REPLANNING_FIGURE`, :data:`COLLISION_FIGURE`) -> the
#: function that draws it from a summary.
PLOTS = {'trajectories': plot_trajectories, 'trace_planned': plot_planned_traces,
         'planned_vs_executed': plot_planned_vs_executed, 'nees': plot_nees,
         'promise': plot_promise, 'replanning': plot_replanning,
         'collisions': plot_collisions}
