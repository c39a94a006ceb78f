"""The package's import graph, built from the source with ``ast`` (issue 20).

* The planning core is in layers, each a subpackage of :mod:`og_planner.core`, and a module
  imports only from its own layer or the layers below it (:data:`CORE_LAYERS`); the core
  imports nothing from outside it but the standard library and its numeric peers.
* No import circle among the package's modules (module-level and function-level imports).
* No re-exports: every ``from og_planner.X import name`` names the module that defines
  ``name`` (or a submodule of a package), and every name in a module's ``__all__`` is
  defined in that module.
* ``sim_robot`` (the true system) depends on the core and the shared ROS layer only.
"""
from __future__ import annotations

import ast
import functools
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / 'og_planner' / 'og_planner'

#: The core's layers, lowest first.
CORE_LAYERS = ('models', 'estimation', 'planning', 'execution', 'evaluation')

#: What each node-side package may import from og_planner (besides itself and the core).
NODE_SIDE = {
    'ros': set(),
    'bag': {'cli_errors'},
    'planner': {'ros'},
    'tracker': {'ros'},
    'recorder': {'ros', 'bag'},
    'report': {'ros', 'bag', 'cli_errors', 'plan_cli'},
    'demo': {'ros', 'bag', 'report'},
    'sweep': {'report', 'cli_errors'},
    'plan_cli': {'cli_errors'},
    'scenarios_cli': {'cli_errors'},
    'cli_errors': set(),
}


def _module_name(path: Path, top: Path, package: str) -> str:
    rel = path.relative_to(top).with_suffix('')
    parts = [package, *rel.parts]
    if parts[-1] == '__init__':
        parts = parts[:-1]
    return '.'.join(parts)


def _sources(top: Path, package: str):
    return {_module_name(p, top, package): p for p in sorted(top.rglob('*.py'))}


MODULES = _sources(PACKAGE, 'og_planner')
SIM_ROBOT = _sources(ROOT / 'sim_robot' / 'sim_robot', 'sim_robot')
#: The tests, benchmarks and the top-level conftest (pseudo module names).
OTHERS = {f'_{p.stem}': p for p in
          [p for d in ('tests', 'bench', 'og_planner/test', 'sim_robot/test')
           for p in sorted((ROOT / d).glob('*.py'))] + [ROOT / 'conftest.py']}


