"""The batch simulation equals N single simulations of the same parameters."""

import numpy as np
import pytest

from fsmc_ros.core.batch import simulate_batch, spec_from_configs
from fsmc_ros.core.params import Config, LAWS
from fsmc_ros.core.simulation import SIGNALS, simulate


def _configs(law: str):
    base = Config().with_values(scenario__duration=1.0, kinematic__law=law,
                                scenario__trajectory='sine', scenario__reference='consistent',
                                **{f'disturbance.{ch}.start': 0.3
                                   for ch in ('dv', 'domega', 'r_v', 'r_omega')})
    return [
        base,
        base.with_values(scenario__initial_error=[-1.0, 0.5, -1.0], plant__mass_scale=1.5,
                         plant__inertia_scale=0.5,
                         **{'disturbance.dv.frequency': 3.0, 'disturbance.r_v.end': 0.9}),
        base.with_values(**{'disturbance.dv.shape': 'step', 'disturbance.domega.shape': 'none',
                            'disturbance.r_v.shape': 'noise', 'disturbance.r_v.seed': 3,
                            'plant.odom_noise_xy': 0.01, 'plant.odom_noise_theta': 0.005,
                            'plant.noise_seed': 7}),
        base.with_values(**{'disturbance.r_omega.shape': 'noise', 'disturbance.r_omega.seed': 11,
                            'disturbance.domega.amplitude': 0.0, 'plant.odom_noise_xy': 0.02,
                            'plant.noise_seed': 9}),
    ]


@pytest.mark.parametrize('law', LAWS)
def test_batch_equals_single_runs(law):
    # Tolerance 1e-12 relative to each signal's scale: numpy's vectorised power and arctan
    # may differ from libm in the last bit, and V_c' divides differences by dt.
    configs = _configs(law)
    batch = simulate_batch(configs)
    got = batch.metrics()
    for i, cfg in enumerate(configs):
        single = simulate(cfg)
        run = batch.run(i)
        for name in SIGNALS:
            scale = max(1.0, float(np.max(np.abs(single[name]))))
            err = float(np.max(np.abs(run[name] - single[name])))
            assert err <= 1e-12 * scale, (law, i, name, err)
        want = single.metrics()
        assert got[i]['mean_abs_xe'] == pytest.approx(want['mean_abs_xe'], rel=1e-12)
        assert got[i]['convergence_time_before_s'] == want['convergence_time_before_s']


def test_run_config_round_trip():
    configs = _configs('coupled')
    base, spec = spec_from_configs(configs)
    for i, cfg in enumerate(configs):
        assert spec.run_config(base, i) == cfg
    assert spec.windows()[0] == (0.3, 5.0)


def test_batch_refuses_configs_that_differ_in_shared_parameters():
    a = Config()
    with pytest.raises(ValueError, match='kinematic.k'):
        spec_from_configs([a, a.with_values(kinematic__k=10.0)])
