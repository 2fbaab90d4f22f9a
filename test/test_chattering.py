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


def _reference_metrics(s, t_d, thr):
    """The metrics' definitions in plain numpy (the spec the compiled passes follow)."""
    from fsmc_ros.core.metrics import settle_time
    t = s['t']
    pos = np.sqrt(s['x_e'] ** 2 + s['y_e'] ** 2)
    before, after = t < t_d, t >= t_d
    out = {}
    for suffix, err, th in (('', pos, thr), ('_theta', np.abs(s['theta_e']), 0.05)):
        ok = err < th
        out[f'convergence_time_before{suffix}_s'] = (
            settle_time(t[before], ok[before]) if before.any() else None)
        out[f'convergence_time_after{suffix}_s'] = (
            settle_time(t[after], ok[after]) if after.any() and math.isfinite(t_d) else None)
    t_c = out['convergence_time_before_s']
    out['max_position_error_after_convergence'] = (
        float(np.max(pos[t >= t_c])) if t_c is not None else None)
    out['mean_abs_xe'] = float(np.mean(np.abs(s['x_e'])))
    out['rms_position_error'] = float(np.sqrt(np.mean(pos * pos)))
    out['max_position_error'] = float(np.max(pos))
    out['final_position_error'] = float(pos[-1])
    sq = s['tau_r'] ** 2 + s['tau_l'] ** 2
    out['control_effort'] = float(np.sum(0.5 * (sq[1:] + sq[:-1]) * np.diff(t)))
    out['max_abs_tau'] = float(max(np.max(np.abs(s['tau_r'])), np.max(np.abs(s['tau_l']))))
    out['tv_rate_v_c'] = float(np.sum(np.abs(np.diff(s['v_c'])))) / float(t[-1] - t[0])
    out['max_abs_v_c'] = float(np.max(np.abs(s['v_c'])))
    return out


@pytest.mark.parametrize('seed', range(12))
def test_compiled_passes_follow_the_definitions(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 400))
    t = np.sort(rng.uniform(0.0, 10.0, n)) if seed % 3 else np.arange(n) * 0.01
    decay = np.exp(-t / rng.uniform(0.5, 5.0))
    # errors that settle, cross the threshold again late, or never settle
    s = {'t': t, 'x_e': 0.2 * decay * rng.standard_normal(n),
         'y_e': 0.1 * decay * rng.standard_normal(n) + (0.06 if seed % 4 == 1 else 0.0),
         'theta_e': 0.3 * decay * rng.standard_normal(n),
         'v_c': rng.standard_normal(n), 'omega_c': rng.standard_normal(n),
         'tau_r': rng.standard_normal(n), 'tau_l': rng.standard_normal(n)}
    if seed % 5 == 2:
        s['x_e'][n // 2:] += 0.5   # bad again after settling
    t_d = [math.inf, float(t[n // 2]), -1.0, 20.0][seed % 4]
    thr = float(rng.choice([0.01, 0.05, 0.2]))
    m = compute_metrics(s, (t_d, t_d + 1.0), threshold=thr)
    for key, want in _reference_metrics(s, t_d, thr).items():
        if want is None:
            assert m[key] is None, key
        else:
            assert m[key] == pytest.approx(want, rel=1e-12, abs=1e-300), key


def test_compiled_passes_report_non_finite_errors_as_undefined():
    s = _series(101)
    s['x_e'] = s['x_e'].copy()
    s['x_e'][50] = np.nan
    m = compute_metrics(s, (math.inf, math.inf))
    assert m['diverged'] is True
    assert m['max_position_error'] is None and m['mean_abs_xe'] is None
    assert m['final_position_error'] == pytest.approx(0.01)


def test_position_error_does_not_overflow_where_hypot_does_not():
    s = _series(11)
    s['x_e'] = np.full(11, 1e200)
    s['y_e'] = np.full(11, 1e200)
    m = compute_metrics(s, (math.inf, math.inf))
    assert m['max_position_error'] == pytest.approx(math.hypot(1e200, 1e200), rel=1e-15)
    assert m['final_position_error'] == pytest.approx(math.hypot(1e200, 1e200), rel=1e-15)
    assert m['rms_position_error'] is None   # its mean square is not finite


def test_chattering_measures_of_no_series_are_zero():
    t = np.arange(11) * 0.1
    assert total_variation_rate(t) == 0.0
    assert high_frequency_share(t) == 0.0


def test_four_series_pass_equals_four_single_passes_bit_for_bit():
    # The metrics reduce the four command series in one pass (series_pass4): each series
    # keeps its own sums in sample order, NaN and inf samples included.
    from fsmc_ros.core import kernel
    rng = np.random.default_rng(11)
    u = [rng.standard_normal(3001) * s for s in (1.0, 1e-3, 7.0, 1e5)]
    u[1][1700] = math.nan
    u[2][5] = math.inf
    u[3][0] = -math.inf
    four = np.empty((4, 2))
    kernel.series_pass4(*u, four)
    for i, series in enumerate(u):
        one = np.empty(2)
        kernel.series_pass(series, one)
        assert np.array_equal(four[i].view(np.int64), one.view(np.int64)), i
    assert math.isnan(four[1, 1]) and four[2, 1] == math.inf and four[0, 0] > 0.0
