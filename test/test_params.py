"""Parameter validation and the one YAML loader."""

import math

import pytest

from fsmc_ros.core.config import (ConfigError, config_from_flat, find_config, flatten,
                                  load_config, parameter_specs, render_yaml,
                                  values_from_yaml_text)
from fsmc_ros.core.params import Config, KinematicParams

SPECS = parameter_specs()


def _bad_values(meta):
    """Values outside a parameter's declared range, each of which must be refused."""
    if meta['choices']:
        return ['no-such-choice', 3.0]
    if meta.get('text'):   # a name, or a list of names (plant.mjcf, plant.*_wheel_joints)
        if isinstance(meta['default'], list):
            return [[], [3.0], ['joint', ''], 'joint', None]
        return [3.0, True, None, ['a']]
    bad = [math.nan, 'text', True, None]
    if not meta['allow_inf']:
        bad.append(math.inf)
    if meta['lo'] != -math.inf:
        bad.append(meta['lo'] - 1.0)
        if meta['lo_open']:
            bad.append(meta['lo'])
    if meta['hi'] != math.inf:
        bad.append(meta['hi'] + 1.0)
    if meta['integer']:
        bad.append(meta['lo'] + 0.5 if meta['lo'] != -math.inf else 0.5)
    return bad


CASES = [(key, value) for key, meta in SPECS.items() for value in _bad_values(meta)]


@pytest.mark.parametrize('key,value', CASES, ids=[f'{k}={v!r}' for k, v in CASES])
def test_every_invalid_parameter_raises(key, value):
    if key == 'scenario.initial_error':
        value = [value, 0.0, 0.0]
    with pytest.raises(ConfigError) as err:
        config_from_flat({key: value})
    assert key in str(err.value)


def test_error_names_parameter_value_and_range():
    msg = r"kinematic\.k = -1\.0: out of range, allowed \(0, 1e\+06\]"
    with pytest.raises(ValueError, match=msg):
        KinematicParams(k=-1.0)


def test_cross_field_rules():
    with pytest.raises(ConfigError, match='kinematic.q'):
        config_from_flat({'kinematic.p': 9.0, 'kinematic.q': 9.0})
    with pytest.raises(ConfigError, match='g_hat_init'):
        config_from_flat({'kinematic.g_hat_init': 3.0})
    with pytest.raises(ConfigError, match='initial_error'):
        config_from_flat({'scenario.initial_error': [1.0, 2.0]})
    with pytest.raises(ConfigError, match='disturbance.r_v.end'):
        config_from_flat({'disturbance.r_v.end': 1.0})


def test_valid_values_are_accepted():
    c = config_from_flat({'kinematic.k': 10, 'limits.v_max': math.inf,
                          'disturbance.dv.shape': 'noise', 'scenario.trajectory': 'line'})
    assert c.kinematic.k == 10.0 and isinstance(c.kinematic.k, float)
    assert c.disturbance.dv.shape == 'noise'


def test_paper_yaml_is_the_default_and_the_papers_values():
    c = load_config()
    assert c == Config()
    assert (c.robot.mass, c.robot.inertia, c.robot.wheel_radius, c.robot.half_track) == (
        4.0, 3.0, 0.03, 0.15)
    k = c.kinematic
    assert (k.p, k.q, k.k, k.k1, k.alpha, k.beta, k.delta) == (10, 9, 30, 250, 50, 50, 0.08)
    d = c.dynamic
    assert (d.epsilon_v, d.epsilon_omega, d.mu_v, d.mu_omega, d.delta_v, d.delta_omega) == (
        80, 80, 30, 30, 0.95, 0.95)
    # The committed file is what render_yaml writes for the defaults.
    text = find_config('paper.yaml').read_text()
    assert text.split('/**:')[1] == render_yaml(Config()).split('/**:')[1]


def test_yaml_forms_plain_nested_dotted_and_ros():
    plain = values_from_yaml_text('kinematic:\n  k: 20\n')
    dotted = values_from_yaml_text('kinematic.k: 20\n')
    ros = values_from_yaml_text('kinematic_controller:\n  ros__parameters:\n    kinematic:\n'
                                '      k: 20\n')
    assert plain == dotted == ros == {'kinematic.k': 20}


@pytest.mark.parametrize('text,message', [
    ('kinematic: [1, 2', 'malformed YAML'),
    ('- 1\n- 2\n', 'expected a mapping'),
    ('!!python/object/apply:os.system ["echo hacked"]\n', 'malformed YAML'),
    ('node:\n  ros__parameters: 3\n', 'ros__parameters'),
])
def test_malformed_yaml_is_one_clear_error(text, message):
    with pytest.raises(ConfigError, match=message):
        values_from_yaml_text(text)


def test_files(tmp_path):
    with pytest.raises(ConfigError, match='not found'):
        load_config(tmp_path / 'missing.yaml')
    f = tmp_path / 'u.yaml'
    f.write_text('kinematic:\n  kk: 1\n')
    with pytest.raises(ConfigError, match='unknown parameter: kinematic.kk'):
        load_config(f)
    f.write_text('kinematic:\n  k: 1e999\n')
    with pytest.raises(ConfigError, match='kinematic.k'):
        load_config(f)
    f.write_bytes(b'\xff\xfe\x00garbage')
    with pytest.raises(ConfigError, match='cannot read'):
        load_config(f)
    big = tmp_path / 'big.yaml'
    big.write_text('a: 1\n' * 300000)
    with pytest.raises(ConfigError, match='larger than'):
        load_config(big)
    empty = tmp_path / 'empty.yaml'
    empty.write_text('')
    assert load_config(empty) == Config()


def test_flatten_round_trip():
    c = load_config(None, {'disturbance.dv.shape': 'step', 'plant.substeps': 4})
    assert config_from_flat(flatten(c)) == c
    assert c.with_values(kinematic__k=12.0).kinematic.k == 12.0


def test_ros_params_file_with_node_sections(tmp_path):
    # Node sections carry the nodes' own parameters (rate, timeouts): left to the nodes.
    c = load_config(find_config('real_base.yaml'))
    assert c.limits.v_max == 0.5 and c.scenario.reference == 'consistent'
    f = tmp_path / 'typo.yaml'
    f.write_text('kinematic_controller:\n  ros__parameters:\n    rate: 50.0\n'
                 '    kinematics:\n      k: 3.0\n')
    with pytest.raises(ConfigError, match='unknown parameter: kinematics.k'):
        load_config(f)
