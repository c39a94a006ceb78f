"""Writing rosbag2 bags (version 9, MCAP or sqlite3) from raw CDR messages: :class:`BagWriter`.

It wraps rosbags' :class:`rosbags.rosbag2.Writer`: one connection per topic with the
offered QoS profiles and the full definition from the :class:`InterfaceLibrary`, one lock
around every write, and a clean close (``metadata.yaml`` written) even when the ``with``
block is left by an exception or a signal. Against what cannot be caught (SIGKILL, a
crash, a power cut) it closes the pending MCAP chunk and fsyncs the file every
``flush_interval`` (:data:`DEFAULT_FLUSH_INTERVAL`, 0.25 s) — the bounded flush — so that
the storage file always holds complete chunks up to the last flush;
:mod:`og_planner.bag.recovery` (``og-bag-repair``) rebuilds a finished bag from them.
"""
from __future__ import annotations

import fcntl
import os
import threading
from pathlib import Path
from typing import Any, Dict, Mapping, Optional, Sequence

import numpy as np
from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.typesys import TypesysError
from rosbags.typesys.store import Typestore

from og_planner.bag.errors import BagError
from og_planner.bag.interfaces import TYPE_NAME, InterfaceLibrary, project_typestore

__all__ = ['BagWriter', 'DEFAULT_FLUSH_INTERVAL', 'STORAGE_PLUGINS']

#: Storage identifiers (``metadata.yaml`` ``storage_identifier``) and rosbags' plugins.
STORAGE_PLUGINS: Mapping[str, StoragePlugin] = {
    'mcap': StoragePlugin.MCAP,
    'sqlite3': StoragePlugin.SQLITE3,
}

#: How often (s) :class:`BagWriter` closes the pending MCAP chunk and flushes + fsyncs the
#: storage file, so that a killed recording loses at most this much (plus what is in flight).
DEFAULT_FLUSH_INTERVAL = 0.25


