"""The tree is clean under the project's lint configuration (``ruff.toml``, ruff 0.17.5).

pycodestyle, pyflakes, pep8-naming and numpy-convention pydocstyle, and no ``# noqa`` that
suppresses nothing. Skips where ruff is not installed (a development requirement).
"""
import subprocess
from pathlib import Path

import pytest

ruff = pytest.importorskip('ruff')

ROOT = Path(__file__).resolve().parents[1]


def _ruff_check(*extra: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [ruff.find_ruff_bin(), 'check', '--config', str(ROOT / 'ruff.toml'), '--no-cache',
         '--output-format', 'concise', *extra, '.'],
        cwd=ROOT, capture_output=True, text=True, timeout=120)


def test_ruff_check_is_clean():
    proc = _ruff_check()
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_no_unused_noqa():
    proc = _ruff_check('--extend-select', 'RUF100')
    assert proc.returncode == 0, proc.stdout + proc.stderr
