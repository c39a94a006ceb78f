#!/usr/bin/env python3
"""Benchmark: how fast ``og-bag-repair`` and ``og-report`` refuse a bag of zeros (issue 19).

A ``.mcap`` whose bytes after the MCAP magic are zeros (what a file system can leave of a
file whose size was extended but whose data never reached the disk) holds nothing
recoverable. The recovery (:mod:`og_planner.bag.recovery`) checks each record's frame
before reading its body and stops at the first impossible record, so the refusal should
not depend on the size (target: <= 2 s for 1 GiB). The files are sparse (``truncate``):
they cost no disk.

Printed, for 100 MiB and 1 GiB of zeros after the magic:

- ``recover_bag``: the in-process refusal (:func:`og_planner.bag.recovery.recover_bag`);
- ``read_bag``: og-report's read stage on the same bag
  (:func:`og_planner.bag.contents.read_bag`, the repaired-copy path);
- ``og-bag-repair`` / ``og-report``: the installed commands end to end (interpreter
  start-up and imports included), when they are on ``PATH`` (a sourced workspace).

Run::

    python bench/bench_bad_bags.py
"""
from __future__ import annotations

import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Callable, Optional

from og_planner.bag.errors import BagError
from og_planner.bag.recovery import recover_bag
from og_planner.bag.contents import read_bag

MAGIC = b'\x89MCAP0\r\n'
SIZES = (('100 MiB', 100 * 2**20), ('1 GiB', 2**30))


def zeros_bag(root: Path, name: str, zeros: int) -> Path:
    """Return a bag directory whose ``.mcap`` is the magic and ``zeros`` zero bytes (sparse)."""
    bag = root / name
    bag.mkdir()
    with (bag / f'{name}.mcap').open('wb') as handle:
        handle.write(MAGIC)
        handle.truncate(len(MAGIC) + zeros)
    return bag


def refusal_time(call: Callable[[], object]) -> tuple:
    """Return ``(seconds, error text)`` of a call expected to raise :class:`BagError`."""
    t0 = time.perf_counter()
    try:
        call()
    except BagError as err:
        return time.perf_counter() - t0, str(err)
    raise AssertionError('the bag of zeros was not refused')


def command_time(command: str, bag: Path) -> Optional[tuple]:
    """Return ``(seconds, exit code)`` of an installed command on ``bag``; None if absent."""
    exe = shutil.which(command)
    if exe is None:
        return None
    t0 = time.perf_counter()
    done = subprocess.run([exe, str(bag)], capture_output=True, text=True, timeout=600)
    return time.perf_counter() - t0, done.returncode


def main() -> None:
    """Print the refusal times for each size."""
    with tempfile.TemporaryDirectory(prefix='bench-bad-bags-') as tmp:
        root = Path(tmp)
        for label, size in SIZES:
            bag = zeros_bag(root, label.replace(' ', ''), size)
            seconds, text = refusal_time(lambda: recover_bag(bag, root / 'out'))
            print(f'{label} of zeros after the magic: recover_bag refused in {seconds:.3f} s')
            seconds, _ = refusal_time(lambda: read_bag(bag))
            print(f'{label} of zeros after the magic: read_bag (og-report) refused in '
                  f'{seconds:.3f} s')
            for command in ('og-bag-repair', 'og-report'):
                result = command_time(command, bag)
                if result is None:
                    print(f'  {command}: not on PATH (source the workspace), skipped')
                else:
                    print(f'  {command} end to end (start-up included): {result[0]:.2f} s, '
                          f'exit code {result[1]}')
        print(f'the refusal: {text}')


if __name__ == '__main__':
    main()
