"""The figures of a run report, drawn from its summary alone (after the JSON round trip).

``trajectories.png`` (:func:`plot_trajectories`)
    Paper Figs. 1 / 3: landmarks as light discs, start (green diamond), goal region
    (purple circle), the initial path (dashed orange) and each optimized path (solid: OG
    red, T-LQG cyan) with the 1-σ ellipses of the position block of ``P⁺_t``; one panel
    per optimized plan, as in the paper (executed EKF means dotted when recorded).
``trace_planned.png`` (:func:`plot_planned_traces`)
    Paper Figs. 2 / 4: ``tr P⁺_t`` over ``t`` for the three plans.
``planned_vs_executed.png`` (:func:`plot_planned_vs_executed`)
    Per plan: planned ``tr P⁺_t``, the Monte-Carlo ``tr MSE_t = mean_i ||x_t − x̂_t||²``
    with its 95 % bootstrap percentile band (1000 resamples of the runs), the 10–90 %
    percentile range of the per-run ``||x_t − x̂_t||²``, the mean EKF ``tr P_t``, and the
    executed EKF ``tr P_t`` of the (ROS or replayed) execution.
``nees.png`` (:func:`plot_nees`)
    Mean NEES per step with the two-sided 99 % band of the mean over N runs.

matplotlib draws with the Agg canvas (no display needed); every function returns a
:class:`matplotlib.figure.Figure`, whose artists carry ``gid``s naming what they show.
"""
from __future__ import annotations

import math
from typing import Any, Mapping, Optional

import numpy as np

from og_planner.report.claims import fmt

__all__ = ['COLORS', 'FIGURES', 'LANDMARK_DISC_RADIUS', 'PLOTS', 'plot_nees',
           'plot_planned_traces', 'plot_planned_vs_executed', 'plot_trajectories']

#: the paper's colour of the optimized path, kept for T-LQG).
COLORS = {'initial': '#ff7f0e', 'og': '#d62728', 'tlqg': '#17becf', 'sfim': '#9467bd'}
_FALLBACK_COLORS = ('#1f77b4', '#2ca02c', '#8c564b', '#e377c2', '#7f7f7f')

#: Radius [m] of the light disc drawn around each landmark (a drawing choice only).
LANDMARK_DISC_RADIUS = 0.15

#: The figures of a report: key -> file name.
FIGURES = {'trajectories': 'trajectories.png', 'trace_planned': 'trace_planned.png',
           'planned_vs_executed': 'planned_vs_executed.png', 'nees': 'nees.png'}


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: PLC0415
    from matplotlib.figure import Figure  # noqa: PLC0415

    fig = Figure(figsize=(width, height), dpi=110, layout='constrained')
    FigureCanvasAgg(fig)
    return fig


def _color(label: str, index: int) -> str:
    return COLORS.get(label, _FALLBACK_COLORS[index % len(_FALLBACK_COLORS)])


def _arr(v: Any) -> np.ndarray:
    return np.asarray([np.nan if x is None else x for x in v], dtype=float) \
        if isinstance(v, list) and v and not isinstance(v[0], list) else \
        np.asarray(v, dtype=float)


def _legend_below(ax) -> None:
    ax.legend(loc='upper center', bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7,
              frameon=False)


def _draw_scene(ax, summary: Mapping[str, Any]) -> None:
    from matplotlib.patches import Circle  # noqa: PLC0415

    problem = summary['problem']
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
            label='start x̂₀', zorder=6)


def _draw_path(ax, plan: Mapping[str, Any], color: str, dashed: bool) -> None:
    from matplotlib.patches import Ellipse  # noqa: PLC0415

    X = _arr(plan['states'])
    ax.plot(X[:, 0], X[:, 1], linestyle='--' if dashed else '-', color=color,
            linewidth=1.8 if dashed else 2.2, marker='o', markersize=3,
            label=f'{plan["title"]} (planned)', zorder=5, gid=f'path:{plan["label"]}')
    for k, (cx, cy, a, b, yaw) in enumerate(plan['ellipses']):
        ax.add_patch(Ellipse((cx, cy), 2.0 * a, 2.0 * b, angle=math.degrees(yaw),
                             facecolor=color, alpha=0.12, edgecolor=color, linewidth=0.8,
                             zorder=4, gid=f'ellipse:{plan["label"]}:{k}',
                             label='1-σ ellipse of P⁺' if k == 0 and not dashed else None))
    ex = plan.get('executed')
    if ex is not None:
        M = _arr(ex['means'])
        ax.plot(M[:, 0], M[:, 1], linestyle=':', color=color, linewidth=1.0, marker='x',
                markersize=3, alpha=0.6, label=f'{plan["title"]} (executed EKF x̂)', zorder=5,
                gid=f'executed:{plan["label"]}')


def plot_trajectories(summary: Mapping[str, Any]):
    """Paper Figs. 1 / 3: one panel per optimized plan, with the initial path in each.

    Parameters
    ----------
    summary : mapping
        :func:`summarize` output (or ``summary.json`` loaded).

    Returns
    -------
    matplotlib.figure.Figure
    """
    plans = summary['plans']
    initial = next((p for p in plans if p['label'] == 'initial'), None)
    optimized = [p for p in plans if p['label'] != 'initial'] or ([initial] if initial else [])
    fig = _figure(5.2 * max(1, len(optimized)), 5.4)
    axes = fig.subplots(1, max(1, len(optimized)), squeeze=False)[0]
    letters = 'abcdefgh'
    for i, (ax, plan) in enumerate(zip(axes, optimized)):
        _draw_scene(ax, summary)
        if initial is not None and plan is not initial:
            _draw_path(ax, initial, _color('initial', 0), dashed=True)
        _draw_path(ax, plan, _color(plan['label'], i + 1), dashed=plan['label'] == 'initial')
        ax.set_aspect('equal', adjustable='datalim')
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        ax.grid(True, alpha=0.3)
        ax.set_title(f'({letters[i]}) {summary.get("scenario") or "problem"}: {plan["title"]}'
                     f' [{plan["status"]}]', fontsize=10)
        _legend_below(ax)
    return fig


