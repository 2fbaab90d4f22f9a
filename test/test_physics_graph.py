"""The MuJoCo plant as a node graph: lockstep equals fsmc sim on both shipped robots."""

import math
import os

import numpy as np
import pytest

pytest.importorskip('rclpy')
pytest.importorskip('mujoco')

from fsmc_ros.core.config import load_config  # noqa: E402
from fsmc_ros.physics.simulation import simulate  # noqa: E402

pytestmark = pytest.mark.graph

HERE = os.path.dirname(__file__)
PAPER_ROBOT = os.path.join(HERE, '..', 'config', 'mujoco_paper_robot.yaml')
SKID_STEER = os.path.join(HERE, '..', 'config', 'mujoco_skid_steer.yaml')
DOMAIN = 57


def _assert_equal_runs(result, offline, names):
    assert len(result.series['t']) == len(offline['t'])
    for name in names:
        np.testing.assert_allclose(result.series[name], offline[name], rtol=0, atol=1e-9,
                                   err_msg=name)
    expected = offline.metrics()
    for key, value in expected.items():
        if isinstance(value, float) and math.isfinite(value):
            assert result.metrics[key] == pytest.approx(value, abs=1e-9), key
        else:
            assert result.metrics[key] == value, key


def test_lockstep_skid_steer_on_physics_equals_offline():
    from fsmc_ros.graph import run_graph
    config = load_config(SKID_STEER, {'scenario.duration': 2.0})
    result = run_graph(config, 'lockstep', domain_id=DOMAIN)
    offline = simulate(config)
    assert offline.engine == 'physics'
    assert set(result.exit_codes) == {'trajectory_generator', 'kinematic_controller',
                                      'simulated_plant'}
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
    _assert_equal_runs(result, offline, ('x', 'y', 'v', 'omega', 'v_c', 'omega_c', 'x_true',
                                         'y_true', 'd_v_hat', 'd_omega_hat'))
    assert offline.metrics()['final_true_position_error'] is not None


def test_lockstep_paper_robot_on_physics_equals_offline():
    # the paper's whole chain: kinematic -> dynamic controller -> motors on contact
    from fsmc_ros.graph import run_graph
    config = load_config(PAPER_ROBOT, {'scenario.duration': 0.3})
    result = run_graph(config, 'lockstep', domain_id=DOMAIN)
    offline = simulate(config)
    assert 'dynamic_controller' in result.exit_codes
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
    _assert_equal_runs(result, offline, ('x', 'y', 'v', 'omega', 'v_c', 'omega_c', 'tau_r',
                                         'tau_l', 'x_true', 'y_true'))
    assert np.max(np.abs(offline['tau_r'])) > 0.0
