"""The managed (lifecycle) node base of the planner and the tracker: :class:`ManagedNode`.

A :class:`ManagedNode` is an ``rclpy.lifecycle`` node (REP/design "managed nodes", as
nav2's servers) with the standard lifecycle services (``<node>/change_state``,
``<node>/get_state``, ``<node>/get_available_transitions``, ... of lifecycle_msgs) and
these states:

* ``unconfigured``: nothing is declared but ``autostart``; nothing is served;
* ``configure`` -> ``inactive``: the node declares and validates its parameters and builds
  its core objects, publishers, services and actions (:meth:`ManagedNode.configure_node`);
  a request or goal is then answered with a clear refusal (the node is not active), never
  dropped or crashed on;
* ``activate`` -> ``active``: the node serves (:meth:`ManagedNode.activate_node`: timers;
  the lifecycle publishers are enabled);
* ``deactivate`` -> ``inactive`` (:meth:`ManagedNode.deactivate_node`: work in progress is
  ended, timers are stopped);
* ``cleanup`` -> ``unconfigured`` (:meth:`ManagedNode.cleanup_node`: everything
  :meth:`~ManagedNode.configure_node` built is released; then every ROS entity created
  since — publishers, subscriptions, clients, services, timers, action servers — is
  destroyed by the base (:meth:`ManagedNode.destroy_configured`, in the spinning thread);
  the declared parameters and their values are kept, a new ``configure`` validates them
  again);
* ``shutdown`` (from any state) -> ``finalized``: deactivate and clean up as needed;
  :attr:`ManagedNode.finalized` is then true and the process ends with code 0
  (:func:`og_planner.ros.node_runner.run_node` stops spinning).

A transition whose hook raises fails (the node stays where it was, the reason logged as an
error: rclpy itself would swallow the exception without a word). The parameters are
declared on the first successful ``configure``; a refused start-up value (a
:class:`~og_planner.core.models.errors.ProblemError`, e.g.
:class:`og_planner.ros.parameters.ParameterError`) fails that ``configure``.

Parameter ``autostart`` (bool, default true, read-only): the constructor's
:meth:`ManagedNode.autostart` configures and activates the node at once, so ``ros2 run``,
the launch file and every in-process user of the node class see a serving node as before;
a refused start-up raises the configure's error (the node's :func:`main` exits 1 with the
reason). ``autostart: false`` leaves the node unconfigured, for a lifecycle manager (or
``ros2 lifecycle set <node> configure``).
"""
from __future__ import annotations

import threading
import time
import traceback
from typing import Any, Optional, Tuple, Type

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn

from og_planner.core.models.errors import ProblemError, shorten
from og_planner.ros.parameters import ParameterSpec, declare

__all__ = ['ACTIVE', 'AUTOSTART', 'FINALIZED', 'FINALIZE_GRACE', 'INACTIVE', 'UNCONFIGURED',
           'ManagedNode', 'inactive_reason']

#: The primary lifecycle states (lifecycle_msgs/msg/State labels).
UNCONFIGURED, INACTIVE, ACTIVE, FINALIZED = 'unconfigured', 'inactive', 'active', 'finalized'

#: Seconds a finalized node keeps spinning before its process ends (:meth:`ManagedNode.finished`).
FINALIZE_GRACE = 0.5

#: The ``autostart`` parameter of every managed node.
AUTOSTART = ParameterSpec(
    'autostart', 'bool', True,
    'configure and activate the node at start-up (false: it starts unconfigured, for a '
    'lifecycle manager or `ros2 lifecycle set <node> configure`)', read_only=True)


def inactive_reason(node_name: str, state: str) -> str:
    """Return the refusal text of a request to a node that is not active (names the fix)."""
    return (f'{node_name} is {state}, not active (lifecycle): nothing was done; activate it '
            f'first (ros2 lifecycle set {node_name} activate)')


