"""The README's commands run as written (issue 9), so the README cannot rot.

Every ``og-*`` and ``make`` command of README.md — in its fenced code blocks and in its
command table — is extracted and run in the project's environment (``. scripts/env.sh``,
in bash, from the repository root), in a quick variant: placeholders (``<bag>``,
``[scenario|file]``, ...) get concrete values, ``og-demo``/``og-report``/``og-report-all``
get few Monte Carlo runs and a temporary output folder appended (later options win in
argparse), ``make <target>`` runs as ``make -n <target>`` (the target must exist); README lines
whose quick variants are the same command run once. A renamed command, option or target fails
here. The ``ros2`` lines (no ROS CLI here) are checked for
what can be checked without it: executables, launch arguments and echo QoS.
"""
import ast
import json
import os
import re
import shlex
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / 'README.md'
LAUNCH = ROOT / 'og_planner' / 'launch' / 'demo.launch.py'
INSTALLED = ROOT / 'ros2_ws' / 'install' / 'og_planner' / 'lib' / 'og_planner'
QUICK_RUNS = '2'

pytestmark = pytest.mark.skipif(not (INSTALLED / 'og-plan').is_file(),
                                reason='workspace not built (make setup)')

#: README placeholder -> concrete value (``{bag}``, ``{out}`` filled in per run).
PLACEHOLDERS = [
    ('[scenario|file]', 'paper_range_squared'),
    ('[scenario\\|file]', 'paper_range_squared'),
    ('--measure ...', '--measure condition_number det_inv'),
    ('<bag>', '{bag}'),
    ('[-o OUT]', '-o {out}'),
    ('runs/<timestamp>/paper_range/bag', '{bag}'),
    ('[--scenario NAME|all]', '--scenario paper_range_squared'),
    ('[--scenario NAME\\|all]', '--scenario paper_range_squared'),
    ('[--runs N]', '--runs 3'),
]


def _code_lines(text: str):
    """Commands of the fenced code blocks (comments stripped, continuations joined)."""
    cmds, inside, cur = [], False, ''
    for line in text.splitlines():
        if line.startswith('```'):
            inside, cur = not inside, ''
            continue
        if not inside or line.lstrip().startswith('#'):
            continue
        line = re.sub(r'\s+#.*$', '', line).rstrip()
        if line.endswith('\\'):
            cur += line[:-1] + ' '
            continue
        cur = (cur + line).strip()
        if cur:
            cmds.append(cur)
        cur = ''
    return cmds


def _table_commands(text: str):
    """First-column commands of the README's tables (``| `cmd ...` | what |``)."""
    cmds = []
    for line in text.splitlines():
        m = re.match(r'^\|\s*`([^`]+)`\s*\|', line)
        if m:
            cmds.append(m.group(1).strip())
    return cmds


def readme_commands():
    text = README.read_text(encoding='utf-8')
    cmds = _code_lines(text) + _table_commands(text)
    return [c for c in dict.fromkeys(cmds) if re.match(r'^(og-[a-z-]+|make)(\s|$)', c)]


def ros2_lines():
    return [c for c in _code_lines(README.read_text(encoding='utf-8')) if c.startswith('ros2 ')]


def _concrete(cmd: str) -> str:
    for placeholder, value in PLACEHOLDERS:
        cmd = cmd.replace(placeholder, value)
    leftover = re.findall(r'<[^>]*>|\[[^\]]*\]|\.\.\.|\|', cmd)
    assert not leftover, (f'README command {cmd!r}: unknown placeholder {leftover}; give it a '
                          'value in PLACEHOLDERS of tests/test_readme_commands.py')
    return cmd


