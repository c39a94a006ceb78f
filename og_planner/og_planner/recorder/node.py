"""The recorder node: records the project's topics into a rosbag2 bag (MCAP by default).

Executable ``recorder_node``, node name ``recorder``. It does what ``ros2 bag record``
does on a ROS install (the documented alternative there), with the bag library of
:mod:`og_planner.bag`: raw CDR subscriptions, QoS matched to what the publishers offer,
the offered QoS profiles, type hashes and full message definitions stored, receive-time
stamps from the node clock.

Parameters (all read-only: set them at start-up; :data:`PARAMETER_SPECS`)
-------------------------------------------------------------------------
``output`` (string)
    Bag directory to create. It must not exist: the node refuses to start (exit code 1,
    like any refused start-up parameter of any node, :mod:`og_planner.ros.node_runner`; the
    directory untouched) rather than overwrite anything. Empty (default): a new
    ``rosbag2_YYYY_MM_DD-HH_MM_SS`` in the current directory, like ``ros2 bag record``.
``topics`` (string array)
    Topics to record; relative names are resolved against the node namespace. Default:
    every project topic (:data:`og_planner.bag.interfaces.PROJECT_TOPICS`): ``planned_trajectory``,
    ``planned_path``, ``plan_markers``, ``cmd``, ``range``, ``ground_truth``,
    ``ground_truth_state``, ``robot_info``, ``estimate``, ``executed_belief``,
    ``execute/_action/feedback``, ``execute/_action/status``, ``execution_events`` (the
    tracker's events: reliable and volatile as the tracker offers them, so they are
    recorded from the recorder's start on), ``/diagnostics``, ``run_info``.
``discovery_period`` (double, s, default 0.1)
    How often the graph is polled for topics not recorded yet. A topic is subscribed when
    it has a publisher; its type comes from the graph (``get_topic_names_and_types``).
``storage`` (string, default ``mcap``)
    ``mcap`` or ``sqlite3``.
``flush_interval`` (double, s, default 0.25, at most 0.5)
    MCAP: how often the pending chunk is closed and the file flushed and fsynced,
    whether messages arrive or not (:class:`og_planner.bag.writer.BagWriter`) — what a SIGKILL
    can lose at most, besides the messages still in flight.

QoS
---
Like rosbag2's recorder: the subscription is reliable if every publisher offers reliable
(else best effort) and transient-local if every publisher offers transient-local (else
volatile) — so a latched plan published before the recorder started is recorded, and
sensor-data (best-effort) publishers are matched. History is keep-last with depth
:data:`QUEUE_DEPTH`. A publisher joining later with an incompatible QoS is reported.

Stopping
--------
SIGINT (Ctrl-C) or SIGTERM: the node stops taking new messages, processes those already
received (at most :data:`DRAIN_TIME` s), closes the bag — ``metadata.yaml`` is written, the
bag is readable — logs the count per topic and exits 0. The service ``~/stop``
(``std_srvs/srv/Trigger``, when std_srvs is installed) does the same. The signal handlers
only set a flag (rclpy's own are disabled), so a signal can never interrupt a write.

A SIGKILL (or a crash) cannot be caught: it leaves an unfinished bag — the MCAP file
without summary, footer and ``metadata.yaml``. The bag is created first at start-up (its
directory, the storage file and the MCAP header, fsynced), before the message types are
built and before any topic is discovered or subscribed, and the bag writer closes and
flushes a chunk every ``flush_interval`` s: from the moment the node logs ``recording to``
the file holds every message recorded up to the last flush, in complete chunks (none: the
header alone); ``og-bag-repair <bag>`` (:mod:`og_planner.bag.recovery`) rebuilds a
finished bag from them (the original is kept as ``<bag>.unfinished``; an empty bag when
the kill came before the first flushed message), and ``og-report`` reports from such a
repaired copy on its own. While the node runs, the storage file is locked (``flock``), so a repair
of a bag that is still being recorded is refused. sqlite3 bags are not recovered.
"""
from __future__ import annotations

import datetime
import importlib
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

import rclpy
from rclpy.event_handler import QoSRequestedIncompatibleQoSInfo, SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos

from og_planner.bag.writer import DEFAULT_FLUSH_INTERVAL, STORAGE_PLUGINS, BagWriter
from og_planner.bag.interfaces import PROJECT_TOPICS
from og_planner.bag.errors import BagError
from og_planner.bag.qos import qos_profile
from og_planner.core.models.errors import format_value
from og_planner.ros.node_runner import EXIT_INVALID_PARAMETERS, run_node
from og_planner.ros.parameters import ParameterError, ParameterSpec, declare_parameters