class ManagedNode(LifecycleNode):
    """A lifecycle node whose transitions call four hooks (module docstring).

    Subclasses implement :meth:`configure_node`, :meth:`activate_node`,
    :meth:`deactivate_node` and :meth:`cleanup_node`, and call :meth:`autostart` at the end
    of their constructor.

    Parameters
    ----------
    node_name : str
    refused : tuple of exception types, optional
        Exceptions of :meth:`configure_node` that mean "refused start-up" besides
        :class:`~og_planner.core.models.errors.ProblemError` (logged without a traceback).
    **kwargs
        Passed to :class:`rclpy.lifecycle.LifecycleNode`.
    """

    def __init__(self, node_name: str, *, refused: Tuple[Type[BaseException], ...] = (),
                 **kwargs: Any) -> None:
        super().__init__(node_name, **kwargs)
        self._refused_errors = (ProblemError,) + tuple(refused)
        self._lifecycle_lock = threading.Lock()
        self._state = UNCONFIGURED
        self._finalized_at = 0.0  # (of the last state change)
        # The node's entities before the last configure (ids), see destroy_configured(),
        # and those marked for destruction.
        self._before_configure: set = set()
        self._to_destroy: list = []
        #: Why the last ``configure`` failed (``None`` after a successful one).
        self.configure_error: Optional[BaseException] = None
        declare(self, AUTOSTART)

    # -- the hooks ----------------------------------------------------------------------
    def configure_node(self) -> None:
        """Declare and validate the parameters, build the core objects and the interfaces."""

    def activate_node(self) -> None:
        """Start serving (timers); the lifecycle publishers are enabled by the base."""

    def deactivate_node(self) -> None:
        """Stop serving: end the work in progress, stop the timers."""

    def cleanup_node(self) -> None:
        """Release what :meth:`configure_node` built (also after it failed half-way)."""

    # -- the state ----------------------------------------------------------------------
    @property
    def lifecycle_state(self) -> str:
        """The current primary state: ``unconfigured``, ``inactive``, ``active``, ``finalized``."""
        with self._lifecycle_lock:
            return self._state

    @property
    def active(self) -> bool:
        """Whether the node is active (serving)."""
        return self.lifecycle_state == ACTIVE

    @property
    def finalized(self) -> bool:
        """Whether the node has been shut down (``shutdown`` transition)."""
        return self.lifecycle_state == FINALIZED

    def finished(self) -> bool:
        """Whether the process may end: finalized :data:`FINALIZE_GRACE` s ago or more.

        The grace lets the executor send the ``change_state`` response (and the transition
        event) of the shutdown before the node is destroyed (the ``should_stop`` of
        :func:`og_planner.ros.node_runner.run_node`).
        """
        with self._lifecycle_lock:
            return self._state == FINALIZED \
                and time.monotonic() - self._finalized_at >= FINALIZE_GRACE

    def _set_state(self, state: str) -> None:
        with self._lifecycle_lock:
            self._state = state
            self._finalized_at = time.monotonic()

    def autostart(self) -> None:
        """Configure and activate the node when ``autostart`` is true (the constructor's end).

        Raises
        ------
        ProblemError
            The configure's reason (e.g. a refused start-up parameter), or a ``refused``
            exception of the subclass: the node is left unconfigured.
        RuntimeError
            A transition failed for another reason (logged with its traceback).
        """
        if not self.get_parameter(AUTOSTART.name).value:
            self.get_logger().info('autostart is false: unconfigured, waiting for the '
                                   'lifecycle transitions (configure, activate)')
            return
        if self.trigger_configure() != TransitionCallbackReturn.SUCCESS:
            error = self.configure_error
            if isinstance(error, self._refused_errors):
                raise error
            raise RuntimeError(f'configure failed: {error}')
        if self.trigger_activate() != TransitionCallbackReturn.SUCCESS:
            raise RuntimeError('activate failed (see the log)')

    # -- the transitions ----------------------------------------------------------------
    def _run(self, what: str, hook: Any) -> Optional[BaseException]:
        """Run ``hook``; log and return its exception (``None``: it succeeded)."""
        try:
            hook()
        except self._refused_errors as err:
            self.get_logger().error(shorten(f'{what} failed: {err}'))
            return err
        except Exception as err:  # a transition never takes the node down
            self.get_logger().error(shorten(f'{what} failed: {type(err).__name__}: {err}')
                                    + '\n' + shorten(traceback.format_exc(), 4000))
            return err
        return None

    def _entities(self) -> list:
        return [*self.timers, *self.waitables, *self.services, *self.clients,
                *self.subscriptions, *self.publishers]

    def destroy_configured(self) -> None:
        """Mark every entity created since the last ``configure`` began for destruction.

        Timers, services, clients, subscriptions, publishers (lifecycle ones too) and
        waitables (action servers); the lifecycle and parameter services, created before,
        stay. They are destroyed by :meth:`release_configured`, which the spinning thread
        calls between two spins (:func:`og_planner.ros.node_runner.run_node`'s
        ``between_spins``): destroying a waitable (an action server, a publisher's QoS
        event handler) from a callback thread while the executor builds its wait set fails
        in rclpy 7.1 ("action server pointer is invalid": its executor skips a destroyed
        waitable's context but still adds it to the wait set). Until then a marked entity
        may still deliver a callback; the node refuses what it is not configured for.
        """
        with self._lifecycle_lock:
            self._to_destroy.extend(e for e in self._entities()
                                    if id(e) not in self._before_configure
                                    and all(e is not d for d in self._to_destroy))

    def release_configured(self) -> None:
        """Destroy the entities :meth:`destroy_configured` marked (spinning thread only)."""
        with self._lifecycle_lock:
            marked, self._to_destroy = self._to_destroy, []
        if not marked:
            return
        def of(entities) -> list:
            entities = list(entities)
            return [e for e in marked if any(e is x for x in entities)]
        for timer in of(self.timers):
            self.destroy_timer(timer)
        for service in of(self.services):
            self.destroy_service(service)
        for client in of(self.clients):
            self.destroy_client(client)
        for subscription in of(self.subscriptions):
            self.destroy_subscription(subscription)
        for publisher in of(self.publishers):
            self.destroy_lifecycle_publisher(publisher)
        for waitable in of(self.waitables):
            if callable(getattr(waitable, 'destroy', None)):
                waitable.destroy()
            if waitable in self.waitables:
                self.remove_waitable(waitable)

    def _cleanup_quietly(self) -> None:
        self._run('cleanup', self.cleanup_node)
        self._run('cleanup', self.destroy_configured)

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """``configure``: :meth:`configure_node`; on failure everything is released again."""
        self._before_configure = {id(entity) for entity in self._entities()}
        error = self._run('configure', self.configure_node)
        self.configure_error = error
        if error is not None:
            self._cleanup_quietly()
            return TransitionCallbackReturn.FAILURE
        self._set_state(INACTIVE)
        self.get_logger().info('configured (inactive)')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """``activate``: enable the lifecycle publishers, :meth:`activate_node`."""
        super().on_activate(state)
        if self._run('activate', self.activate_node) is not None:
            super().on_deactivate(state)
            return TransitionCallbackReturn.FAILURE
        self._set_state(ACTIVE)
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """``deactivate``: refuse new work, :meth:`deactivate_node`, disable the publishers."""
        self._set_state(INACTIVE)
        error = self._run('deactivate', self.deactivate_node)
        super().on_deactivate(state)
        self.get_logger().info('deactivated (inactive)')
        return TransitionCallbackReturn.SUCCESS if error is None \
            else TransitionCallbackReturn.ERROR

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """``cleanup``: :meth:`cleanup_node`, then :meth:`destroy_configured`."""
        errors = [self._run('cleanup', self.cleanup_node),
                  self._run('cleanup', self.destroy_configured)]
        error = errors[0] or errors[1]
        self._set_state(UNCONFIGURED)
        self.get_logger().info('cleaned up (unconfigured)')
        return TransitionCallbackReturn.SUCCESS if error is None \
            else TransitionCallbackReturn.ERROR

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """``shutdown`` from any state: deactivate and clean up as needed, then finalized."""
        previous = self.lifecycle_state
        if previous == ACTIVE:
            self.on_deactivate(state)
        if previous in (ACTIVE, INACTIVE):
            self._cleanup_quietly()
        self._set_state(FINALIZED)
        self.get_logger().info(f'shut down from {previous} (finalized): the node ends')
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Handle a failed transition: release everything, back to unconfigured."""
        self._cleanup_quietly()
        self._set_state(UNCONFIGURED)
        self.get_logger().error(f'error processing after {state.label}: cleaned up '
                                '(unconfigured)')
        return TransitionCallbackReturn.SUCCESS

