"""``Plan.srv`` documents every ``solver_status`` the planner can answer (issue 17).

The statuses are derived from the code: the core's solver outcomes
(:data:`og_planner.core.planning.plan_result.STATUSES`), the evaluation's ``"evaluated"``
(read from :mod:`og_planner.core.planning.plan_result`'s source) and the node's own
(:data:`og_planner.planner.node.NODE_STATUSES`); and every assignment to
``solver_status`` in the node module is checked to take one of those (a new literal
status would fail here until it is documented).
"""
from __future__ import annotations

import ast
import inspect
import re
from pathlib import Path

import pytest

pytest.importorskip('rclpy')

from og_planner.core.planning import plan_result
from og_planner.planner import node as planner_node

ROOT = Path(__file__).resolve().parents[2]
PLAN_SRV = ROOT / 'og_interfaces_msgs' / 'srv' / 'Plan.srv'


def documented_statuses() -> set:
    """Return the quoted words of the comment block right above ``string solver_status``."""
    lines = PLAN_SRV.read_text().splitlines()
    end = next(i for i, line in enumerate(lines) if line.strip() == 'string solver_status')
    start = end
    while start > 0 and lines[start - 1].startswith('#'):
        start -= 1
    return set(re.findall(r'"([a-z_]+)"', '\n'.join(lines[start:end])))


def evaluation_statuses() -> set:
    """Return the ``status=`` literals of plan_result's source (the Evaluation's ``evaluated``)."""
    tree = ast.parse(inspect.getsource(plan_result))
    return {kw.value.value for n in ast.walk(tree) if isinstance(n, ast.Call)
            for kw in n.keywords if kw.arg == 'status' and isinstance(kw.value, ast.Constant)}


def node_status_assignments() -> list:
    """Return every value assigned to ``<x>.solver_status`` in the node module (AST nodes)."""
    tree = ast.parse(inspect.getsource(planner_node))
    values = []
    for n in ast.walk(tree):
        if isinstance(n, ast.Assign):
            for target in n.targets:
                if isinstance(target, ast.Attribute) and target.attr == 'solver_status':
                    values.append(n.value)
                elif isinstance(target, ast.Tuple) and isinstance(n.value, ast.Tuple):
                    values += [v for t, v in zip(target.elts, n.value.elts)
                               if isinstance(t, ast.Attribute) and t.attr == 'solver_status']
    return values


def test_every_status_of_the_code_is_documented():
    statuses = set(plan_result.STATUSES) | evaluation_statuses() \
        | set(planner_node.NODE_STATUSES)
    assert 'evaluated' in statuses and 'busy' in statuses and 'inactive' in statuses
    documented = documented_statuses()
    assert statuses - documented == set(), f'undocumented in Plan.srv: {statuses - documented}'
    assert documented - statuses == set(), f'documented, never answered: {documented - statuses}'


def test_the_node_assigns_only_known_statuses():
    names = {name for name, value in vars(planner_node).items()
             if isinstance(value, str) and value in planner_node.NODE_STATUSES}
    values = node_status_assignments()
    assert values, 'no solver_status assignment found'
    for value in values:
        ok = (isinstance(value, ast.Name) and value.id in names | {'status'}) or (
            isinstance(value, ast.Attribute) and value.attr == 'status')  # result.status
        assert ok, f'solver_status = {ast.unparse(value)} (line {value.lineno}): use a ' \
                   'NODE_STATUSES constant and document it in Plan.srv'
    # The helper's default and the outcome mapping use the constants too.
    source = inspect.getsource(planner_node)
    assert not re.search(r"solver_status\s*=\s*'", source)
    assert not re.search(r"status: str = '", source)
