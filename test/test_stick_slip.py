"""
Issue 28, deliverable 2: offset_ism on a base whose turn sticks and slips.

Until the base model has its breakaway structure, a test-local plant: a skid steer (turn
gain 0.6, centre of rotation 0.2 m ahead, 0.1 s wheel lag, one step of delay) whose wheels'
turn differential u winds up a torsional compliance, phi' = u - omega_b; the body sticks
(omega_b = 0) while |k phi| <= M_s and slips with J omega_b' = k phi - M_k sign(omega_b) -
c omega_b (static friction M_s above the kinetic M_k: the breakaway), sticking again when
omega_b crosses zero. Under a constant command of 0.45 rad/s it turns at 0.28 +- 0.25
rad/s, the symptom of the issue's physics (0.16 +- 0.10). offset_ism's turn damping
(kinematic.ism_turn_damping, doc/offset_ism.md) holds the circle on it.
"""

import math

import numpy as np
import pytest

from fsmc_ros.core.config import load_config
from fsmc_ros.core.discrete import gain_checks, turn_damping_bound, turn_damping_stable
from fsmc_ros.core.kinematic import KinematicController
from fsmc_ros.core.limits import controller_limits
from fsmc_ros.core.trajectory import trajectory_from_scenario


class StickSlipSkid:
    """The test-local stick-slip skid steer of the module doc (1 ms internal step)."""

    def __init__(self, g=0.6, x_icr=0.2, lag=0.1, k=10.0, inertia=1.0, m_s=2.0, m_k=1.0,
                 c=0.2, delay=1, h=0.001):
        self.g, self.x_icr, self.lag, self.k, self.inertia = g, x_icr, lag, k, inertia
        self.m_s, self.m_k, self.c, self.h = m_s, m_k, c, h
        self.pose = [0.0, 0.0, 0.0]
        self.v = self.w_wheels = self.phi = self.w_body = 0.0
        self.stuck = True
        self.queue = [(0.0, 0.0)] * delay

    def step(self, dt, v_c, w_c):
        """Apply (v_c [m/s], w_c [rad/s]) over dt [s]; return (v, omega) of the body."""
        self.queue.append((v_c, w_c))
        v_c, w_c = self.queue.pop(0)
        a = self.h / self.lag
        for _ in range(int(round(dt / self.h))):
            self.v += a * (v_c - self.v)
            self.w_wheels += a * (w_c - self.w_wheels)
            self.phi += (self.g * self.w_wheels - self.w_body) * self.h
            f = self.k * self.phi
            if self.stuck and abs(f) > self.m_s:
                self.stuck = False
            if not self.stuck:
                s = math.copysign(1.0, self.w_body if self.w_body != 0.0 else f)
                torque = f - self.m_k * s - self.c * self.w_body
                w = self.w_body + self.h * torque / self.inertia
                if self.w_body != 0.0 and w * self.w_body <= 0.0 and abs(f) <= self.m_s:
                    w, self.stuck = 0.0, True
                self.w_body = w
            x, y, th = self.pose
            vy = -self.x_icr * self.w_body
            self.pose = [x + self.h * (math.cos(th) * self.v - math.sin(th) * vy),
                         y + self.h * (math.sin(th) * self.v + math.cos(th) * vy),
                         th + self.h * self.w_body]
        return self.v, self.w_body


def circle_errors(duration=60.0, constant=None, overrides=None, plant=None):
    """Position errors [m] of skid_base.yaml's law on the 1 m circle, and the turn rates."""
    cfg = load_config('skid_base.yaml', overrides)
    dt = cfg.scenario.dt
    times = np.arange(int(duration / dt) + 1) * dt
    ref = trajectory_from_scenario(cfg.scenario).evaluate(times)
    kc = KinematicController(cfg.kinematic, cfg.fuzzy, controller_limits(cfg), cfg.robot)
    base = StickSlipSkid(**(plant or {}))
    base.pose = [float(ref.x_r[0]), float(ref.y_r[0]), float(ref.theta_r[0])]
    v = w = 0.0
    err, rates = [], []
    for k in range(len(ref.x_r)):
        x, y, th = base.pose
        if constant is None:
            out = kc.step(k * dt, dt, x, y, th, v, w, float(ref.x_r[k]), float(ref.y_r[k]),
                          float(ref.theta_r[k]), float(ref.v_r[k]), float(ref.omega_r[k]))
            cmd = (out.v_c, out.omega_c)
        else:
            cmd = (0.0, constant)
        err.append(math.hypot(ref.x_r[k] - x, ref.y_r[k] - y))
        rates.append(w)
        v, w = base.step(dt, *cmd)
    return np.array(err), np.array(rates)


def test_the_plant_sticks_and_slips_under_a_constant_command():
    _, rates = circle_errors(30.0, constant=0.45)
    late = rates[-500:]
    assert 0.2 < late.mean() < 0.35 and late.std() > 0.2