#: Default topics: every topic of the project graph (docs/ARCHITECTURE.md).
DEFAULT_TOPICS: List[str] = list(PROJECT_TOPICS)
#: Keep-last depth of every recording subscription.
QUEUE_DEPTH = 1000
#: Longest time spent processing already received messages after a stop request [s].
DRAIN_TIME = 1.0
#: Largest accepted ``flush_interval`` [s]: a kill loses at most about this much.
MAX_FLUSH_INTERVAL = 0.5
#: Exit code when the node refuses its parameters (e.g. ``output`` exists): every node's.
EXIT_REFUSED = EXIT_INVALID_PARAMETERS


class RecorderConfigError(ParameterError):
    """A parameter the recorder refuses to start with (the message names it)."""


def _number_in(name: str, high: float):
    """Make a validator accepting a number in ``(0, high]`` seconds."""
    def reason(value: Any) -> Optional[str]:
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not 0.0 < float(value) <= high:
            return f'{name}: must be a number in (0, {high:g}] s, got {format_value(value)}'
        return None
    return reason


def _storage_reason(value: Any) -> Optional[str]:
    if value not in STORAGE_PLUGINS:
        return f'storage: must be one of {sorted(STORAGE_PLUGINS)}, got {format_value(value)}'
    return None


def _topics_reason(value: Any) -> Optional[str]:
    if not isinstance(value, (list, tuple)) or not value \
            or not all(isinstance(t, str) and t for t in value):
        return f'topics: must be a non-empty array of topic names, got {format_value(value)}'
    return None


#: The recorder's parameters (all read-only; the numbers may be given as integers).
PARAMETER_SPECS = (
    ParameterSpec('output', 'string', '', 'Bag directory to create (must not exist); empty: '
                  'rosbag2_YYYY_MM_DD-HH_MM_SS in the current directory.', read_only=True),
    ParameterSpec('topics', 'string_array', DEFAULT_TOPICS, 'Topics to record (relative '
                  'names resolved against the node namespace).', read_only=True,
                  validate=_topics_reason),
    ParameterSpec('discovery_period', 'double', 0.1, 'How often the graph is polled for '
                  'topics not recorded yet [s].', '(0, 60]', read_only=True,
                  validate=_number_in('discovery_period', 60.0), dynamic_typing=True),
    ParameterSpec('storage', 'string', 'mcap', 'Storage plugin.', 'mcap or sqlite3',
                  read_only=True, validate=_storage_reason),
    ParameterSpec('flush_interval', 'double', DEFAULT_FLUSH_INTERVAL, 'MCAP: how often the '
                  'pending chunk is closed and the file flushed and fsynced [s].',
                  f'(0, {MAX_FLUSH_INTERVAL:g}]', read_only=True,
                  validate=_number_in('flush_interval', MAX_FLUSH_INTERVAL),
                  dynamic_typing=True),
)


def message_class(msgtype: str) -> Any:
    """Import the rclpy message class of ``pkg/msg/Name`` or implicit ``pkg/action/A_Suffix``.

    Raises
    ------
    ImportError, AttributeError
        When the package or type is not installed.
    """
    package, kind, name = msgtype.split('/')
    module = importlib.import_module(f'{package}.{kind}')
    cls = getattr(module, name, None)
    if cls is None and '_' in name:  # Execute_FeedbackMessage lives next to Execute
        owner = getattr(module, name.split('_', 1)[0])
        cls = getattr(sys.modules[owner.__module__], name)
    if cls is None:
        raise AttributeError(f'{package}.{kind} has no type {name}')
    return cls


def offered_qos(profile: QoSProfile) -> Qos:
    """Convert a publisher's offered QoS (``get_publishers_info_by_topic``) to rosbag2's form."""
    return qos_profile(
        int(profile.reliability), int(profile.durability), history=int(profile.history),
        depth=int(profile.depth), deadline_ns=profile.deadline.nanoseconds,
        lifespan_ns=profile.lifespan.nanoseconds, liveliness=int(profile.liveliness),
        liveliness_lease_duration_ns=profile.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions))


