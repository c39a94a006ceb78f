"""One line on stderr for a command line that failed: on its input (exit 1), its arguments (2).

Shared by ``og-bag-repair`` (:func:`og_planner.bag.recovery.main`) and ``og-report`` /
``og-report-all`` (:mod:`og_planner.report.cli`): an error they expect (a bad bag, an
unreadable file) is printed as ``<prog>: <message>``; any other exception as
``<prog>: <context>: <type>: <message>``, never a traceback. Messages are folded onto one
line. Bad arguments: :class:`OneLineParser` (every command line of the project, ``og-plan``
too). Standard library only (no ROS, no planning core), so importing it costs nothing.
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import Optional, Tuple, Type

__all__ = ['OneLineParser', 'fail', 'one_line', 'write_stdout']


def one_line(exc: BaseException) -> str:
    """Return the message of ``exc`` with every run of white space folded to one space."""
    return ' '.join(str(exc).split())


def fail(prog: str, exc: BaseException, expected: Tuple[Type[BaseException], ...] = (),
         context: Optional[str] = None) -> int:
    """Print the one-line error of command ``prog`` on stderr and return exit code 1.

    Parameters
    ----------
    prog : str
        The command's name, the line's prefix.
    exc : BaseException
        The error that ended the command.
    expected : tuple of exception types, optional
        Errors whose message says all (printed as ``<prog>: <message>``).
    context : str, optional
        What the command was doing, for any other error (printed as
        ``<prog>: <context>: <type>: <message>``); without it every error is printed as
        an expected one.

    Returns
    -------
    int
        1.
    """
    if isinstance(exc, expected) or context is None:
        print(f'{prog}: {one_line(exc)}', file=sys.stderr)
    else:
        print(f'{prog}: {context}: {type(exc).__name__}: {one_line(exc)}', file=sys.stderr)
    return 1


def write_stdout(text: str) -> None:
    """Write ``text`` to stdout and flush; a closed pipe (``| head``) ends the output quietly.

    After a :class:`BrokenPipeError` stdout is pointed at ``os.devnull`` so that the
    interpreter's final flush does not fail again.
    """
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
    except BrokenPipeError:
        try:
            sys.stdout = open(os.devnull, 'w')
        except OSError:  # pragma: no cover
            pass


class OneLineParser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr (exit code 2).

    The line is ``<prog>: error: <message> (see <prog> --help)``; used by every command
    line of the project (``og-plan``, ``og-report``, ``og-report-all``).
    """

    def error(self, message: str) -> None:  # type: ignore[override]
        """Write ``message`` as one line on stderr and exit with code 2."""
        sys.stderr.write(f'{self.prog}: error: {message} (see {self.prog} --help)\n')
        raise SystemExit(2)
