"""The planning core must not depend on ROS: no module of og_planner.core imports rclpy."""

import ast
import importlib
import pathlib
import pkgutil
import subprocess
import sys

import og_planner.core as core


def test_no_rclpy_in_sys_modules_after_import():
    code = (
        "import sys, importlib, pkgutil, og_planner.core as c\n"
        "for m in pkgutil.iter_modules(c.__path__):\n"
        "    importlib.import_module('og_planner.core.' + m.name)\n"
        "bad = [k for k in sys.modules if k == 'rclpy' or k.startswith('rclpy.')]\n"
        "assert not bad, bad\n"
    )
    env_path = str(pathlib.Path(core.__file__).resolve().parents[2])
    subprocess.run([sys.executable, "-c", code], check=True, cwd=env_path)


def test_no_rclpy_import_statements():
    root = pathlib.Path(core.__file__).parent
    for path in root.rglob("*.py"):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                assert name.split(".")[0] not in ("rclpy", "rosidl_runtime_py", "launch"), (
                    path, name)


def test_every_core_module_imports():
    for m in pkgutil.iter_modules(core.__path__):
        importlib.import_module("og_planner.core." + m.name)
