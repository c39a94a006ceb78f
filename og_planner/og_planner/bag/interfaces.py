"""Interface definitions from the ament index: ``.msg`` / ``.action`` files and typestores.

:class:`InterfaceLibrary` finds the ``.msg`` and ``.action`` files of any package on the
ament index (``AMENT_PREFIX_PATH``; the source tree as a fallback for
``og_interfaces_msgs``), derives the implicit types of actions (``Execute_Goal``,
``Execute_Result``, ``Execute_Feedback``, ``Execute_FeedbackMessage``) and builds each
type's full definition the way rosbag2 does — the original text with its comments, then
every dependency after a ``MSG:`` separator line. :func:`project_typestore` is rosbags'
Jazzy typestore with our types registered; :data:`PROJECT_TOPICS` the topics of the
project graph with their types.
"""
from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Dict, Iterable, List, Mapping, Optional, Tuple

from rosbags.typesys import Stores, TypesysError, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from og_planner.bag.errors import BagError

__all__ = ['InterfaceLibrary', 'PROJECT_PACKAGE', 'PROJECT_TOPICS', 'TYPE_NAME',
           'project_typestore']

#: The package whose interfaces every bag of this project carries.
PROJECT_PACKAGE = 'og_interfaces_msgs'

#: Every topic of the project graph (docs/ARCHITECTURE.md), relative as the nodes use them,
#: with its message type in the ``pkg/msg/Name`` form rosbag2 stores.
PROJECT_TOPICS: Mapping[str, str] = {
    'planned_trajectory': 'og_interfaces_msgs/msg/BeliefTrajectory',
    'planned_path': 'nav_msgs/msg/Path',
    'plan_markers': 'visualization_msgs/msg/MarkerArray',
    'cmd': 'og_interfaces_msgs/msg/ControlCommand',
    'range': 'og_interfaces_msgs/msg/RangeMeasurement',
    'ground_truth': 'geometry_msgs/msg/PoseStamped',
    'ground_truth_state': 'og_interfaces_msgs/msg/BeliefState',
    'robot_info': 'og_interfaces_msgs/msg/RobotInfo',
    'estimate': 'geometry_msgs/msg/PoseWithCovarianceStamped',
    'executed_belief': 'og_interfaces_msgs/msg/BeliefState',
    'execute/_action/feedback': 'og_interfaces_msgs/action/Execute_FeedbackMessage',
    'execute/_action/status': 'action_msgs/msg/GoalStatusArray',
    # The tracker's execution events (started, replanned, ..., final): og-report matches
    # executions to plans by them.
    'execution_events': 'og_interfaces_msgs/msg/ExecutionEvent',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
    # og-demo's run settings (scenario, seeds, solver statistics) as JSON: og-report reads it.
    'run_info': 'std_msgs/msg/String',
}

_BASE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
_SEPARATOR = '=' * 80
_TYPE_TOKEN = re.compile(r'^(\s*)([A-Za-z][A-Za-z0-9_]*(?:/[A-Za-z][A-Za-z0-9_]*){0,2})(\S*)(.*)$')
#: A message type name as rosbag2 stores it: ``pkg/msg/Name`` or ``pkg/action/Name``.
TYPE_NAME = re.compile(r'^[a-z][a-z0-9_]*/(msg|action)/[A-Za-z][A-Za-z0-9_]*$')


def _ament_prefixes() -> List[Path]:
    return [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]


def _source_tree_share(package: str) -> Optional[Path]:
    """``<repo>/<package>`` when this module runs from the source tree (symlink install)."""
    candidate = Path(__file__).resolve().parents[3] / package
    package_xml = candidate / 'package.xml'
    if package_xml.is_file() and f'<name>{package}</name>' in package_xml.read_text():
        return candidate
    return None


def _display_name(msgtype: str) -> str:
    """Return the name rosbag2 writes after ``MSG:``: ``pkg/Name`` for messages, else in full."""
    pkg, kind, name = msgtype.split('/')
    return f'{pkg}/{name}' if kind == 'msg' else msgtype