def subscription_qos(offers: Sequence[QoSProfile], depth: int = QUEUE_DEPTH) -> QoSProfile:
    """Choose a subscription QoS compatible with every offer and as strong as all allow."""
    reliable = all(int(q.reliability) == int(ReliabilityPolicy.RELIABLE) for q in offers)
    latched = all(int(q.durability) == int(DurabilityPolicy.TRANSIENT_LOCAL) for q in offers)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _describe(profile: QoSProfile) -> str:
    return (f'{ReliabilityPolicy(profile.reliability).name.lower()}, '
            f'{DurabilityPolicy(profile.durability).name.lower()}')


class Recorder(Node):
    """Subscribe (raw) to the configured topics and write every message to one bag.

    Parameters
    ----------
    **kwargs:
        Passed to :class:`rclpy.node.Node` (``context``, ``parameter_overrides``, ...).

    Raises
    ------
    ParameterError
        For a refused parameter (a bad value, or a value of the wrong type; a
        :class:`RecorderConfigError` for ``output`` and ``topics``); nothing is created on
        disk then.
    BagError
        If the bag cannot be created (e.g. ``output`` appeared meanwhile).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('recorder', **kwargs)
        self._params = declare_parameters(self, PARAMETER_SPECS)
        output, topics, period, storage, flush = self._read_parameters()

        self.stop_requested = False
        self.received = 0
        self._wanted = topics
        self._pending = list(topics)
        self._recording: Dict[str, Any] = {}
        self._warned: set = set()
        self._closed_counts: Optional[Dict[str, int]] = None
        # The bag first — its directory, the storage file and (MCAP) the header, fsynced —
        # before the types are built and any topic is discovered: from here on a kill leaves
        # a bag that og-bag-repair recovers (an empty one before the first flushed message).
        self._writer = BagWriter(output, storage, flush_interval=flush).open()
        self.output = output
        try:
            self._writer.typestore.fielddefs  # the project's types, before the first topic
        except BaseException:
            self._writer.close()
            raise
        self.get_logger().info(
            f'recording to {output} ({storage}): {", ".join(topics)}')
        self._timer = self.create_timer(period, self._discover)
        self._stop_service = self._create_stop_service()
        self._discover()

    # -- configuration ---------------------------------------------------------------------
    def _read_parameters(self):
        output = str(self._params.get('output') or '')
        if not output:
            output = datetime.datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
        out = Path(output).expanduser().absolute()
        if out.exists() or out.is_symlink():
            raise RecorderConfigError(
                f'output: {out} exists already; refusing to overwrite it (choose a new bag '
                'directory)', field='output')
        raw_topics = self._params.get('topics')
        topics: List[str] = []
        for index, name in enumerate(raw_topics):
            try:
                resolved = self.resolve_topic_name(name)
            except Exception as err:  # rclpy raises RCLError (not importable portably)
                raise RecorderConfigError(f'topics[{index}]: invalid topic name '
                                          f'{format_value(name)}: {err}',
                                          field='topics') from None
            if resolved not in topics:
                topics.append(resolved)
        return (out, topics, self._params.get('discovery_period'),
                self._params.get('storage'), self._params.get('flush_interval'))

    def _create_stop_service(self):
        try:
            from std_srvs.srv import Trigger
        except ImportError:  # signals stop the recorder too
            return None
        return self.create_service(Trigger, '~/stop', self._on_stop)

    def _on_stop(self, request: Any, response: Any) -> Any:
        self.stop_requested = True
        response.success = True
        response.message = f'stopping; closing {self.output}'
        return response

    # -- discovery and recording -----------------------------------------------------------
    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def _discover(self) -> None:
        """Subscribe to every wanted topic that has a publisher by now."""
        if not self._pending or not self._writer.is_open:
            return
        graph = dict(self.get_topic_names_and_types())
        for topic in [t for t in self._pending if t in graph]:
            try:
                self._subscribe(topic)
            except Exception as err:  # never let one topic stop the recording of the others
                if topic in self._pending:
                    self._pending.remove(topic)
                self.get_logger().error(f'not recording {topic}: {type(err).__name__}: {err}')

    def _subscribe(self, topic: str) -> None:
        """Add ``topic`` to the bag and subscribe to it, if it has a publisher."""
        infos = self.get_publishers_info_by_topic(topic)
        if not infos:
            return  # subscribers only: the QoS to match is not known yet
        types = sorted({i.topic_type for i in infos})
        msgtype = infos[0].topic_type
        if len(types) > 1:
            self._warn_once(f'types:{topic}', f'{topic} has publishers of several types '
                            f'{types}; recording {msgtype} only')
        infos = [i for i in infos if i.topic_type == msgtype]
        try:
            cls = message_class(msgtype)
            self._writer.add_topic(topic, msgtype, [offered_qos(i.qos_profile)
                                                    for i in infos])
        except (BagError, ImportError, AttributeError, ValueError) as err:
            self._pending.remove(topic)
            self.get_logger().error(f'not recording {topic} [{msgtype}]: {err}')
            return
        expected = self._writer.typestore.hash_rihs01(msgtype)
        offered_hashes = {str(i.topic_type_hash) for i in infos} - {expected}
        if any(h.startswith('RIHS01_') for h in offered_hashes):
            self._warn_once(f'hash:{topic}', (
                f'{topic}: publisher type hash {sorted(offered_hashes)} differs from the '
                f'recorder\'s definition of {msgtype} ({expected}); the bag embeds the '
                'recorder\'s definition'))
        qos = subscription_qos([i.qos_profile for i in infos])
        events = SubscriptionEventCallbacks(
            incompatible_qos=partial(self._on_incompatible, topic))
        self._recording[topic] = self.create_subscription(
            cls, topic, partial(self._on_message, topic), qos, raw=True,
            event_callbacks=events)
        self._pending.remove(topic)
        self.get_logger().info(
            f'recording {topic} [{msgtype}] ({_describe(qos)}; {len(infos)} publisher'
            f'{"s" if len(infos) != 1 else ""})')

    def _on_incompatible(self, topic: str, event: QoSRequestedIncompatibleQoSInfo) -> None:
        self.get_logger().warning(
            f'{topic}: a publisher offers a QoS incompatible with the recording subscription '
            f'(policy {event.last_policy_kind}); its messages are not recorded')

    def _on_message(self, topic: str, data: bytes) -> None:
        stamp = self.get_clock().now().nanoseconds
        self.received += 1
        try:
            self._writer.write(topic, stamp, data)
        except BagError as err:  # after close, or a malformed sample
            self._warn_once(f'write:{topic}', f'{topic}: message not recorded: {err}')

    # -- stopping --------------------------------------------------------------------------
    @property
    def counts(self) -> Dict[str, int]:
        """Messages recorded so far per subscribed topic."""
        return self._writer.counts

    def stop_discovery(self) -> None:
        """Stop polling the graph (before draining)."""
        self._timer.cancel()

    def close(self) -> Dict[str, int]:
        """Close the bag (idempotent) and log the count of messages per topic."""
        if self._closed_counts is not None:
            return self._closed_counts
        self._timer.cancel()
        counts = self._writer.close()
        self._closed_counts = counts
        if self._writer.flush_error is not None:
            self.get_logger().warning(
                f'flushing {self.output} failed at least once (a kill then loses more): '
                f'{self._writer.flush_error}')
        per_topic = ', '.join(f'{t}: {counts.get(t, 0)}' for t in self._wanted if t in counts)
        missing = [t for t in self._wanted if t not in counts]
        self.get_logger().info(
            f'closed bag {self.output}: {sum(counts.values())} messages recorded'
            f'{" (" + per_topic + ")" if per_topic else ""}'
            f'{"; never published: " + ", ".join(missing) if missing else ""}')
        return counts


def _drain(executor: SingleThreadedExecutor, node: Recorder, budget: float) -> None:
    """Process the messages already received, until none arrives or ``budget`` s pass."""
    deadline = time.monotonic() + budget
    while time.monotonic() < deadline:
        before = node.received
        executor.spin_once(timeout_sec=0.05)
        if node.received == before:
            break


def _finish(node: Recorder, executor: SingleThreadedExecutor) -> None:
    """Stop discovery, process the messages already received, close the bag."""
    try:
        node.stop_discovery()
        if rclpy.ok():
            _drain(executor, node, DRAIN_TIME)
    finally:
        node.close()


def main(args: Optional[List[str]] = None) -> int:
    """Run the recorder until SIGINT / SIGTERM / ``~/stop``; return the exit code.

    :func:`og_planner.ros.node_runner.run_node`: 0 after a clean stop (the bag closed), 1
    (:data:`EXIT_REFUSED`) when a parameter is refused or the bag cannot be created.
    """
    return run_node(Recorder, 'recorder', args=args,
                    should_stop=lambda node: node.stop_requested, before_destroy=_finish,
                    refusal='refusing to record: ', refused=(BagError,))


if __name__ == '__main__':
    sys.exit(main())