def _run(cmd: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop('PYTHONPATH', None)  # as a user's shell: only scripts/env.sh sets things up
    env['PATH'] = os.pathsep.join(p for p in env.get('PATH', '').split(os.pathsep)
                                  if Path(p).resolve() != INSTALLED.resolve())
    return subprocess.run(['bash', '-c', f'. scripts/env.sh && {cmd}'], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def test_readme_has_the_commands():
    tools = {c.split()[0] for c in readme_commands()}
    assert {'og-plan', 'og-report', 'og-report-all', 'og-demo', 'make'} <= tools, tools
    targets = {c.split()[1] for c in readme_commands() if c.startswith('make ')}
    assert {'demo', 'test', 'demo-all', 'bench'} <= targets, targets


def test_make_targets_exist():
    for cmd in (c for c in readme_commands() if c.startswith('make')):
        args = shlex.split(_concrete(cmd))
        done = subprocess.run(['make', '-n', *args[1:]], cwd=ROOT, capture_output=True,
                              text=True, timeout=60)
        assert done.returncode == 0, f'{cmd!r}: make -n failed:\n{done.stderr}'


def _og_commands():
    """Return the README's ``og-*`` commands, the ``og-demo`` ones first (og-report reads a bag).

    Lines whose quick variant (:func:`_prepare`) is the same command are one test: e.g.
    ``og-report runs/<timestamp>/paper_range/bag -o my_report`` and the table's
    ``og-report <bag> [-o OUT]`` both run ``og-report <bag> -o <out> --runs 2``.
    """
    cmds = [c for c in readme_commands() if c.startswith('og-')]
    cmds = sorted(cmds, key=lambda c: (not c.startswith('og-demo'), not c.startswith('og-plan')))
    by_run = {_prepare(c, Path('{out}'), '{bag}')[0]: c for c in reversed(cmds)}
    return [c for c in cmds if c in by_run.values()]


def _prepare(cmd: str, out: Path, bag) -> tuple:
    """Return ``(concrete command, tool)``: few runs, outputs under ``out``."""
    concrete = _concrete(cmd)
    tool = concrete.split()[0]
    concrete = concrete.format(bag=bag, out=out)
    if tool in ('og-demo', 'og-report', 'og-report-all'):
        # Outputs go to the test's folder, whatever folder the README shows.
        concrete = re.sub(r'\s(-o|--output|--out)\s+\S+', '', concrete)
    if tool == 'og-demo':
        concrete += f' --runs {QUICK_RUNS} --out {out} --no-progress'
    elif tool == 'og-report':
        concrete += f' --runs {QUICK_RUNS} -o {out} --no-progress'
    elif tool == 'og-report-all':
        concrete += (f' --runs {QUICK_RUNS} -o {out} --no-progress'
                     + ('' if '--scenario' in concrete else ' --scenario paper_range_squared'))
    elif tool == 'og-plan' and '--json' not in concrete:
        concrete += ' --json'
    elif tool == 'og-bench':
        # A tiny sweep into the test's folder (later options win), then its report.
        concrete += (f' --output {out}/sweep --scenarios paper_range_squared --planners '
                     f'initial,tlqg --runs {QUICK_RUNS} --workers 1 --no-progress && '
                     f'og-bench report {out}/sweep')
    return concrete, tool


def _check_ran(cmd: str, concrete: str, done: subprocess.CompletedProcess) -> None:
    assert done.returncode == 0, (f'README command {cmd!r} (run as {concrete!r}) exited '
                                  f'{done.returncode}:\n{done.stdout[-2000:]}\n'
                                  f'{done.stderr[-3000:]}')


@pytest.fixture(scope='module')
def first_demo(tmp_path_factory):
    """Run the README's first ``og-demo`` command once: ``(cmd, concrete, done, bag)``."""
    cmd = next(c for c in _og_commands() if c.startswith('og-demo'))
    out = tmp_path_factory.mktemp('demo')
    concrete, _ = _prepare(cmd, out, None)
    done = _run(concrete)
    _check_ran(cmd, concrete, done)
    bags = sorted(out.glob('*/*/bag'))
    assert bags, f'{concrete!r} wrote no bag under {out}'
    return cmd, concrete, done, bags[0]


@pytest.mark.parametrize('cmd', _og_commands())
def test_og_command_runs(cmd, tmp_path, request):
    """Each ``og-*`` command of the README runs (one test each: its own time budget)."""
    if cmd.startswith('og-demo') or '{bag}' in _concrete(cmd):
        demo_cmd, demo_concrete, demo_done, bag = request.getfixturevalue('first_demo')
        if cmd == demo_cmd:
            return  # the fixture ran it and checked its bag
    else:
        bag = None
    concrete, tool = _prepare(cmd, tmp_path, bag)
    done = _run(concrete)
    _check_ran(cmd, concrete, done)
    if tool == 'og-plan':
        json.loads(done.stdout)
    elif tool == 'og-demo':
        assert sorted(tmp_path.glob('*/*/bag')), f'{concrete!r} wrote no bag under {tmp_path}'
    elif tool in ('og-report', 'og-report-all'):
        assert list(tmp_path.glob('**/report.md')), f'{concrete!r} wrote no report.md'
    elif tool == 'og-bench':
        assert (tmp_path / 'sweep' / 'report.md').is_file(), f'{concrete!r} wrote no report'


def test_og_report_of_a_missing_bag_exits_1(tmp_path):
    """The table's promise: a missing bag exits 1 with one line saying which."""
    done = _run(f'og-report {tmp_path / "no_such_bag"}')
    assert done.returncode == 1 and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert 'no_such_bag' in done.stderr


def test_ros2_lines_name_real_executables_and_launch_arguments():
    lines = ros2_lines()
    assert lines, 'the README shows no ros2 commands'
    for line in lines:
        words = shlex.split(line.replace('$CFG', 'CFG'))
        if words[1] == 'run' and words[2] in ('og_planner', 'sim_robot'):
            exe = ROOT / 'ros2_ws' / 'install' / words[2] / 'lib' / words[2] / words[3]
            assert exe.is_file(), f'{line!r}: no executable {exe}'
        if words[1] == 'launch':
            assert words[2:4] == ['og_planner', LAUNCH.name], line
    tree = ast.parse(LAUNCH.read_text())
    declared = {ast.literal_eval(c.args[0]) for c in ast.walk(tree) if isinstance(c, ast.Call)
                and getattr(c.func, 'id', '') == 'DeclareLaunchArgument'}
    text = README.read_text(encoding='utf-8')
    for arg in re.findall(r'[`\s]([a-z_]+):=', text.split('ros2 launch og_planner', 1)[1]
                          .split('```', 1)[0]):
        assert arg in declared, f'README launch argument {arg}:= is not in {LAUNCH.name}'
    assert {'params_file', 'sim_mode', 'namespace', 'record', 'output'} <= declared


def test_ros2_echo_of_latched_topics_asks_for_reliable():
    """Check that an echo of a transient-local topic also asks for reliable.

    --qos-durability transient_local alone makes ros2 topic echo best effort (Jazzy),
    which never gets the transient-local history: the echo then waits forever.
    """
    for line in ros2_lines():
        if line.startswith('ros2 topic echo') and 'transient_local' in line:
            assert '--qos-reliability reliable' in line, line
