"""Test-session set-up shared by every test directory.

Runs before any test module imports rclpy: ROS discovery stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``), every session has a ``ROS_DOMAIN_ID``
and ROS logs go under the workspace. Fixtures hand each ROS test its own leased domain id
(:func:`og_planner.ros.processes.allocate_domain_id`), an rclpy context on it, a list of
started processes that is stopped by PID afterwards, whatever the test did, and the
generous waits of the cross-process tests (:data:`GRAPH_TIMEOUTS`).

No orphans: a process a test started is stopped by its fixture's finalizer (pytest-timeout's
default ``signal`` method fails the test with an exception, so finalizers run); whatever
is still registered in :mod:`og_planner.ros.processes` is stopped when the session ends (and
at interpreter exit); and every child has ``PR_SET_PDEATHSIG`` = SIGTERM, which covers the
``thread`` method's ``os._exit`` and a killed pytest.

Tiers (``pytest.ini`` registers them, ``--strict-markers``): every test gets exactly one of
``unit`` (pure Python, no ROS), ``ros`` (rclpy in the test's process) and ``graph`` (starts
executables: a ROS graph across processes), assigned here (:func:`tier_of`) so nobody can
forget one; ``make test-unit`` runs the first. A test may name its tier itself
(``@pytest.mark.graph``) where the rules cannot see it; a ``unit`` or ``ros`` test that starts
an installed executable fails (:func:`_refuse_installed_executables`).
"""
import ast
import importlib.util
import os
import shutil
import sys
from pathlib import Path

import pytest

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_LOCALHOST_ONLY', None)
os.environ.setdefault('ROS_DOMAIN_ID', '42')
_ROOT = Path(__file__).resolve().parent
os.environ.setdefault('ROS_LOG_DIR', str(_ROOT / 'ros2_ws' / 'log' / 'ros'))
# One BLAS thread in the test processes and the nodes they start (before numpy loads; the
# planner's solver workers already run so: og_planner.planner.workers.BLAS_THREAD_VARIABLES).
# The matrices are small: OpenBLAS's threads only spin, and on a loaded 2-core machine they
# made a K = 100 unicycle T-LQG plan take 3.1 CPU s (21 s wall) instead of 0.65 (6 s).
for _blas in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_blas, '1')

# The source packages first, so that plain pytest without the workspace sourced still
# tests the pure core (the ROS tests skip when the workspace is not built).
# Then the shared test helpers (``og_planner/test``: ``action_client``, ``wire``), importable
# from every test directory, whichever files a run selects.
for _pkg in ('og_planner', 'sim_robot', 'og_planner/test'):
    _p = str(_ROOT / _pkg)
    if _p not in sys.path:
        sys.path.insert(0, _p)

# After the sys.path set-up above, which makes og_planner importable.
from og_planner.ros.processes import allocate_domain_id, stop_all, stop_registered  # noqa: E402

#: Waits of the cross-process tests: generous, since the machine may be loaded (the test
#: fails with a message saying what it waited for, never by a fixed sleep). ``timeout``
#: bounds each client wait (services, action server, robot_info, results); ``tracker``
#: is the tracker's section of the parameter file.
GRAPH_TIMEOUTS = {
    'timeout': 60.0,
    'tracker': {'measurement_timeout': 20.0, 'ready_timeout': 60.0},
}


#: The tiers, cheapest first; every collected test carries exactly one.
TIERS = ('unit', 'ros', 'graph')
#: Fixtures that start processes (this file, ``tests/conftest.py``, the graph's waits,
#: ``og_planner/test/test_sweep.py``'s Dask LocalClusters).
GRAPH_FIXTURES = frozenset({'node_processes', 'planner', 'graph_timeouts', 'dask_one_worker',
                            'dask_two_workers'})
#: Fixtures of in-process rclpy.
ROS_FIXTURES = frozenset({'ros_context', 'ros_domain_id'})
#: The directory of the cross-process tests (every test there is ``graph``).
GRAPH_DIR = _ROOT / 'tests'
#: Our own packages: followed when looking for rclpy behind a test module's imports.
_OWN_PACKAGES = ('og_planner', 'sim_robot')
_ROS_PACKAGES_CACHE: dict = {}


