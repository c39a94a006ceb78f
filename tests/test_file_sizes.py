"""The house rule on module size: no source file outside the tests above 600 lines.

One concept per module: a file that outgrows :data:`MAX_LINES` is split along a seam (as
``tracker_replanning``, ``plan_worker``, ``problem_parameters`` and ``core/quasi_newton``
were), its public names kept importable where they were.
"""
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Longest allowed source file [lines].
MAX_LINES = 600
#: The source trees the rule covers (tests excluded).
SOURCE_DIRS = ('og_planner/og_planner', 'sim_robot/sim_robot', 'bench')


def oversized(root: Path, dirs=SOURCE_DIRS, limit: int = MAX_LINES):
    """``(path, lines)`` of each ``.py`` file under ``root / dirs`` longer than ``limit``."""
    out, seen = [], 0
    for d in dirs:
        for path in sorted((root / d).rglob('*.py')):
            if 'test' in path.relative_to(root).parts:
                continue
            seen += 1
            with path.open(encoding='utf-8') as f:
                lines = sum(1 for _ in f)
            if lines > limit:
                out.append((str(path.relative_to(root)), lines))
    return out, seen


def test_no_source_file_above_the_limit():
    over, seen = oversized(ROOT)
    assert seen > 50, f'only {seen} source files found under {SOURCE_DIRS}'
    assert not over, f'source files above {MAX_LINES} lines (split them): {over}'


def test_the_check_sees_a_long_file(tmp_path):
    pkg = tmp_path / 'og_planner' / 'og_planner'
    pkg.mkdir(parents=True)
    (pkg / 'short.py').write_text('x = 1\n' * MAX_LINES)
    (pkg / 'long.py').write_text('x = 1\n' * (MAX_LINES + 1))
    (tmp_path / 'og_planner' / 'test').mkdir()
    (tmp_path / 'og_planner' / 'test' / 'test_long.py').write_text('x = 1\n' * 2000)
    over, seen = oversized(tmp_path, dirs=('og_planner',))
    assert over == [('og_planner/og_planner/long.py', MAX_LINES + 1)]
    assert seen == 2