def plot_planned_traces(summary: Mapping[str, Any]):
    """Paper Figs. 2 / 4: planned ``tr P⁺_t`` over ``t`` for every plan.

    Returns
    -------
    matplotlib.figure.Figure
        One axes; the line of each plan has ``gid = 'planned:<label>'``.
    """
    fig = _figure(6.0, 4.2)
    ax = fig.subplots()
    for i, plan in enumerate(summary['plans']):
        tr = _arr(plan['planned_trace'])
        ax.plot(np.arange(len(tr)), tr, marker='o', color=_color(plan['label'], i),
                linestyle='--' if plan['label'] == 'initial' else '-',
                label=f'{plan["title"]}: Σ tr P⁺ = {fmt(plan["sum_planned_trace"])}',
                gid=f'planned:{plan["label"]}')
    ax.set_xlabel('time step t')
    ax.set_ylabel('tr P⁺_t (planned)')
    ax.set_title(f'{summary.get("scenario") or "problem"}: planned covariance evolution',
                 fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_planned_vs_executed(summary: Mapping[str, Any]):
    """Planned ``tr P⁺_t`` vs the executions, per plan (one panel each).

    Drawn per panel: planned ``tr P⁺_t`` (line), Monte-Carlo ``tr MSE_t`` (circles) with its
    bootstrap percentile band (dark shade) and the 10–90 % range of the per-run squared
    error (light shade), the mean EKF ``tr P_t`` (dash-dot) and the executed EKF
    ``tr P_t`` (crosses).

    Returns
    -------
    matplotlib.figure.Figure
        Artists carry ``gid``s ``planned:<label>``, ``mse:<label>``,
        ``mse_band:<label>``, ``sq_band:<label>``, ``mean_P:<label>``,
        ``executed:<label>``.
    """
    plans = summary['plans']
    fig = _figure(4.6 * max(1, len(plans)), 4.2)
    axes = fig.subplots(1, max(1, len(plans)), squeeze=False, sharey=False)[0]
    for i, (ax, plan) in enumerate(zip(axes, plans)):
        color = _color(plan['label'], i)
        tr = _arr(plan['planned_trace'])
        t = np.arange(len(tr))
        ax.plot(t, tr, color=color, linewidth=2.0, label='planned tr P⁺',
                gid=f'planned:{plan["label"]}')
        mc = plan.get('monte_carlo')
        if mc is not None:
            band = _arr(mc['mse_trace_band'])
            pct = mc['squared_error_percentiles']
            lo, hi = _arr(pct['10']), _arr(pct['90'])
            ax.fill_between(t, lo, hi, color='gray', alpha=0.15,
                            label='per-run ‖x−x̂‖², 10–90 %', gid=f'sq_band:{plan["label"]}')
            ax.fill_between(t, band[0], band[1], color='black', alpha=0.25,
                            label=f'tr MSE {mc["bootstrap_level"]:.0%} bootstrap band',
                            gid=f'mse_band:{plan["label"]}')
            ax.plot(t, _arr(mc['mse_trace']), color='black', marker='o', markersize=4,
                    linewidth=1.0, label=f'Monte Carlo tr MSE (N = {mc["used_runs"]})',
                    gid=f'mse:{plan["label"]}')
            ax.plot(t, _arr(mc['mean_P_trace']), color=color, linestyle='-.',
                    linewidth=1.2, label='mean EKF tr P', gid=f'mean_P:{plan["label"]}')
        ex = plan.get('executed')
        if ex is not None:
            et = _arr(ex['trace'])
            ax.plot(np.arange(len(et)), et, color='#333333', marker='x', linestyle='none',
                    markersize=7, label=f'executed EKF tr P ({ex["source"]})',
                    gid=f'executed:{plan["label"]}')
        _log_scale_if_wide(ax, tr, mc)
        ax.set_xlabel('time step t')
        ax.set_ylabel('trace [m²]')
        ax.set_title(f'{plan["title"]}: planned vs executed', fontsize=10)
        ax.grid(True, alpha=0.3)
        _legend_below(ax)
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


def plot_nees(summary: Mapping[str, Any]):
    """Mean NEES per step of every plan with the 99 % acceptance band of the mean.

    Returns
    -------
    matplotlib.figure.Figure
        Lines have ``gid = 'nees:<label>'``; the band ``gid = 'nees_band'``.
    """
    fig = _figure(6.0, 4.2)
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
    ax.set_xlabel('time step t')
    ax.set_ylabel('mean NEES (n_x for a consistent EKF)')
    ax.set_title(f'{summary.get("scenario") or "problem"}: EKF consistency (Monte Carlo)',
                 fontsize=10)
    ax.grid(True, alpha=0.3, which='both')
    ax.legend(fontsize=8)
    return fig


#: Figure key (:data:`FIGURES`) -> the function that draws it from a summary.
PLOTS = {'trajectories': plot_trajectories, 'trace_planned': plot_planned_traces,
         'planned_vs_executed': plot_planned_vs_executed, 'nees': plot_nees}