@pytest.mark.parametrize('plant', [{}, {'k': 20.0}, {'m_s': 3.0}, {'c': 0.05}, {'g': 1.0},
                                   {'lag': 0.2}, {'delay': 3}],
                         ids=lambda p: ', '.join(f'{k} {v:g}' for k, v in p.items()) or 'nominal')
def test_offset_ism_holds_the_circle_on_a_stick_slip_base(plant):
    err, _ = circle_errors(plant=plant)
    last = err[-501:]  # the last 10 s
    assert np.percentile(last, 95) <= 0.02 and np.ptp(last) <= 0.02


def test_without_the_turn_damping_the_loop_locks_into_the_stick_slip_cycle():
    # The Routh condition of doc/offset_ism.md: with no damping the slipping base is stable
    # under the law's heading rate a = 2.5 1/s only if a < c / (g J) = 0.33 1/s.
    err, _ = circle_errors(overrides={'kinematic.ism_turn_damping': 0.0})
    last = err[-501:]
    assert np.percentile(last, 95) > 0.05 and np.ptp(last) > 0.05


def _inner_loop_peak(gain, dt, delay, lag, filter_tau, steps=3000):
    """The turn damping's inner loop as a recursion (no polynomial): |omega| late / early."""
    p = math.exp(-dt / lag)
    a = 1.0 - math.exp(-dt / filter_tau)
    w, d, prev = 1.0, 0.0, 1.0
    commands = [0.0] * delay
    peak_early = peak_late = 0.0
    for k in range(steps):
        d += a * ((w - prev) / dt - d)     # the filtered difference of kinematic_step
        prev = w
        commands.append(-gain * d)          # g tau_a: the base's turn gain times the damping
        w = p * w + (1.0 - p) * commands.pop(0)
        if k < 200:
            peak_early = max(peak_early, abs(w))
        elif k > steps - 200:
            peak_late = max(peak_late, abs(w))
    return peak_late / peak_early


@pytest.mark.parametrize('delay, lag, filter_tau', [(1, 0.1, 0.1), (1, 0.1, 0.02),
                                                    (2, 0.07, 0.05), (0, 0.05, 0.1)])
def test_the_turn_damping_bound_is_where_the_inner_loop_turns_unstable(
        delay, lag, filter_tau):
    dt = 0.02
    bound = turn_damping_bound(dt, delay, lag, filter_tau)
    assert turn_damping_stable(0.98 * bound, dt, delay, lag, filter_tau)
    assert not turn_damping_stable(1.02 * bound, dt, delay, lag, filter_tau)
    assert _inner_loop_peak(0.9 * bound, dt, delay, lag, filter_tau) < 1e-3
    assert _inner_loop_peak(1.1 * bound, dt, delay, lag, filter_tau) > 1.0


def test_skid_base_damping_is_within_its_bounds_and_past_the_stick_slip_need():
    cfg = load_config('skid_base.yaml')
    checks = gain_checks(cfg, cfg.scenario.v_r)
    assert all(c.stable for c in checks) and any('ism_turn_damping' in c.name for c in checks)
    # Routh on the slipping test plant: tau_a > a J / k - c / (g k), a = K + lambda + G/delta
    p = cfg.kinematic
    a = p.ism_k + p.ism_lambda + p.g_hat_max / p.delta
    base = StickSlipSkid()
    need = a * base.inertia / base.k - base.c / (base.g * base.k)
    assert p.ism_turn_damping > 1.3 * need


def test_the_study_draws_the_stick_slip_class_and_offset_ism_holds_every_draw():
    """
    ``--base-errors classes`` draws the turn's breakaway (base model F) with the other classes.

    Every draw on the circle: the true error over the last 10 s at most 2 cm at p95 and
    peak to peak (no sustained oscillation), as issue 28's done-when asks.
    """
    from fsmc_ros.core.batch import simulate_batch
    from fsmc_ros.studies.study import draw_samples, study_setup
    config = load_config('skid_base.yaml', {'kinematic.law': 'offset_ism'})
    base, ranges = study_setup(config, ['offset_ism'], None, None, 'circle', 'consistent',
                               None, base_errors=True)
    samples = draw_samples(40, 3, base, ranges)
    brk, kin = samples.spec.omega_breakaway, samples.spec.omega_kinetic
    assert brk.max() > 0.1 and np.all(kin <= brk) and np.all(kin >= 0.3 * brk)
    res = simulate_batch(base, samples.spec, record=('x_r', 'y_r', 'x_true', 'y_true'))
    d = res.data
    last = d['t'] >= d['t'][-1] - 10.0
    err = np.hypot(d['x_true'][last] - d['x_r'][last], d['y_true'][last] - d['y_r'][last])
    assert np.all(np.percentile(err, 95, axis=0) <= 0.02), np.percentile(err, 95, axis=0)
    assert np.all(np.ptp(err, axis=0) <= 0.02), np.ptp(err, axis=0)
