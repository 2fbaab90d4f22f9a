"""Chattering measures on signals with known answers."""

import math

import numpy as np
import pytest

from fsmc_ros.core.metrics import (compute_metrics, high_frequency_share,
                                   total_variation_rate)


def test_total_variation_of_a_sine():
    # A sin(2 pi f t) over whole periods, with the extrema on the grid (f = 1 Hz,
    # h = 1 ms): each period rises and falls by 2A twice, TV = 4 A per period,
    # so TV / T = 4 A f = 4 * 1.5 * 1 = 6.
    t = np.arange(3001) * 1e-3
    u = 1.5 * np.sin(2 * math.pi * t)
    assert total_variation_rate(t, u) == pytest.approx(6.0, rel=1e-9)
    # Two series are pooled: TV adds.
    assert total_variation_rate(t, u, -u) == pytest.approx(12.0, rel=1e-9)


def test_total_variation_of_a_sign_switch_every_step():
    # +-1 alternating every 1 ms: |jump| = 2 per step, 1000 steps per second: 2000 / s.
    t = np.arange(1001) * 1e-3
    u = np.where(np.arange(1001) % 2 == 0, 1.0, -1.0)
    assert total_variation_rate(t, u) == pytest.approx(2000.0, rel=1e-12)


def test_high_frequency_share_of_two_sines():
    # 2 Hz and 20 Hz with equal amplitude on 2 s (both on DFT bins): half the energy is
    # above 5 Hz; a cut-off at 30 Hz leaves none, at 1 Hz all.
    t = np.arange(2000) * 1e-3
    u = np.sin(2 * math.pi * 2 * t) + np.sin(2 * math.pi * 20 * t)
    assert high_frequency_share(t, u, cutoff_hz=5.0) == pytest.approx(0.5, abs=1e-9)
    assert high_frequency_share(t, u, cutoff_hz=30.0) == pytest.approx(0.0, abs=1e-9)
    assert high_frequency_share(t, u, cutoff_hz=1.0) == pytest.approx(1.0, abs=1e-9)
    # Amplitude ratio 3:1 -> energy 9:1 -> share of the 20 Hz part 1/10.
    w = 3 * np.sin(2 * math.pi * 2 * t) + np.sin(2 * math.pi * 20 * t)
    assert high_frequency_share(t, w) == pytest.approx(0.1, abs=1e-9)
    assert high_frequency_share(t, np.full_like(t, 4.0)) == 0.0


def _series(n=1001):
    t = np.arange(n) * 1e-3
    return {'t': t, 'x_e': 0.01 * np.ones(n), 'y_e': np.zeros(n), 'theta_e': np.zeros(n)}


def test_compute_metrics_without_command_series_gives_none():
    m = compute_metrics(_series(), (math.inf, math.inf))
    for key in ('tv_rate_v_c', 'tv_rate_omega_c', 'tv_rate_tau', 'hf_share_v_c',
                'hf_share_omega_c', 'hf_share_tau'):
        assert m[key] is None
    assert m['mean_abs_xe'] == pytest.approx(0.01)


def test_compute_metrics_chattering_keys_and_cutoff():
    s = _series()
    t = s['t']
    s.update(v_c=np.sin(2 * math.pi * 10 * t), omega_c=np.zeros_like(t),
             tau_r=np.zeros_like(t), tau_l=np.zeros_like(t))
    m = compute_metrics(s, (math.inf, math.inf))
    assert m['tv_rate_v_c'] == pytest.approx(40.0, rel=1e-6)
    assert m['hf_share_v_c'] == pytest.approx(1.0, abs=1e-4)  # 10 Hz, 1001 samples: leakage
    assert m['tv_rate_tau'] == 0.0 and m['hf_share_tau'] == 0.0
    m20 = compute_metrics(s, (math.inf, math.inf), chatter_cutoff_hz=20.0)
    assert m20['hf_share_v_c'] < 0.01 and m20['hf_cutoff_hz'] == 20.0
