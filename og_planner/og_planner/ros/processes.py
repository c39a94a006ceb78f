"""Start and stop the installed ROS 2 executables as separate processes.

This is what ``ros2 run <pkg> <exe>`` does — look the executable up at
``<prefix>/lib/<pkg>/<exe>`` on ``AMENT_PREFIX_PATH`` and run it — done without the
``ros2`` CLI, for the run command and the cross-process tests. Every process gets
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and an explicit ``ROS_DOMAIN_ID``, runs in
its own process group and is stopped by PID (SIGINT, then SIGTERM, then SIGKILL, each
with a bounded wait). :func:`allocate_domain_id` hands out domain ids that no other
process of this project on the machine holds, so parallel runs never see each other.

No orphans: every started process is registered and stopped by :func:`stop_registered`
(run at interpreter exit, and by the test session's finalizer); on Linux each child also
gets ``PR_SET_PDEATHSIG`` = SIGTERM, so it is signalled even when its parent is killed
(SIGKILL, ``os._exit`` after a pytest-timeout in thread mode) before it could stop it.
:class:`StopSignal` turns SIGINT/SIGTERM into a flag for the nodes' clean shutdown.

No rclpy import here.
"""
from __future__ import annotations

import atexit
import ctypes
import ctypes.util
import errno
import fcntl
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Iterable, List, Mapping, Optional, Sequence

#: Domain ids handed out by :func:`allocate_domain_id` (Fast DDS ports stay < 65535
#: for ids up to 101 with the default participant range; 0 is left to users).
DOMAIN_RANGE = range(11, 101)
_LOCK_DIR = Path(tempfile.gettempdir()) / 'og_planner_ros_domains'


#: Processes started by :func:`start_node` and not yet stopped (see :func:`stop_registered`).
_REGISTRY: 'set[NodeProcess]' = set()
_REGISTRY_LOCK = threading.Lock()
_PR_SET_PDEATHSIG = 1


class ExecutableNotFoundError(FileNotFoundError):
    """Raised when ``<prefix>/lib/<pkg>/<exe>`` is on no ament prefix."""


def find_executable(package: str, executable: str,
                    prefixes: Optional[Iterable[str]] = None) -> Path:
    """Return the path ``ros2 run package executable`` would start.

    Parameters
    ----------
    package, executable:
        Package and executable name.
    prefixes:
        Install prefixes to search; default: ``AMENT_PREFIX_PATH``.

    Raises
    ------
    ExecutableNotFoundError
        If no prefix has an executable file ``lib/<package>/<executable>``.
    """
    if prefixes is None:
        prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    searched = []
    for prefix in prefixes:
        candidate = Path(prefix) / 'lib' / package / executable
        searched.append(str(candidate))
        if candidate.is_file() and os.access(candidate, os.X_OK):
            return candidate
    raise ExecutableNotFoundError(
        f'no executable {executable!r} of package {package!r} on AMENT_PREFIX_PATH '
        f'(searched {searched or "nothing: AMENT_PREFIX_PATH is empty"}); '
        'build the workspace and source ros2_ws/install/setup.bash')


class DomainLease:
    """A ``ROS_DOMAIN_ID`` held through an exclusive lock file until :meth:`release`."""

    def __init__(self, domain_id: int, handle: IO[str]) -> None:
        self.domain_id = domain_id
        self._handle: Optional[IO[str]] = handle

    def release(self) -> None:
        """Give the domain id back (idempotent)."""
        if self._handle is not None:
            try:
                fcntl.flock(self._handle, fcntl.LOCK_UN)
            finally:
                self._handle.close()
                self._handle = None

    def __enter__(self) -> 'DomainLease':
        """Hold the lease for a ``with`` block."""
        return self

    def __exit__(self, *exc: object) -> None:
        """Release the lease (see :meth:`release`)."""
        self.release()


def processes_on_domain(domain_id: int) -> List[int]:
    """PIDs of the other processes started with ``ROS_DOMAIN_ID=domain_id`` (Linux ``/proc``).

    A ROS process of an earlier run that outlived its lease (an orphan of a killed test
    session, or one started by hand with that id) still takes part in the domain; its
    latched topics would reach the next holder of the id. Reads each process's initial
    environment; processes of other users (unreadable) are not seen. Empty where
    ``/proc`` does not exist.
    """
    needle = f'ROS_DOMAIN_ID={int(domain_id)}'.encode()
    found: List[int] = []
    me = os.getpid()
    try:
        entries = os.listdir('/proc')
    except OSError:
        return found
    for entry in entries:
        if not entry.isdigit() or int(entry) == me:
            continue
        try:
            with open(f'/proc/{entry}/environ', 'rb') as handle:
                variables = handle.read().split(b'\0')
        except OSError:  # gone meanwhile, or not ours
            continue
        if needle in variables:
            found.append(int(entry))
    return found


