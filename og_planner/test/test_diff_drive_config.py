"""The parameter files of the diff-drive scenarios (``config/diff_drive_*.yaml``, issue 17).

Each holds the scenario's problem under ``/**`` (the values of
``load_scenario(<name>)``, typed as the nodes declare them) and per-node sections with
parameters the nodes know; the planner's and the simulator's settings built from the file
are the scenario's problem; ``og-demo --scenario <name>`` uses the file. No ROS graph.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

pytest.importorskip('rclpy')
pytest.importorskip('og_interfaces_msgs.msg')

from rclpy.parameter import Parameter

from og_planner.core.models.scenarios import load_scenario
from og_planner.demo import cli as demo_cli
from og_planner.planner import settings as planner_settings
from og_planner.ros import problem_parameters
from og_planner.tracker import parameters as tracker_parameters

sim_settings = pytest.importorskip('sim_robot.settings')

CONFIG = Path(__file__).resolve().parents[1] / 'config'
DIFF_DRIVE = ('diff_drive_range', 'diff_drive_range_bearing')


def _sections(name: str):
    data = yaml.safe_load((CONFIG / f'{name}.yaml').read_text(encoding='utf-8'))
    assert set(data) == {'/**', '/**/planner', '/**/tracker', '/**/sim_robot'}
    return {key: value['ros__parameters'] for key, value in data.items()}


@pytest.mark.parametrize('name', DIFF_DRIVE)
def test_file_equals_the_scenario(name):
    shared = _sections(name)['/**']
    expected = problem_parameters.problem_to_parameters(load_scenario(name))
    # Left out (an empty list cannot be typed from YAML): their defaults are the scenario's.
    unset = {key for key, value in expected.items() if value == []}
    assert unset <= {'initial_path', 'landmark_covariances', 'obstacle_discs', 'obstacle_walls',
                     'obstacle_polygon_sizes', 'obstacle_polygon_vertices'}
    assert set(shared) == set(expected) - unset
    for key, value in shared.items():
        assert Parameter(key, value=value).type_ == planner_settings.PARAMETER_TYPES[key], key
        if isinstance(value, (list, float)):
            np.testing.assert_allclose(value, expected[key], rtol=0, atol=1e-12, err_msg=key)
        else:
            assert value == expected[key], key


@pytest.mark.parametrize('name', DIFF_DRIVE)
def test_nodes_build_the_scenario_from_the_file(name):
    sections = _sections(name)
    scenario = load_scenario(name)
    # The planner (its defaults are the paper's problem; initial_path [] = a straight line).
    planner = sections['/**/planner']
    assert set(planner) <= set(planner_settings.PLANNER_PARAMETERS)
    values = {**{k: v[0] for k, v in planner_settings.PLANNER_PARAMETERS.items()},
              **sections['/**'], **planner, 'initial_path': []}
    settings = planner_settings.settings_from_parameters(values, load_scenario('paper_range'))
    got = settings.problem
    assert got.motion_params == {'dt': 0.05} and got.initial_controls is None
    np.testing.assert_allclose(got.initial_guess(), scenario.initial_guess(), atol=1e-12)
    if scenario.landmark_covariances is not None:
        np.testing.assert_allclose(got.landmark_covariances, scenario.landmark_covariances)
    assert got.bearing_noise == scenario.bearing_noise
    # The simulator: its scenario parameter gives the defaults.
    sim = sections['/**/sim_robot']
    assert sim['scenario'] == name and 'mode' not in sim  # the launch's sim_mode decides
    specs = {spec.name: spec for spec in sim_settings.parameter_specs(scenario)}
    values = {key: spec.default for key, spec in specs.items() if key != 'scenario'}
    values.update({k: v for k, v in {**sections['/**'], **sim}.items() if k in specs})
    robot = sim_settings.settings_from_parameters(values, scenario).problem
    assert robot.motion_params == {'dt': 0.05}
    np.testing.assert_allclose(robot.process_noise, scenario.process_noise)
    assert robot.observation_model == scenario.observation_model
    # The tracker knows every parameter of its section.
    assert set(sections['/**/tracker']) <= set(tracker_parameters.DEFAULTS)


@pytest.mark.parametrize('name', DIFF_DRIVE)
def test_demo_uses_the_installed_file(name, tmp_path, monkeypatch):
    share = tmp_path / 'prefix' / 'share' / 'og_planner' / 'config'
    share.mkdir(parents=True)
    (share / f'{name}.yaml').write_text((CONFIG / f'{name}.yaml').read_text())
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(tmp_path / 'prefix'))
    assert demo_cli.scenario_params(name, tmp_path / 'out') == share / f'{name}.yaml'
    # A scenario without a file gets one written from the core.
    (tmp_path / 'out').mkdir()
    written = demo_cli.scenario_params('paper_range', tmp_path / 'out')
    assert written.parent == tmp_path / 'out'


def test_demo_says_no_paper_claim_for_a_diff_drive_scenario():
    text = demo_cli.format_verdicts({'scenario': 'diff_drive_range', 'claims': []})
    assert 'No paper claim' in text and 'diff_drive_range' in text
    claim = {'verdict': 'confirmed', 'statement': 'T-LQG best', 'detail': '1 < 2'}
    assert demo_cli.format_verdicts({'scenario': 'paper_range', 'claims': [claim]}) == \
        '  [confirmed] T-LQG best: 1 < 2'
