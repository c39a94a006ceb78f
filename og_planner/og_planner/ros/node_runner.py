"""The one entry helper of the nodes' ``main()``: :func:`run_node`.

Every node runs the same way: rclpy is initialised with its signal handlers off (they would
invalidate the context under a running callback); SIGINT / SIGTERM only set a flag
(:class:`og_planner.ros.processes.StopSignal`), so the callback in progress finishes; the node
spins until the flag (or its own ``should_stop``); then the node's ``before_destroy`` hook
runs (the tracker aborts its execution, the recorder drains and closes its bag, the planner
drains its executor), the executor is shut down, the node destroyed and rclpy shut down,
whatever happened before.

One start-up policy for an invalid parameter: the node's constructor raises
(:class:`og_planner.ros.parameters.ParameterError`, any
:class:`~og_planner.core.models.errors.ProblemError`, an rclpy ``ParameterException``, or one of
the node's ``refused`` types), the reason is logged (fatal) and the exit code is
:data:`EXIT_INVALID_PARAMETERS` (1). A clean stop exits 0.
"""
from __future__ import annotations

from typing import Any, Callable, Optional, Sequence, Tuple, Type

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from og_planner.core.models.errors import ProblemError, shorten
from og_planner.ros.processes import StopSignal

__all__ = ['EXIT_INVALID_PARAMETERS', 'EXIT_OK', 'SPIN_PERIOD', 'run_node']

#: Exit code of a clean stop.
EXIT_OK = 0
#: Exit code when the start-up parameters are refused (every node).
EXIT_INVALID_PARAMETERS = 1
#: Spin period of the main loop (how soon a signal is acted on) [s].
SPIN_PERIOD = 0.1


def run_node(make_node: Callable[[], Any], name: str, *,
             args: Optional[Sequence[str]] = None,
             executor: Callable[[], Executor] = SingleThreadedExecutor,
             should_stop: Optional[Callable[[Any], bool]] = None,
             before_destroy: Optional[Callable[[Any, Executor], None]] = None,
             shutdown_timeout: float = 2.0,
             refusal: str = 'invalid parameters: ',
             refused: Tuple[Type[BaseException], ...] = ()) -> int:
    """Run one node until SIGINT / SIGTERM (or ``should_stop(node)``); return the exit code.

    Parameters
    ----------
    make_node : callable
        Builds the node (after ``rclpy.init``); raises for refused start-up parameters.
    name : str
        Logger name of the refusal message.
    args : sequence of str, optional
        Passed to ``rclpy.init``.
    executor : callable, optional
        Builds the executor (default single-threaded).
    should_stop : callable, optional
        ``should_stop(node)``: stop spinning too (e.g. the recorder's ``~/stop`` service).
    before_destroy : callable, optional
        ``before_destroy(node, executor)`` after spinning, before the executor is shut down
        and the node destroyed (also after an exception while spinning).
    shutdown_timeout : float, optional
        Of ``executor.shutdown`` [s].
    refusal : str, optional
        Prefix of the logged reason of a refused start-up.
    refused : tuple of exception types, optional
        Further exceptions of ``make_node`` that mean "refused parameters".

    Returns
    -------
    int
        :data:`EXIT_OK` or :data:`EXIT_INVALID_PARAMETERS`.
    """
    code = EXIT_OK
    with StopSignal() as stop:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        node = None
        spinner: Optional[Executor] = None
        try:
            try:
                node = make_node()
            except (ProblemError, ParameterException) + tuple(refused) as err:
                rclpy.logging.get_logger(name).fatal(shorten(f'{refusal}{err}'))
                code = EXIT_INVALID_PARAMETERS
            else:
                spinner = executor()
                spinner.add_node(node)
                while not stop.is_set() and rclpy.ok() \
                        and not (should_stop is not None and should_stop(node)):
                    spinner.spin_once(timeout_sec=SPIN_PERIOD)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            try:
                if before_destroy is not None and node is not None and spinner is not None:
                    before_destroy(node, spinner)
            finally:
                if spinner is not None:
                    spinner.shutdown(timeout_sec=shutdown_timeout)
                if node is not None:
                    node.destroy_node()
                rclpy.try_shutdown()
    return code