def _absolute(module: str, is_package: bool, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ''
    parts = module.split('.') if is_package else module.split('.')[:-1]
    parts = parts[:len(parts) - (node.level - 1)]
    return '.'.join(parts + ([node.module] if node.module else []))


def _imports(module: str, path: Path, packages=('og_planner',)):
    """Yield (imported module, name or None, line) of every import of ``packages`` in a file."""
    tree = _tree(path)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            source = _absolute(module, path.name == '__init__.py', node)
            if source.split('.')[0] in packages:
                for alias in node.names:
                    yield source, alias.name, node.lineno
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split('.')[0] in packages:
                    yield alias.name, None, node.lineno


def _target(source: str, name):
    """Return the og_planner module an import depends on (a submodule where it names one)."""
    if name is not None and f'{source}.{name}' in MODULES:
        return f'{source}.{name}'
    return source


@functools.lru_cache(maxsize=None)
def _tree(path: Path) -> ast.Module:
    """Return the parsed source of ``path`` (parsed once per session: the tests only read it)."""
    return ast.parse(path.read_text())


@functools.lru_cache(maxsize=None)
def _defined_names(path: Path) -> frozenset:
    tree = _tree(path)
    names = set()

    def visit(body):
        for node in body:
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign, ast.AugAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                for target in targets:
                    names.update(n.id for n in ast.walk(target) if isinstance(n, ast.Name))
            elif isinstance(node, (ast.If, ast.Try, ast.With)):
                visit(node.body)
                visit(getattr(node, 'orelse', []))
                visit(getattr(node, 'finalbody', []))
                for handler in getattr(node, 'handlers', []):
                    visit(handler.body)
    visit(tree.body)
    return frozenset(names)


def _graph():
    graph = {}
    for module, path in MODULES.items():
        graph[module] = {(_target(s, n), line) for s, n, line in _imports(module, path)}
    return graph


def _unit(module: str) -> str:
    """Return the unit of a module: ``core.<layer>``, a node-side package, or a module."""
    parts = module.split('.')
    if len(parts) < 2:
        return ''
    if parts[1] == 'core':
        return 'core' if len(parts) < 3 else f'core.{parts[2]}'
    return parts[1]


def test_every_core_module_is_in_a_layer():
    stray = [m for m in MODULES if m.startswith('og_planner.core.') and _unit(m) not in
             {f'core.{layer}' for layer in CORE_LAYERS}]
    assert stray == []
    assert all((PACKAGE / 'core' / layer / '__init__.py').exists() for layer in CORE_LAYERS)


def test_core_layers_import_only_downwards():
    upward = []
    for module, deps in _graph().items():
        unit = _unit(module)
        if not unit.startswith('core'):
            continue
        rank = CORE_LAYERS.index(unit.split('.')[1]) if '.' in unit else len(CORE_LAYERS)
        for dep, line in deps:
            dep_unit = _unit(dep)
            if not dep_unit.startswith('core'):
                upward.append(f'{module}:{line} imports {dep} (outside the core)')
            elif '.' in dep_unit and CORE_LAYERS.index(dep_unit.split('.')[1]) > rank:
                upward.append(f'{module}:{line} imports {dep} (a higher layer)')
            elif dep_unit == 'core' and unit != 'core':
                upward.append(f'{module}:{line} imports the core package itself')
    assert upward == []


def test_node_side_packages_import_only_what_they_are_allowed():
    wrong = []
    for module, deps in _graph().items():
        unit = _unit(module)
        if unit.startswith('core') or not unit:
            continue
        allowed = NODE_SIDE[unit] | {unit, 'core'}
        for dep, line in deps:
            dep_unit = _unit(dep).split('.')[0]
            if dep_unit not in allowed:
                wrong.append(f'{module}:{line} imports {dep}')
    assert wrong == []


def test_no_import_circle():
    graph = {m: {d for d, _ in deps if d in MODULES and d != m} for m, deps in _graph().items()}
    # A package's __init__ is imported with each of its modules: count the edge to the package.
    state, stack, circles = {}, [], []

    def visit(node):
        state[node] = 'open'
        stack.append(node)
        for dep in sorted(graph[node]):
            if state.get(dep) == 'open':
                circles.append(stack[stack.index(dep):] + [dep])
            elif dep not in state:
                visit(dep)
        stack.pop()
        state[node] = 'done'

    for module in sorted(graph):
        if module not in state:
            visit(module)
    assert circles == []


@pytest.mark.parametrize('sources', [MODULES, SIM_ROBOT, OTHERS],
                         ids=['og_planner', 'sim_robot', 'tests_and_bench'])
def test_every_import_names_the_defining_module(sources):
    everything = {**MODULES, **SIM_ROBOT}
    defined = {m: _defined_names(p) for m, p in everything.items()}
    shims = []
    for module, path in sources.items():
        for source, name, line in _imports(module, path, ('og_planner', 'sim_robot')):
            if name is None or f'{source}.{name}' in everything:
                continue
            assert source in everything, f'{path}:{line}: no module {source}'
            if name not in defined[source]:
                shims.append(f'{path.relative_to(ROOT)}:{line}: {name} is not defined in {source}')
    assert shims == []


def _module_bindings(module: str, path: Path) -> dict:
    """Map local names bound to og_planner modules in a file to those modules."""
    bound = {}
    tree = _tree(path)
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            source = _absolute(module, path.name == '__init__.py', node)
            for alias in node.names:
                if f'{source}.{alias.name}' in MODULES:
                    bound[alias.asname or alias.name] = f'{source}.{alias.name}'
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.asname and alias.name in MODULES:
                    bound[alias.asname] = alias.name
    return bound


@pytest.mark.parametrize('sources', [MODULES, SIM_ROBOT, OTHERS],
                         ids=['og_planner', 'sim_robot', 'tests_and_bench'])
def test_module_attributes_are_defined_there(sources):
    """``module.name`` (a module bound by an import) reads a name the module defines."""
    defined = {m: _defined_names(p) for m, p in MODULES.items()}
    foreign = []
    for module, path in sources.items():
        bound = _module_bindings(module, path)
        for node in ast.walk(_tree(path)):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in bound):
                target = bound[node.value.id]
                if (not node.attr.startswith("__") and node.attr not in defined[target]
                        and f"{target}.{node.attr}" not in MODULES):
                    foreign.append(f'{path.relative_to(ROOT)}:{node.lineno}: {node.value.id}.'
                                   f'{node.attr} is not defined in {target}')
    assert foreign == []


def test_all_lists_only_names_the_module_defines():
    foreign = []
    for module, path in {**MODULES, **SIM_ROBOT}.items():
        tree = _tree(path)
        for node in tree.body:
            if isinstance(node, ast.Assign) and any(
                    isinstance(t, ast.Name) and t.id == '__all__' for t in node.targets):
                names = ast.literal_eval(node.value)
                foreign += [f'{module}: {n}' for n in names if n not in _defined_names(path)]
    assert foreign == []


def test_package_inits_hold_only_their_contract():
    inits = [m for m, p in MODULES.items() if p.name == '__init__.py']
    busy = [m for m in inits if any(not isinstance(n, ast.Expr) for n in
                                    _tree(MODULES[m]).body)]
    assert busy == []


def test_sim_robot_depends_on_the_core_and_the_ros_layer_only():
    wrong = []
    for module, path in SIM_ROBOT.items():
        for source, name, line in _imports(module, path):
            unit = _unit(_target(source, name)).split('.')[0]
            if unit not in {'core', 'ros'}:
                wrong.append(f'{module}:{line} imports {source}')
    assert wrong == []