class InterfaceLibrary:
    """The interface files of installed packages and the definitions rosbag2 stores.

    Parameters
    ----------
    prefixes:
        Install prefixes to search (``<prefix>/share/<pkg>``, registered in
        ``<prefix>/share/ament_index/resource_index/packages``); default:
        ``AMENT_PREFIX_PATH``.
    share_dirs:
        Extra ``{package: directory}`` entries that take precedence (a directory holding
        ``msg/`` and ``action/``).

    Notes
    -----
    Types are named ``pkg/msg/Name`` or ``pkg/action/Name_Suffix``. The implicit types
    of an action ``A`` are derived from ``A.action`` as rosidl does: ``A_Goal``,
    ``A_Result``, ``A_Feedback`` (its three sections) and ``A_FeedbackMessage``
    (``unique_identifier_msgs/UUID goal_id`` + ``A_Feedback feedback``, the type of
    ``<action>/_action/feedback``). Relative type names inside those sections are
    qualified with the package (their context is ``pkg/msg``, not ``pkg/action``).
    Service types are not supported (rosbags' ``.msg`` parser has no ``srv`` names, and
    services are not topics).
    """

    def __init__(self, prefixes: Optional[Iterable[os.PathLike]] = None,
                 share_dirs: Optional[Mapping[str, os.PathLike]] = None) -> None:
        self._prefixes = [Path(p) for p in prefixes] if prefixes is not None else None
        self._share_dirs = {k: Path(v) for k, v in (share_dirs or {}).items()}
        self._texts: Dict[str, Tuple[str, List[str]]] = {}

    # -- locating files -----------------------------------------------------------------
    def share_dir(self, package: str) -> Path:
        """Return the directory holding ``package``'s ``msg/`` and ``action/`` folders.

        Raises
        ------
        BagError
            (kind ``'type'``) when the package is on no prefix.
        """
        if package in self._share_dirs:
            return self._share_dirs[package]
        prefixes = self._prefixes if self._prefixes is not None else _ament_prefixes()
        for prefix in prefixes:
            marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / package
            if marker.exists() and (prefix / 'share' / package).is_dir():
                self._share_dirs[package] = prefix / 'share' / package
                return self._share_dirs[package]
        source = _source_tree_share(package)
        if source is not None:
            self._share_dirs[package] = source
            return source
        raise BagError(
            f'interface package {package!r} not found on AMENT_PREFIX_PATH '
            f'({os.pathsep.join(map(str, prefixes)) or "empty"}); source the workspace',
            kind='type')

    def interfaces(self, package: str) -> List[str]:
        """Every message type of ``package``, the implicit action types included.

        Services are left out: they are never recorded as topics.
        """
        share = self.share_dir(package)
        names: List[str] = []
        for path in sorted(share.glob('msg/*.msg')):
            names.append(f'{package}/msg/{path.stem}')
        for path in sorted(share.glob('action/*.action')):
            names += [f'{package}/action/{path.stem}_{s}'
                      for s in ('Goal', 'Result', 'Feedback', 'FeedbackMessage')]
        return names

    # -- texts ----------------------------------------------------------------------------
    def text(self, msgtype: str) -> str:
        """Return the ``.msg`` text of one type (comments kept), as rosbag2 embeds it."""
        return self._spec(msgtype)[0]

    def dependencies(self, msgtype: str) -> List[str]:
        """Return the types ``msgtype``'s fields refer to directly, in order of appearance."""
        return list(self._spec(msgtype)[1])

    def definition(self, msgtype: str) -> str:
        """Return the full definition rosbag2 stores for a topic of type ``msgtype``.

        The type's own text, then for every (transitive) dependency, once, a line of 80
        ``=``, ``MSG: pkg/Name`` and that type's text — the ``ros2msg`` schema encoding of
        MCAP and rosbag2's ``LocalMessageDefinitionSource`` (which, like this, visits each
        type's dependencies depth first in sorted order). Action types keep their
        ``pkg/action/Name`` names, which rosbags needs to verify the RIHS01 hash
        (rosbag2 on Jazzy leaves such definitions empty).
        """
        seen: set = set()

        def expand(name: str) -> str:
            out = self.text(name)
            for dep in sorted(self.dependencies(name), key=_display_name):
                if dep not in seen:
                    seen.add(dep)
                    out += f'\n{_SEPARATOR}\nMSG: {_display_name(dep)}\n' + expand(dep)
            return out

        return expand(msgtype)

    def _spec(self, msgtype: str) -> Tuple[str, List[str]]:
        if msgtype not in self._texts:
            if not TYPE_NAME.match(msgtype):
                raise BagError(f'message type {msgtype!r} is not of the form pkg/msg/Name',
                               kind='type')
            package, kind, name = msgtype.split('/')
            raw, qualify = self._raw_text(package, kind, name)
            self._texts[msgtype] = _parse_text(raw, package, qualify)
        return self._texts[msgtype]

    def _raw_text(self, package: str, kind: str, name: str) -> Tuple[str, bool]:
        share = self.share_dir(package)
        if kind == 'msg':
            return self._read(share / 'msg' / f'{name}.msg'), False
        base, _, suffix = name.partition('_')
        if kind == 'action':
            sections = ('Goal', 'Result', 'Feedback')
            if suffix == 'FeedbackMessage':
                return (f'unique_identifier_msgs/UUID goal_id\n'
                        f'{package}/action/{base}_Feedback feedback\n'), True
            if suffix in sections:
                parts = _sections(self._read(share / 'action' / f'{base}.action'), 3)
                return parts[sections.index(suffix)], True
        raise BagError(f'message type {package}/{kind}/{name} has no definition this library '
                       'can derive (known: msg and action Goal/Result/Feedback/'
                       'FeedbackMessage)', kind='type')

    @staticmethod
    def _read(path: Path) -> str:
        try:
            return path.read_text(encoding='utf-8')
        except OSError as err:
            raise BagError(f'no interface file {path}: {err.strerror}', kind='type',
                           path=path) from None

    # -- typestore ------------------------------------------------------------------------
    def register(self, typestore: Typestore, msgtype: str) -> None:
        """Register ``msgtype`` and its dependencies in ``typestore`` unless present.

        Raises
        ------
        BagError
            (kind ``'type'``) when a definition is missing or does not parse.
        """
        if msgtype in typestore.fielddefs:
            return
        try:
            types = get_types_from_msg(self.definition(msgtype), msgtype)
        except TypesysError as err:
            raise BagError(f'cannot parse the definition of {msgtype}: {err}',
                           kind='type') from None
        typestore.register({k: v for k, v in types.items() if k not in typestore.fielddefs})


