"""The one entry helper of the nodes' ``main()``: :func:`run_node`.

Every node runs the same way: rclpy is initialised with its signal handlers off (they would
invalidate the context under a running callback); SIGINT / SIGTERM only set a flag
(:class:`og_planner.ros.processes.StopSignal`), so the callback in progress finishes; the node
spins until the flag (or its own ``should_stop``); then the node's ``before_destroy`` hook
runs (the tracker aborts its execution, the recorder drains and closes its bag, the planner
drains its executor), the executor is shut down, the node destroyed and rclpy shut down,
whatever happened before.

One start-up policy for an invalid parameter: a command line rcl cannot parse (``-p
frame_id:=``) or the node's constructor raises
(:class:`og_planner.ros.parameters.ParameterError`, any
:class:`~og_planner.core.models.errors.ProblemError`, an rclpy ``ParameterException``, or one of
the node's ``refused`` types), the reason is logged (fatal) and the exit code is
:data:`EXIT_INVALID_PARAMETERS` (1). A clean stop exits 0.

One node per name (``unique_name=True``: the planner, the tracker, the simulated robot):
after the node is built and before it spins (so it has answered nothing and published
nothing), :func:`wait_for_duplicate` watches the graph for :data:`DISCOVERY_WINDOW` s
(counted from ``rclpy.init``, so the node's own construction is part of it) for another
node of the same fully qualified name; if there is one, the reason is logged (fatal),
the node is destroyed and the exit code is :data:`EXIT_DUPLICATE_NAME` (3). The node that
was there first keeps serving. Two nodes started within one window of each other may
both refuse (neither can tell which came first); never do both serve.

A SIGINT / SIGTERM at any moment (also while the node is built or the graph watched)
ends the node with exit code 0 and no traceback; before :func:`run_node` runs, the entry
points (:mod:`og_planner.ros.entry`) catch it.
"""
from __future__ import annotations

import time
from typing import Any, Callable, Optional, Sequence, Tuple, Type

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.signals import SignalHandlerOptions

from og_planner.core.models.errors import ProblemError, shorten
from og_planner.ros.processes import StopSignal

__all__ = ['DISCOVERY_WINDOW', 'EXIT_DUPLICATE_NAME', 'EXIT_INVALID_PARAMETERS', 'EXIT_OK',
           'SPIN_PERIOD', 'UNIQUE_LOG', 'run_node', 'same_name_count', 'wait_for_duplicate']

#: Exit code of a clean stop.
EXIT_OK = 0
#: Exit code when the start-up parameters are refused (every node).
EXIT_INVALID_PARAMETERS = 1
#: Exit code when another node of the same fully qualified name is on the graph.
EXIT_DUPLICATE_NAME = 3
#: Spin period of the main loop (how soon a signal is acted on) [s].
SPIN_PERIOD = 0.1
#: How long a starting node watches the graph for a node of its name [s], from
#: ``rclpy.init``. Fast DDS (LOCALHOST range) announces a participant 5 times at 0.1 s, then
#: every 3 s: a new node saw an existing one after 0 to 3.0 s (measured on a loaded 2-core
#: machine, docs/PLANNER_REQUESTS.md), so the window covers one periodic announcement.
DISCOVERY_WINDOW = 3.5
#: Start of the line a ``unique_name`` node logs once its window has passed (it then spins).
UNIQUE_LOG = 'spinning: no other node named'
#: Poll period of :func:`wait_for_duplicate` [s].
DISCOVERY_POLL = 0.05


def same_name_count(node: Any) -> int:
    """Nodes on the graph with ``node``'s fully qualified name, ``node`` included."""
    name, namespace = node.get_name(), node.get_namespace()
    return sum(1 for n, ns in node.get_node_names_and_namespaces()
               if n == name and ns == namespace)


def wait_for_duplicate(node: Any, deadline: float,
                       stop: Callable[[], bool] = lambda: False) -> int:
    """Watch the graph until ``deadline`` (``time.monotonic``) for nodes of ``node``'s name.

    Parameters
    ----------
    node : rclpy.node.Node
        A node on the graph (not spinning is fine: the graph is the middleware's).
    deadline : float
        When to stop watching (``time.monotonic()`` seconds).
    stop : callable, optional
        Polled; true ends the watch early (a stop signal): returns 0.

    Returns
    -------
    int
        How many other nodes have ``node``'s fully qualified name (0: none seen by the
        deadline); returns as soon as one is seen.
    """
    while not stop():
        others = same_name_count(node) - 1
        if others > 0:
            return others
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return 0
        time.sleep(min(DISCOVERY_POLL, remaining))
    return 0


def run_node(make_node: Callable[[], Any], name: str, *,
             args: Optional[Sequence[str]] = None,
             executor: Callable[[], Executor] = SingleThreadedExecutor,
             should_stop: Optional[Callable[[Any], bool]] = None,
             before_destroy: Optional[Callable[[Any, Executor], None]] = None,
             shutdown_timeout: float = 2.0,
             refusal: str = 'invalid parameters: ',
             refused: Tuple[Type[BaseException], ...] = (),
             unique_name: bool = False,
             between_spins: Optional[Callable[[Any], None]] = None) -> int:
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
    unique_name : bool, optional
        Refuse to run when another node of the node's fully qualified name is on the graph
        (:func:`wait_for_duplicate`, :data:`DISCOVERY_WINDOW`; module docstring).
    between_spins : callable, optional
        ``between_spins(node)`` in the spinning thread after every spin (no wait set is
        being built then): e.g. a managed node destroys the entities of its cleanup
        (:meth:`og_planner.ros.managed_node.ManagedNode.release_configured`).

    Returns
    -------
    int
        :data:`EXIT_OK`, :data:`EXIT_INVALID_PARAMETERS` or :data:`EXIT_DUPLICATE_NAME`.
    """
    code = EXIT_OK
    with StopSignal() as stop:
        try:
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except _rclpy.RCLError as err:
            # rcl refuses the command line (e.g. ``-p frame_id:=``, an empty value: write
            # ``-p frame_id:="''"`` for an empty string, which the node then judges).
            rclpy.logging.get_logger(name).fatal(shorten(
                f'invalid command-line arguments: {" ".join(str(err).split())}'))
            return EXIT_INVALID_PARAMETERS
        deadline = time.monotonic() + DISCOVERY_WINDOW
        node = None
        spinner: Optional[Executor] = None
        try:
            try:
                node = make_node()
            except (ProblemError, ParameterException) + tuple(refused) as err:
                rclpy.logging.get_logger(name).fatal(shorten(f'{refusal}{err}'))
                code = EXIT_INVALID_PARAMETERS
            else:
                others = (wait_for_duplicate(node, deadline, stop.is_set)
                          if unique_name and not stop.is_set() else 0)
                if others:
                    rclpy.logging.get_logger(name).fatal(
                        f'another node named {node.get_fully_qualified_name()!r} is on the '
                        f'graph ({others} other); refusing to start: two nodes of one name '
                        'would both answer its services and actions (stop the other one or '
                        'start this one under another name, e.g. --ros-args -r __node:=NAME)')
                    return EXIT_DUPLICATE_NAME
                if unique_name and not stop.is_set():
                    rclpy.logging.get_logger(name).info(
                        f'{UNIQUE_LOG} {node.get_fully_qualified_name()!r} on the graph')
                spinner = executor()
                spinner.add_node(node)
                while not stop.is_set() and rclpy.ok() \
                        and not (should_stop is not None and should_stop(node)):
                    spinner.spin_once(timeout_sec=SPIN_PERIOD)
                    if between_spins is not None:
                        between_spins(node)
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