def allocate_domain_id(rng: Optional[random.Random] = None,
                       candidates: Optional[Iterable[int]] = None) -> DomainLease:
    """Lease a ``ROS_DOMAIN_ID`` that no other lease and no live process on this machine holds.

    The lease is an ``flock`` on a file per id, so it is given back even when the
    holder dies. An id is also skipped while any other process was started with it
    (:func:`processes_on_domain`): an orphan from an earlier run, or a process started
    by hand, never shares a domain with the new holder.

    Parameters
    ----------
    rng : random.Random, optional
        Shuffles the ids (default: a fresh generator).
    candidates : iterable of int, optional
        The ids to try (default :data:`DOMAIN_RANGE`), in random order.

    Raises
    ------
    RuntimeError
        When every candidate id is leased or in use.

    Notes
    -----
    Not ROS's ``domain_coordinator`` (installed here with ament_cmake_ros): it leases an id
    by binding TCP port 32768 + id, which only other ``domain_coordinator`` users see — a
    node still running with that id (an orphan, a ``make demo`` started by hand) is not
    seen, which is what :func:`processes_on_domain` is for; and its context manager catches
    ``OSError`` around its ``yield``, so an ``OSError`` raised in the caller's block turns
    into "generator didn't stop after throw()".
    """
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(DOMAIN_RANGE if candidates is None else candidates)
    (rng or random.Random()).shuffle(ids)
    for domain_id in ids:
        handle = open(_LOCK_DIR / f'{domain_id}.lock', 'a+')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            handle.close()
            if err.errno in (errno.EAGAIN, errno.EACCES):
                continue
            raise
        if processes_on_domain(domain_id):
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
            continue
        return DomainLease(domain_id, handle)
    raise RuntimeError(f'every ROS_DOMAIN_ID in {ids} is leased or used by a live process on '
                       'this machine')


def ros_environment(domain_id: int, base: Optional[Mapping[str, str]] = None,
                    **extra: str) -> dict:
    """Environment for a ROS process: discovery on localhost only, the given domain."""
    env = dict(os.environ if base is None else base)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['ROS_DOMAIN_ID'] = str(int(domain_id))
    env.pop('ROS_LOCALHOST_ONLY', None)
    env.setdefault('PYTHONUNBUFFERED', '1')
    env.update(extra)
    return env