def _sections(text: str, count: int) -> List[str]:
    parts = re.split(r'^---[ \t]*$\n?', text, flags=re.MULTILINE)
    if len(parts) != count:
        raise BagError(f'expected {count} sections separated by "---", found {len(parts)}',
                       kind='type')
    return parts


def _resolve(type_name: str, package: str) -> Optional[str]:
    """``pkg/msg/Name`` of a field type token (``None`` for built-in types)."""
    if type_name in _BASE_TYPES:
        return None
    parts = type_name.split('/')
    if len(parts) == 1:
        if type_name == 'Header':  # the ROS 1 style implicit std_msgs/Header
            return 'std_msgs/msg/Header'
        return f'{package}/msg/{type_name}'
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return type_name


def _parse_text(text: str, package: str, qualify: bool) -> Tuple[str, List[str]]:
    """Dependencies of a ``.msg`` text; with ``qualify`` relative names get the package."""
    deps: List[str] = []
    lines = []
    for line in text.splitlines():
        match = _TYPE_TOKEN.match(line)
        if match is None or not match.group(4)[:1].isspace():
            lines.append(line)
            continue
        indent, type_name, suffix, rest = match.groups()
        resolved = _resolve(type_name, package)
        if resolved is not None:
            if resolved not in deps:
                deps.append(resolved)
            if qualify and '/' not in type_name:
                line = f'{indent}{_display_name(resolved)}{suffix}{rest}'
        lines.append(line)
    out = '\n'.join(lines)
    if text.endswith('\n'):
        out += '\n'
    return out, deps


def project_typestore(library: Optional[InterfaceLibrary] = None) -> Typestore:
    """Return rosbags' Jazzy typestore with every type of :data:`PROJECT_PACKAGE` registered.

    Parameters
    ----------
    library:
        Where to find the interface files; default: a new :class:`InterfaceLibrary`.
    """
    library = library or InterfaceLibrary()
    store = get_typestore(Stores.ROS2_JAZZY)
    for msgtype in library.interfaces(PROJECT_PACKAGE):
        library.register(store, msgtype)
    return store