def _ros_prefixes() -> tuple:
    """Return the install prefixes of ROS (``AMENT_PREFIX_PATH``), each ending in a separator."""
    return tuple(str(Path(p).resolve()) + os.sep
                 for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p)


def _is_ros_module(name: str) -> bool:
    """Whether the top-level package of ``name`` is ROS (rclpy, messages, rosbag2_py, ...).

    ROS is what has an ament index entry on ``AMENT_PREFIX_PATH`` (the ROS wheels in the
    venv, the workspace's messages), except our own source packages; ``rclpy`` always is.
    """
    top = name.split('.')[0]
    if top in _OWN_PACKAGES or not top:
        return False
    if top not in _ROS_PACKAGES_CACHE:
        _ROS_PACKAGES_CACHE[top] = top == 'rclpy' or any(
            (Path(p) / 'share' / 'ament_index' / 'resource_index' / 'packages' / top).exists()
            for p in _ros_prefixes())
    return _ROS_PACKAGES_CACHE[top]


_IMPORTS: dict = {}


def _imports_of(name: str, origin: 'str | None' = None) -> set:
    """Every module name an ``import`` anywhere in module ``name``'s source names (cached).

    Also imports inside functions, ``from pkg import module`` (as ``pkg.module``) and
    ``pytest.importorskip('...')``. The source is ``origin``, else found without importing
    the module.
    """
    if name not in _IMPORTS:
        if origin is None:
            try:
                spec = importlib.util.find_spec(name)
            except (ImportError, ValueError):
                spec = None
            origin = getattr(spec, 'origin', None)
        try:
            tree = ast.parse(Path(origin).read_bytes()) if origin else None
        except (OSError, SyntaxError, ValueError):
            tree = None
        names = set()
        for node in ast.walk(tree) if tree is not None else ():
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
                names.add(node.module)
                names.update(f'{node.module}.{a.name}' for a in node.names)
            elif (isinstance(node, ast.Call)
                  and getattr(node.func, 'attr', None) == 'importorskip'
                  and node.args and isinstance(node.args[0], ast.Constant)):
                names.add(str(node.args[0].value))
        _IMPORTS[name] = names
    return _IMPORTS[name]


def _uses_ros(name: str, seen: set) -> bool:
    """Whether module ``name`` or any of our modules it imports (transitively) imports ROS."""
    if name in seen:
        return False
    seen.add(name)
    for imported in _imports_of(name):
        if _is_ros_module(imported):
            return True
        if imported.split('.')[0] in _OWN_PACKAGES and _uses_ros(imported, seen):
            return True
    return False


_MODULE_USES_ROS: dict = {}


def tier_of(item) -> str:
    """Return the tier of a collected test: its own mark, else by directory, fixtures, imports.

    ``graph``: the test is under ``tests/`` or uses a fixture that starts processes
    (:data:`GRAPH_FIXTURES`). ``ros``: it uses an rclpy fixture (:data:`ROS_FIXTURES`) or its
    module imports ROS, directly or through our modules (anywhere in their source, so an
    import inside a function counts). ``unit``: the rest.
    """
    own = [m.name for m in item.iter_markers() if m.name in TIERS]
    if own:
        return own[0]
    fixtures = set(getattr(item, 'fixturenames', ()))
    if Path(item.path).resolve().is_relative_to(GRAPH_DIR) or fixtures & GRAPH_FIXTURES:
        return 'graph'
    if fixtures & ROS_FIXTURES:
        return 'ros'
    module = getattr(item, 'module', None)
    if module is not None:
        if module.__name__ not in _MODULE_USES_ROS:
            _imports_of(module.__name__, getattr(module, '__file__', None))
            _MODULE_USES_ROS[module.__name__] = _uses_ros(module.__name__, set())
        if _MODULE_USES_ROS[module.__name__]:
            return 'ros'
    return 'unit'


