"""Writing a run's report folder: ``summary.json``, ``report.md`` and the figures.

:func:`write_report` writes the summary (:mod:`og_planner.report.summary`), then draws the
figures (:mod:`og_planner.report.figures`) and the markdown
(:mod:`og_planner.report.markdown`) from ``summary.json`` as written, so that they can be
redrawn from it alone. :func:`timestamp_dir` names a new run folder.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
from pathlib import Path
from typing import Dict

from og_planner.report.figures import PLOTS
from og_planner.report.markdown import render_markdown
from og_planner.report.records import RunRecord
from og_planner.report.summary import summarize

__all__ = ['timestamp_dir', 'write_report']

def write_report(record: RunRecord, out_dir: os.PathLike) -> Dict[str, Path]:
    """Write ``summary.json``, ``report.md`` and the figures of a run into ``out_dir``.

    The figures are drawn from ``summary.json`` as written (after the JSON round trip), so
    they can be redrawn from it alone.

    Parameters
    ----------
    record : RunRecord
    out_dir : path-like
        Created if needed; existing files of the same names are replaced.

    Returns
    -------
    dict
        ``{'summary': path, 'report': path, <figure key>: path, ...}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(record)
    paths = {'summary': out / 'summary.json', 'report': out / 'report.md'}
    paths['summary'].write_text(json.dumps(summary, indent=1, allow_nan=False) + '\n',
                                encoding='utf-8')
    loaded = json.loads(paths['summary'].read_text(encoding='utf-8'))
    for key, name in loaded['figures'].items():
        fig = PLOTS[key](loaded)
        fig.savefig(out / name, bbox_inches='tight')
        paths[key] = out / name
    paths['report'].write_text(render_markdown(loaded), encoding='utf-8')
    return paths


def timestamp_dir(root: Path) -> Path:
    """Return a new ``root/<YYYYmmdd-HHMMSS>`` path (suffixed when it exists already)."""
    stamp = _dt.datetime.now().strftime('%Y%m%d-%H%M%S')
    path = root / stamp
    k = 1
    while path.exists():
        path = root / f'{stamp}-{k}'
        k += 1
    return path
