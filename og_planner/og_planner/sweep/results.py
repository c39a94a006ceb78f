"""The results table of a sweep: ``<output>/results.jsonl``, one JSON line per finished task.

Lines are appended and flushed as tasks finish (:class:`ResultsWriter`), so an interrupted
sweep keeps every finished task; :func:`read_results` reads them back, the last line of a key
winning (a retried failed task supersedes its failure). A line always has ``key`` (the
task's :attr:`~og_planner.sweep.tasks.SweepTask.key`), ``kind`` (``plan`` or ``mc``),
``scenario``, ``planner``, ``status`` and ``message``; see
:func:`~og_planner.sweep.tasks.run_plan_task` and :func:`~og_planner.sweep.tasks.run_mc_task`.
Non-finite numbers are written as ``null`` (strict JSON).
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Dict, Iterable, Optional

from og_planner.report.summary import clean

__all__ = ['RESULTS_FILE', 'TIMING_FIELDS', 'ResultsWriter', 'read_results', 'result_table']

#: The file name of the results table inside a sweep's output folder.
RESULTS_FILE = 'results.jsonl'

#: Fields that are wall times (they differ between runs; everything else is deterministic).
TIMING_FIELDS = ('elapsed', 'solve_time', 'replan_latency_median', 'traceback')


def read_results(output: os.PathLike) -> Dict[str, Dict[str, Any]]:
    """Return ``{key: line}`` of ``output/results.jsonl`` (the last line of a key wins).

    A missing file gives ``{}``; a truncated last line (a sweep killed while writing) is
    ignored.
    """
    path = Path(output) / RESULTS_FILE
    out: Dict[str, Dict[str, Any]] = {}
    if not path.exists():
        return out
    with path.open(encoding='utf-8') as f:
        for text in f:
            text = text.strip()
            if not text:
                continue
            try:
                line = json.loads(text)
            except json.JSONDecodeError:
                continue
            if isinstance(line, dict) and 'key' in line:
                out[str(line['key'])] = line
    return out


class ResultsWriter:
    """Append result lines to ``output/results.jsonl``, each flushed to disk when written.

    One writer per folder at a time: it holds an exclusive lock on ``output/.results.lock``
    (``fcntl.flock``, released when closed or when the process ends).
    """

    def __init__(self, output: os.PathLike) -> None:
        """Lock the folder and open (create) the table for appending; make the folder.

        Raises
        ------
        OSError
            Another writer (another ``og-bench run``) holds the folder.
        """
        import fcntl

        self.path = Path(output) / RESULTS_FILE
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = (self.path.parent / '.results.lock').open('w')
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._lock.close()
            raise OSError(f'{self.path.parent}: another og-bench run is writing to this '
                          f'folder') from None
        self._file = self.path.open('a', encoding='utf-8')

    def write(self, line: Dict[str, Any]) -> None:
        """Append one line (JSON, non-finite numbers as null) and flush it."""
        self._file.write(json.dumps(clean(line), allow_nan=False, sort_keys=True) + '\n')
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Close the file and release the folder."""
        self._file.close()
        self._lock.close()

    def __enter__(self) -> 'ResultsWriter':
        """Return self."""
        return self

    def __exit__(self, *exc: Any) -> None:
        """Close the file."""
        self.close()


def _numbers(value: Any, prefix: str, out: Dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            if k not in TIMING_FIELDS:
                _numbers(v, f'{prefix}.{k}' if prefix else str(k), out)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _numbers(v, f'{prefix}[{i}]', out)
    elif value is None or isinstance(value, (bool, int, float, str)):
        out[prefix] = value


def result_table(lines: Iterable[Dict[str, Any]],
                 keys: Optional[Iterable[str]] = None) -> Dict[str, Dict[str, Any]]:
    """Flatten result lines into ``{key: {field path: value}}`` without the wall times.

    What two sweeps must agree on (the same numbers with 1 or N workers): every number,
    string and flag of every line, nested fields as ``summary.sum_mse_trace``,
    ``covariances[3][0][1]``; :data:`TIMING_FIELDS` left out. ``keys``: only these lines.
    """
    wanted = None if keys is None else set(keys)
    out = {}
    for line in lines:
        key = str(line['key'])
        if wanted is not None and key not in wanted:
            continue
        flat: Dict[str, Any] = {}
        _numbers(line, '', flat)
        out[key] = flat
    return out