def pytest_collection_modifyitems(config, items):
    """Give every test its tier marker (:func:`tier_of`)."""
    for item in items:
        if not any(m.name in TIERS for m in item.iter_markers()):
            item.add_marker(getattr(pytest.mark, tier_of(item)))


def _installed_executable(args) -> 'str | None':
    """Return the installed executable (under an ``AMENT_PREFIX_PATH`` prefix) ``args`` start."""
    if isinstance(args, (str, bytes, os.PathLike)):
        args = [args]
    try:
        first = os.fsdecode(list(args)[0])
    except (IndexError, TypeError):
        return None
    path = first if os.sep in first else (shutil.which(first) or first)
    path = str(Path(path).resolve())
    venv_bin = str(Path(sys.prefix).resolve() / 'bin') + os.sep
    if path.startswith(venv_bin) or path == str(Path(sys.executable).resolve()):
        return None  # python, ruff: the venv's own tools, not a ROS executable
    return path if any(path.startswith(p) for p in _ros_prefixes()) else None


_CURRENT_TIER = {'tier': None, 'nodeid': None}


def _refuse_installed_executables(event, args):
    """Audit hook: a ``unit`` or ``ros`` test may not start an installed ROS executable."""
    if event != 'subprocess.Popen' or _CURRENT_TIER['tier'] not in ('unit', 'ros'):
        return
    exe = _installed_executable(args[1] if len(args) > 1 and args[1] is not None else args[0])
    if exe is not None:
        raise RuntimeError(
            f'{_CURRENT_TIER["nodeid"]} is a {_CURRENT_TIER["tier"]!r} test but starts the '
            f'installed executable {exe}: use the node_processes fixture or mark it '
            '@pytest.mark.graph')


sys.addaudithook(_refuse_installed_executables)


@pytest.hookimpl(wrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Run the test (set-up, call, teardown) with its tier known to the audit hook."""
    _CURRENT_TIER.update(tier=tier_of(item), nodeid=item.nodeid)
    try:
        return (yield)
    finally:
        _CURRENT_TIER.update(tier=None, nodeid=None)


def pytest_sessionfinish(session, exitstatus):
    """Stop any process a test started and nothing stopped (by PID, its process group)."""
    left = stop_registered()
    if left:
        print(f'\nconftest: stopped processes left running by tests: {left}', file=sys.stderr)


@pytest.fixture
def no_figures(monkeypatch):
    """Write each report figure as an empty file instead of drawing it.

    For the og-report / og-report-all tests of numbers, notes and files: drawing is most of
    a report's time (each figure drawn twice, for its tight bounding box and into the PNG).
    The figure tests, ``test_og_report_rebuilds_the_numbers_from_a_bag`` and the README's
    og-report / og-report-all commands (``tests/test_readme_commands.py``) draw them.
    """
    from matplotlib.figure import Figure

    monkeypatch.setattr(Figure, 'savefig', lambda self, path, **kw: Path(path).touch())


@pytest.fixture(scope='session')
def graph_timeouts():
    """:data:`GRAPH_TIMEOUTS` (a copy) for ``DemoGraph`` and the tracker's parameters."""
    return {'timeout': GRAPH_TIMEOUTS['timeout'], 'tracker': dict(GRAPH_TIMEOUTS['tracker'])}


@pytest.fixture
def ros_domain_id():
    """Lease a ``ROS_DOMAIN_ID`` no other test or run on this machine holds, for one test."""
    with allocate_domain_id() as lease:
        yield lease.domain_id


@pytest.fixture
def ros_context(ros_domain_id):
    """Provide an initialized rclpy context on the test's own domain; shut down afterwards."""
    rclpy = pytest.importorskip('rclpy')
    context = rclpy.context.Context()
    rclpy.init(context=context, domain_id=ros_domain_id)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture
def node_processes():
    """Collect the processes the test starts (append NodeProcess objects); stop all afterwards."""
    procs = []
    try:
        yield procs
    finally:
        stop_all(procs)