class BagWriter:
    """Write a rosbag2 bag (version 9, MCAP or sqlite3) from raw CDR messages.

    Parameters
    ----------
    path:
        Bag directory to create; it must not exist (never overwritten).
    storage:
        ``'mcap'`` (default, Jazzy's default) or ``'sqlite3'``.
    typestore:
        Types to write; default :func:`project_typestore`, built on first use
        (:attr:`typestore`), so that :meth:`open` creates the bag without waiting for it.
        Types missing from it are looked up on the ament index by :meth:`add_topic`.
    library:
        Interface files (definitions embedded in the bag); default: a new
        :class:`InterfaceLibrary`.
    flush_interval:
        MCAP only: every ``flush_interval`` s (default :data:`DEFAULT_FLUSH_INTERVAL`) a
        background thread calls :meth:`flush`, whether messages arrive or not. ``None``:
        no timer (chunks of rosbags' 1 MiB; :meth:`flush` can still be called).

    Raises
    ------
    BagError
        ``kind='exists'`` if ``path`` exists, ``kind='usage'`` for an unknown storage or
        a ``flush_interval`` that is not a positive number.

    Notes
    -----
    Use as a context manager, or call :meth:`open` and :meth:`close`. Leaving the
    ``with`` block by any exception (``KeyboardInterrupt`` included) still closes the bag
    cleanly — what was written is kept and ``metadata.yaml`` is written. All methods are
    thread-safe (one lock). Bad calls (unknown type or topic, wrong argument types) raise
    :class:`BagError` before anything is written.

    Surviving a kill (MCAP): rosbags' MCAP writer keeps the pending chunk (the schemas,
    channels and messages since the last chunk) in memory until it reaches 1 MiB, and the
    file object buffers on top of that, so a SIGKILL used to leave an empty or unreadable
    file. Here :meth:`open` writes the MCAP header through to the file, and
    :meth:`flush` — on the timer — closes the pending chunk when it holds a message (the
    chunk and its message indexes are written by rosbags' own ``close_chunk``), flushes
    the file object and fsyncs the file. After a kill the storage file is then a
    valid MCAP data section — header, complete chunks, possibly one cut-off record at
    the end — without summary, footer or ``metadata.yaml``;
    :func:`og_planner.bag.recovery.recover_bag` (``og-bag-repair``; ``og-report`` reports
    from a repaired copy on its own) rebuilds a finished bag from it. A clean
    :meth:`close` writes the same rosbag2 bag as before, only with more, smaller chunks.
    While the bag is open the storage file carries an exclusive ``flock`` (released by the
    kernel when the process dies, best effort: skipped where the file system has no
    ``flock``), so that recovery can refuse a bag that is still being recorded.
    """

    def __init__(self, path: os.PathLike, storage: str = 'mcap', *,
                 typestore: Optional[Typestore] = None,
                 library: Optional[InterfaceLibrary] = None,
                 flush_interval: Optional[float] = DEFAULT_FLUSH_INTERVAL) -> None:
        self.path = Path(path)
        if storage not in STORAGE_PLUGINS:
            raise BagError(f'storage must be one of {sorted(STORAGE_PLUGINS)}, got {storage!r}')
        if flush_interval is not None and (
                isinstance(flush_interval, bool) or not isinstance(flush_interval, (int, float))
                or not 0.0 < float(flush_interval) < float('inf')):
            raise BagError(f'flush_interval must be a positive number of seconds or None, '
                           f'got {flush_interval!r}')
        self.flush_interval = None if flush_interval is None else float(flush_interval)
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f'{self.path} exists already; refusing to overwrite it '
                           '(choose a new bag directory)', kind='exists', path=self.path)
        self.storage = storage
        self.library = library or InterfaceLibrary()
        self._typestore = typestore
        self._types_lock = threading.Lock()
        self._writer: Optional[Writer] = None
        self._connections: Dict[str, Connection] = {}
        self._counts: Dict[str, int] = {}
        self._closed = False
        self._lock = threading.Lock()
        self._sync_lock = threading.Lock()  # fsync outside _lock; close() waits for it
        self._stop_flushing = threading.Event()
        self._flusher: Optional[threading.Thread] = None
        #: Chunks closed by :meth:`flush`, and the last error of the flush thread.
        self.flushes = 0
        self.flush_error: Optional[BaseException] = None

    @property
    def typestore(self) -> Typestore:
        """The types to write (the default :func:`project_typestore` built on first use)."""
        with self._types_lock:
            if self._typestore is None:
                self._typestore = project_typestore(self.library)
            return self._typestore

    # -- lifecycle -------------------------------------------------------------------------
    def open(self) -> 'BagWriter':
        """Create the bag directory and its storage file."""
        with self._lock:
            if self._writer is not None or self._closed:
                raise BagError(f'bag {self.path} was opened already')
            writer = Writer(self.path, version=9, storage_plugin=STORAGE_PLUGINS[self.storage])
            try:
                writer.open()
            except WriterError as err:
                raise BagError(str(err), kind='exists', path=self.path) from None
            except OSError as err:  # e.g. no permission: leave nothing half-made behind
                if self.path.is_dir() and not any(self.path.iterdir()):
                    self.path.rmdir()
                raise BagError(f'cannot create bag {self.path}: {err}', path=self.path) from None
            self._writer = writer
            handle = self._mcap_file()
            if handle is not None:
                try:
                    fcntl.flock(handle.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError:  # a file system without flock: recovery cannot tell then
                    pass
                handle.flush()  # the magic and header record: never a 0-byte file
                os.fsync(handle.fileno())
        if self._mcap_file() is not None and self.flush_interval is not None:
            self._flusher = threading.Thread(target=self._flush_loop, daemon=True,
                                             name=f'flush {self.path.name}')
            self._flusher.start()
        return self

    def _mcap_file(self) -> Any:
        """Return the open file object of rosbags' MCAP storage writer (``None`` for sqlite3)."""
        storage = getattr(self._writer, 'storage', None)
        handle = getattr(storage, 'bio', None)
        if handle is None or not hasattr(storage, 'close_chunk') \
                or not hasattr(storage, 'chunk'):
            return None
        return handle

    def _flush_loop(self) -> None:
        assert self.flush_interval is not None
        while not self._stop_flushing.wait(self.flush_interval):
            try:
                self.flush()
            except (OSError, ValueError) as err:  # e.g. disk full: keep recording
                self.flush_error = err

    def flush(self) -> bool:
        """Write what was recorded so far through to the disk (MCAP; no-op for sqlite3).

        Closes the pending chunk if it holds a message, flushes the file object and
        fsyncs the storage file. Called every :attr:`flush_interval` s by the
        writer's own thread.

        Returns
        -------
        bool
            True when a chunk was closed.
        """
        with self._lock:
            handle = self._mcap_file()
            if handle is None:
                return False
            storage = self._writer.storage  # type: ignore[union-attr]
            closed = bool(storage.chunk.msgs)
            if closed:
                storage.close_chunk()
                self.flushes += 1
            handle.flush()
            fileno = handle.fileno()
        with self._sync_lock:  # messages keep being written meanwhile
            if self._writer is not None:
                os.fsync(fileno)
        return closed

    def set_custom_data(self, key: str, value: str) -> None:
        """Set an entry of ``metadata.yaml``'s ``custom_data`` (written on close)."""
        if not isinstance(key, str) or not key or not isinstance(value, str):
            raise BagError(f'custom_data: key and value must be strings, got {key!r}: '
                           f'{value!r}')
        with self._lock:
            if self._writer is None:
                raise BagError(f'bag {self.path} is not open')
            self._writer.set_custom_data(key, value)

    @property
    def is_open(self) -> bool:
        """True between :meth:`open` and :meth:`close`."""
        return self._writer is not None

    def close(self) -> Dict[str, int]:
        """Finish the storage file and write ``metadata.yaml`` (idempotent).

        Returns
        -------
        dict
            Messages written per topic.
        """
        self._stop_flushing.set()
        flusher, self._flusher = self._flusher, None
        if flusher is not None and flusher is not threading.current_thread():
            flusher.join()
        with self._sync_lock, self._lock:
            writer, self._writer = self._writer, None
            self._closed = True
            if writer is not None:
                try:
                    writer.close()
                except BaseException:
                    writer.abort()
                    raise
            return dict(self._counts)

    def __enter__(self) -> 'BagWriter':
        """Open the bag (:meth:`open`) for a ``with`` block."""
        return self.open()

    def __exit__(self, *exc: object) -> None:
        """Close the bag (:meth:`close`)."""
        self.close()

    # -- content ---------------------------------------------------------------------------
    @property
    def counts(self) -> Dict[str, int]:
        """Messages written so far per topic (topics without messages included)."""
        with self._lock:
            return dict(self._counts)

    @property
    def topics(self) -> Dict[str, str]:
        """``{topic: message type}`` of the connections added so far."""
        with self._lock:
            return {t: c.msgtype for t, c in self._connections.items()}

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = (),
                  definition: Optional[str] = None) -> None:
        """Add a topic (a connection); adding the same topic and type again is a no-op.

        Parameters
        ----------
        topic:
            Fully qualified topic name (``/range``, ``/ns/execute/_action/feedback``).
        msgtype:
            ``pkg/msg/Name`` (or an implicit action type such as
            ``og_interfaces_msgs/action/Execute_FeedbackMessage``).
        offered_qos:
            QoS profiles offered by the topic's publishers (see :func:`qos_profile`).
        definition:
            The full definition to embed (``ros2msg``, as in another bag); default: from
            the :class:`InterfaceLibrary`. The type must be in the typestore then (the
            RIHS01 hash is computed from it).

        Raises
        ------
        BagError
            When the bag is not open, the name is not absolute, the topic was added with
            another type, or the type's definition cannot be found (``kind='type'``).
        """
        if not isinstance(topic, str) or not topic.startswith('/'):
            raise BagError(f'topic must be a fully qualified name (/...), got {topic!r}')
        if not isinstance(msgtype, str) or not TYPE_NAME.match(msgtype):
            raise BagError(f'{topic}: message type must be pkg/msg/Name, got {msgtype!r}',
                           kind='type')
        qos = list(offered_qos)
        if not all(isinstance(q, Qos) for q in qos):
            raise BagError(f'{topic}: offered_qos must be rosbags Qos profiles (qos_profile())')
        with self._lock:
            if self._writer is None:
                raise BagError(f'bag {self.path} is not open')
            known = self._connections.get(topic)
            if known is not None:
                if known.msgtype != msgtype:
                    raise BagError(f'{topic} is recorded as {known.msgtype}; cannot add it '
                                   f'again as {msgtype}')
                return
            if msgtype not in self.typestore.fielddefs:
                if definition is not None:
                    raise BagError(f'{topic}: {msgtype} is not in the typestore', kind='type')
                self.library.register(self.typestore, msgtype)
            if definition is None:
                definition = self._definition(topic, msgtype)
            connection = self._writer.add_connection(
                topic, msgtype, msgdef=definition, rihs01=self.typestore.hash_rihs01(msgtype),
                serialization_format='cdr', offered_qos_profiles=qos)
            self._connections[topic] = connection
            self._counts[topic] = 0

    def _definition(self, topic: str, msgtype: str) -> str:
        try:
            return self.library.definition(msgtype)
        except BagError:  # in the typestore only: rosbags regenerates the text
            try:
                return self.typestore.generate_msgdef(msgtype, ros_version=2)[0]
            except (TypesysError, AssertionError, KeyError) as err:
                raise BagError(f'{topic}: no definition of {msgtype} to embed: {err}',
                               kind='type') from None

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Write one CDR-serialized message of an added topic.

        Parameters
        ----------
        topic:
            A topic given to :meth:`add_topic`.
        timestamp_ns:
            Receive time [ns since the epoch] (rosbag2's message timestamp).
        data:
            The CDR bytes (as from an rclpy ``raw=True`` subscription or
            ``rclpy.serialization.serialize_message``).

        Raises
        ------
        BagError
            For a closed bag, an unknown topic, a negative or non-integer time or data that
            is not bytes-like — nothing is written then.
        """
        if isinstance(timestamp_ns, bool) or not isinstance(timestamp_ns, (int, np.integer)) \
                or timestamp_ns < 0:
            raise BagError(f'{topic}: timestamp must be a non-negative int [ns], '
                           f'got {timestamp_ns!r}')
        if not isinstance(data, (bytes, bytearray, memoryview)) or len(data) < 4:
            raise BagError(f'{topic}: data must be CDR bytes (>= 4 bytes), got '
                           f'{type(data).__name__}')
        with self._lock:
            if self._writer is None:
                raise BagError(f'bag {self.path} is not open (closed: {self._closed})')
            connection = self._connections.get(topic)
            if connection is None:
                raise BagError(f'{topic} was not added to bag {self.path} (add_topic first)')
            self._writer.write(connection, int(timestamp_ns), bytes(data))
            self._counts[topic] += 1