@dataclass
class NodeProcess:
    """A started executable; :meth:`stop` ends it and its process group."""

    name: str
    popen: subprocess.Popen
    log_path: Optional[Path] = None
    _log: Optional[IO[bytes]] = field(default=None, repr=False)

    def __hash__(self) -> int:
        """Hash by identity (a process is registered in a set)."""
        return id(self)

    def __eq__(self, other: object) -> bool:
        """Compare by identity: two objects are never the same process."""
        return self is other

    @property
    def pid(self) -> int:
        """The process id (also the id of its process group)."""
        return self.popen.pid

    def running(self) -> bool:
        """Tell whether the process has not exited yet."""
        return self.popen.poll() is None

    def output(self) -> str:
        """Everything the process wrote so far (when started with a log file)."""
        if self.log_path is None or not self.log_path.exists():
            return ''
        return self.log_path.read_text(errors='replace')

    def stop(self, timeout: float = 5.0) -> int:
        """Stop the process group: SIGINT, then SIGTERM, then SIGKILL; return the code."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.popen.poll() is not None:
                break
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                continue
        if self.popen.poll() is None:  # pragma: no cover - SIGKILL cannot be ignored
            self.popen.wait(timeout=timeout)
        if self._log is not None:
            self._log.close()
            self._log = None
        with _REGISTRY_LOCK:
            _REGISTRY.discard(self)
        return self.popen.returncode


def start_node(package: str, executable: str, domain_id: int,
               arguments: Sequence[str] = (), log_path: Optional[Path] = None,
               env: Optional[Mapping[str, str]] = None, name: Optional[str] = None) -> NodeProcess:
    """Start ``<prefix>/lib/<package>/<executable> [arguments]`` in its own process group.

    Output goes to ``log_path`` (stdout and stderr together) or is inherited.
    """
    path = find_executable(package, executable)
    log = open(log_path, 'wb') if log_path is not None else None
    popen = subprocess.Popen(
        [str(path), *arguments], env=ros_environment(domain_id, env),
        stdout=log if log else None, stderr=subprocess.STDOUT if log else None,
        stdin=subprocess.DEVNULL, start_new_session=True,
        preexec_fn=_die_with_parent(os.getpid()) if sys.platform.startswith('linux') else None)
    proc = NodeProcess(name or executable, popen, Path(log_path) if log_path else None, log)
    with _REGISTRY_LOCK:
        _REGISTRY.add(proc)
    return proc


def _die_with_parent(parent_pid: int):
    """Return a ``preexec_fn``: SIGTERM this child when the thread that started it ends.

    Linux ``prctl(PR_SET_PDEATHSIG)``; if the parent already died before the call, the
    child exits at once.
    """
    libc_name = ctypes.util.find_library('c') or 'libc.so.6'
    libc = ctypes.CDLL(libc_name, use_errno=True)

    def preexec() -> None:
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
        if os.getppid() != parent_pid:
            os._exit(1)
    return preexec


def registered() -> list:
    """Return the started processes not stopped yet (running or not)."""
    with _REGISTRY_LOCK:
        return list(_REGISTRY)


def stop_registered(timeout: float = 5.0) -> list:
    """Stop every process :func:`start_node` started and nobody stopped; their names."""
    procs = registered()
    stop_all(procs, timeout=timeout)
    return [p.name for p in procs]


atexit.register(stop_registered)


class StopSignal:
    """SIGINT and SIGTERM set a flag instead of raising, while the context is open.

    A node's main loop spins until :meth:`is_set`, then stops cleanly (no traceback, exit
    code 0). With ``restore`` the previous handlers are put back on exit; without (the
    nodes' default), a late signal during the exit is only recorded. Main thread only.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)
    #: Set by a signal caught by :meth:`catch_early` (before any StopSignal was entered).
    _early = threading.Event()

    @classmethod
    def catch_early(cls) -> None:
        """Record SIGINT / SIGTERM from now on, until a StopSignal is entered.

        For a node executable's start-up (:mod:`og_planner.ros.entry`): a signal during the
        imports only sets a flag (no ``KeyboardInterrupt`` traceback); the next
        :meth:`__enter__` takes the flag over, so a signal between the imports and the
        node's own handler is not lost. Main thread only.
        """
        def record(signum, frame) -> None:
            cls._early.set()
        for sig in cls.SIGNALS:
            signal.signal(sig, record)

    @classmethod
    def caught_early(cls) -> bool:
        """Whether a signal arrived since :meth:`catch_early`."""
        return cls._early.is_set()

    def __init__(self, restore: bool = False) -> None:
        self._restore = restore
        self._event = threading.Event()
        self._previous: dict = {}
        self.signum: Optional[int] = None

    def _handle(self, signum, frame) -> None:
        self.signum = signum
        self._event.set()

    def is_set(self) -> bool:
        """Whether a stop signal arrived."""
        return self._event.is_set()

    def wait(self, timeout: Optional[float] = None) -> bool:
        """Wait (bounded) for a stop signal."""
        return self._event.wait(timeout)

    def __enter__(self) -> 'StopSignal':
        """Install the handler for :attr:`SIGNALS`, saving the previous handlers."""
        for sig in self.SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)
        if StopSignal._early.is_set():  # a signal during the start-up (catch_early)
            self._event.set()
        return self

    def __exit__(self, *exc: object) -> None:
        """Put the previous handlers back when made with ``restore=True``."""
        if self._restore:
            for sig, previous in self._previous.items():
                signal.signal(sig, previous)


def stop_all(processes: Iterable[NodeProcess], timeout: float = 5.0) -> None:
    """Stop every process, then raise the first error if stopping one raised.

    All are stopped even if stopping one raises (also an exception such as a test timeout
    arriving meanwhile); the first error is raised afterwards.
    """
    error: Optional[BaseException] = None
    for proc in list(processes):
        try:
            proc.stop(timeout=timeout)
        except BaseException as exc:  # stop the others first, then raise
            if error is None:
                error = exc
    if error is not None:
        raise error


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` runs: it exists and is not a zombie (exited, not yet reaped).

    Linux ``/proc``; a process that is gone (or not readable) counts as not alive.
    """
    try:
        with open(f'/proc/{int(pid)}/stat') as f:
            return f.read().rsplit(')', 1)[1].split()[0] != 'Z'
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


def wait_until(predicate, timeout: float, interval: float = 0.02, what: str = 'condition'):
    """Poll ``predicate()`` until it returns a truthy value or ``timeout`` seconds pass.

    Returns the value; raises ``TimeoutError`` naming ``what`` otherwise.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise TimeoutError(f'timed out after {timeout:.1f} s waiting for {what}')
        time.sleep(interval)
