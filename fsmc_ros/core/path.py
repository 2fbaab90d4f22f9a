"""
Routes: waypoints, a C2 curve through them, a speed profile within the limits.

Waypoints come from a file or a planner; the result is the time reference of the whole
route (DESIGN.md §8, doc/paths.md).

Pipeline:

1. :func:`load_waypoints` (CSV or YAML file) or :func:`waypoints_from_arrays` (a planner's
   nav_msgs/Path, converted by the node) check the input and merge repeated points.
2. :func:`parameterize` splits the route at cusps (a turn sharper than ``path.cusp_angle``),
   fits one C2 cubic spline per drive segment over the chord-length parameter u (scipy's
   ``CubicSpline``, natural ends: zero curvature where it starts and stops), samples it
   densely, integrates the arc length s(u), and computes the speed profile v(s) on the
   samples: a cap from v_cruise (or the file's v), v_max, omega_max / |kappa|, the wheel
   speed limit R_a w_max / (1 + L |kappa|), sqrt(a_lat / |kappa|) and
   sqrt(alpha_max / (2 |dkappa/ds|)), then a forward pass (acceleration) and a backward
   pass (deceleration) on w = v^2, which is piecewise linear in s: the acceleration is
   constant between samples, and each pass is one cumulative minimum (no Python loop).
3. The result, :class:`PathReference`, has the interface of
   :class:`~fsmc_ros.core.trajectory.Trajectory`: ``evaluate(t)`` gives a
   :class:`~fsmc_ros.core.trajectory.Reference` with theta_r the curve's tangent,
   v_r = ds/dt, omega_r = kappa v_r, v_r_dot = dv/dt, omega_r_dot = dkappa/ds v_r^2 +
   kappa v_r_dot. Between drive segments, and before the first or after the last where a
   start or goal yaw is given, the reference turns in place (v_r = 0, a trapezoid in
   omega_r). After the end it holds the goal with v_r = omega_r = 0.

Angular acceleration: |omega_r_dot| <= |dkappa/ds| v^2 + |kappa| |v_dot|, each term given
half of the budget, so the sum is within it.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from pathlib import Path as FilePath
from typing import Any, TYPE_CHECKING

import numpy as np

from fsmc_ros.core.mathlib import wrap_angle
from fsmc_ros.core.params import Config, ConfigError, LimitParams, PathParams, RobotParams
from fsmc_ros.core.trajectory import Reference

if TYPE_CHECKING:  # scipy.interpolate costs ~0.25 s to import: only where a path is fitted
    from scipy.interpolate import CubicSpline

MERGE_DISTANCE = 1e-3   # [m] consecutive waypoints closer than this are one point
MAX_FILE_BYTES = 32 << 20  # a waypoint file of 1e6 rows is about 30 MB
MAX_WAYPOINTS = 1_000_000
MIN_SAMPLES_PER_SPAN = 4   # curve samples between two waypoints, at least
MAX_SAMPLES = 200_000      # dense samples of a drive segment, about
SAMPLE_SPACING = 0.02      # [m] target spacing of the dense samples
_TINY = 1e-12
CSV_COLUMNS = ('x', 'y', 'yaw', 'v')


class PathError(ConfigError):
    """A route that cannot be followed; the message names the problem and the source."""


@dataclasses.dataclass(frozen=True)
class Waypoints:
    """
    Checked waypoints in the odometry frame, repeated points merged.

    ``yaw`` [rad] and ``v`` [m/s] hold NaN where not given. Only the first yaw (initial
    turn in place) and the last (goal heading) are used; v caps the cruise speed.
    """

    xy: np.ndarray        # (N, 2) [m]
    yaw: np.ndarray       # (N,) [rad]
    v: np.ndarray         # (N,) [m/s]
    frame_id: str
    source: str = 'path'

    @property
    def goal_yaw(self) -> float | None:
        """Heading required at the goal [rad], or None when the route gives none."""
        return float(self.yaw[-1]) if math.isfinite(self.yaw[-1]) else None

    @property
    def start_yaw(self) -> float | None:
        """Heading given at the first waypoint [rad], or None."""
        return float(self.yaw[0]) if math.isfinite(self.yaw[0]) else None


def _same_frame(a: str, b: str) -> bool:
    return a.strip().lstrip('/') == b.strip().lstrip('/')


def waypoints_from_arrays(xy: Any, yaw: Any = None, v: Any = None, frame_id: str = 'odom',
                          odom_frame: str = 'odom', source: str = 'path') -> Waypoints:
    """
    Check waypoints given as arrays and merge repeated points.

    ``xy`` is (N, 2) [m]; ``yaw`` [rad] and ``v`` [m/s] are (N,) with NaN where not given,
    or None. An empty ``frame_id`` counts as the odometry frame (publishers often leave it
    empty); any other frame than ``odom_frame`` is refused (there is no TF in the pip world).
    Raises :class:`PathError`.
    """
    if frame_id and not _same_frame(frame_id, odom_frame):
        raise PathError(f'{source}: frame {frame_id!r} is not the odometry frame '
                        f'{odom_frame!r} (give the route in {odom_frame!r})')
    try:
        pts = np.asarray(xy, dtype=float)
    except (TypeError, ValueError):
        raise PathError(f'{source}: waypoints must be numbers') from None
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise PathError(f'{source}: expected N x 2 waypoints (x, y), got shape {pts.shape}')
    n = len(pts)
    if n > MAX_WAYPOINTS:
        raise PathError(f'{source}: more than {MAX_WAYPOINTS} waypoints')
    extra = []
    for name, arr in (('yaw', yaw), ('v', v)):
        if arr is None:
            extra.append(np.full(n, np.nan))
            continue
        a = np.asarray(arr, dtype=float).reshape(-1)
        if len(a) != n:
            raise PathError(f'{source}: {len(a)} {name} values for {n} waypoints')
        extra.append(a)
    yaw_a, v_a = extra
    bad = ~np.isfinite(pts).all(axis=1)
    if bad.any():
        raise PathError(f'{source}: waypoint {int(np.argmax(bad))} is not finite '
                        f'({pts[int(np.argmax(bad))].tolist()})')
    for name, a in (('yaw', yaw_a), ('v', v_a)):
        inf = np.isinf(a)
        if inf.any():
            raise PathError(f'{source}: {name} of waypoint {int(np.argmax(inf))} is infinite')
    nonpos = v_a <= 0.0
    if nonpos.any():
        i = int(np.argmax(nonpos))
        raise PathError(f'{source}: v of waypoint {i} is {float(v_a[i])!r}: must be > 0 m/s')
    if n == 0:
        raise PathError(f'{source}: no waypoints (a route needs at least two distinct points)')
    step = np.hypot(*np.diff(pts, axis=0).T) if n > 1 else np.zeros(0)
    if (step >= MERGE_DISTANCE).all():
        keep = list(range(n))
    else:
        keep = [0]
        for i in range(1, n):
            if math.hypot(*(pts[i] - pts[keep[-1]])) >= MERGE_DISTANCE:
                keep.append(i)
            else:
                # a merged point keeps its first position, the latest yaw and the lower v
                j = keep[-1]
                if math.isfinite(yaw_a[i]):
                    yaw_a[j] = yaw_a[i]
                if math.isfinite(v_a[i]):
                    v_a[j] = v_a[i] if not math.isfinite(v_a[j]) else min(v_a[j], v_a[i])
    idx = np.asarray(keep)
    if len(idx) < 2:
        raise PathError(f'{source}: fewer than two distinct points (points closer than '
                        f'{MERGE_DISTANCE} m are one)')
    return Waypoints(pts[idx].copy(), yaw_a[idx].copy(), v_a[idx].copy(),
                     frame_id or odom_frame, source)


def _parse_csv(text: str, source: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith('#')]
    if not lines:
        raise PathError(f'{source}: empty file (expected a header x,y[,yaw][,v])')
    rows = list(csv.reader(io.StringIO('\n'.join(lines))))
    header = [h.strip().lower() for h in rows[0]]
    for h in header:
        if h not in CSV_COLUMNS:
            raise PathError(f'{source}: unknown column {h!r} in the header (expected x, y '
                            'and optionally yaw [rad], v [m/s])')
    if len(set(header)) != len(header):
        raise PathError(f'{source}: a column appears twice in the header')
    if 'x' not in header or 'y' not in header:
        raise PathError(f'{source}: the header must name the columns x and y '
                        f'(got {",".join(header)})')
    cols = {name: np.full(len(rows) - 1, np.nan) for name in CSV_COLUMNS}
    for r, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise PathError(f'{source}: row {r}: {len(row)} fields, the header has '
                            f'{len(header)}')
        for name, cell in zip(header, row):
            cell = cell.strip()
            if not cell and name in ('yaw', 'v'):
                continue
            try:
                value = float(cell)
            except ValueError:
                raise PathError(f'{source}: row {r}: {name} = {cell[:40]!r} is not a '
                                'number') from None
            if not math.isfinite(value):
                raise PathError(f'{source}: row {r}: {name} = {cell!r} is not finite')
            cols[name][r - 2] = value
    return np.column_stack([cols['x'], cols['y']]), cols['yaw'], cols['v']


def _parse_yaml(text: str, source: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, str]:
    import yaml
    loader = getattr(yaml, 'CSafeLoader', None) or yaml.SafeLoader
    try:
        data = yaml.load(text, Loader=loader)  # noqa: S506 - a safe loader
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        raise PathError(f'{source}: malformed YAML{where}') from None
    except (RecursionError, ValueError):
        raise PathError(f'{source}: malformed YAML') from None
    if not isinstance(data, dict) or 'waypoints' not in data:
        raise PathError(f'{source}: expected a mapping with frame_id and waypoints: '
                        '[[x, y], ...]')
    frame = data.get('frame_id', '')
    if not isinstance(frame, str):
        raise PathError(f'{source}: frame_id must be a string, got {frame!r}')
    wps = data['waypoints']
    if not isinstance(wps, list):
        raise PathError(f'{source}: waypoints must be a list of [x, y] (or [x, y, yaw], '
                        '[x, y, yaw, v])')
    n = len(wps)
    xy = np.full((n, 2), np.nan)
    yaw = np.full(n, np.nan)
    v = np.full(n, np.nan)
    for i, w in enumerate(wps):
        if isinstance(w, dict):
            unknown = set(w) - set(CSV_COLUMNS)
            if unknown or 'x' not in w or 'y' not in w:
                raise PathError(f'{source}: waypoint {i}: expected keys x, y (yaw, v '
                                f'optional), got {sorted(map(str, w))}')
            vals = [w.get(k) for k in CSV_COLUMNS]
        elif isinstance(w, list) and 2 <= len(w) <= 4:
            vals = list(w) + [None] * (4 - len(w))
        else:
            raise PathError(f'{source}: waypoint {i}: expected [x, y], [x, y, yaw] or '
                            f'[x, y, yaw, v], got {str(w)[:60]}')
        for k, (name, val) in enumerate(zip(CSV_COLUMNS, vals)):
            if val is None and k >= 2:
                continue
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                raise PathError(f'{source}: waypoint {i}: {name} = {str(val)[:40]!r} is not '
                                'a number')
            if not math.isfinite(float(val)):
                raise PathError(f'{source}: waypoint {i}: {name} = {val!r} is not finite')
        xy[i] = (float(vals[0]), float(vals[1]))
        if vals[2] is not None:
            yaw[i] = float(vals[2])
        if vals[3] is not None:
            v[i] = float(vals[3])
    return xy, yaw, v, frame


def load_waypoints(file: str | FilePath, odom_frame: str = 'odom') -> Waypoints:
    """
    Read a waypoint file: CSV (``.csv``, header ``x,y[,yaw][,v]``) or YAML.

    YAML: ``frame_id: odom`` and ``waypoints: [[x, y], ...]`` (or ``[x, y, yaw]``,
    ``[x, y, yaw, v]``, or mappings with those keys). A CSV file is in the odometry frame.
    Raises :class:`PathError` with a one-line message naming the file.
    """
    path = FilePath(file)
    source = str(path)
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            raise PathError(f'{source}: larger than {MAX_FILE_BYTES} bytes')
        text = path.read_text(encoding='utf-8')
    except FileNotFoundError:
        raise PathError(f'{source}: no such waypoint file') from None
    except UnicodeDecodeError:
        raise PathError(f'{source}: cannot read: not UTF-8 text') from None
    except OSError as exc:
        raise PathError(f'{source}: cannot read: {exc.__class__.__name__}') from None
    if path.suffix.lower() == '.csv':
        xy, yaw, v = _parse_csv(text, source)
        frame = odom_frame
    elif path.suffix.lower() in ('.yaml', '.yml'):
        xy, yaw, v, frame = _parse_yaml(text, source)
    else:
        raise PathError(f'{source}: unknown waypoint file type {path.suffix!r} (expected '
                        '.csv, .yaml or .yml)')
    return waypoints_from_arrays(xy, yaw, v, frame, odom_frame, source)


def split_at_cusps(xy: np.ndarray, cusp_angle: float) -> list[tuple[int, int]]:
    """
    Index ranges [i0, i1] (inclusive) of the drive segments between cusps.

    A cusp is an interior waypoint where the direction of the polyline turns by more than
    ``cusp_angle`` [rad]; it ends one segment and starts the next.
    """
    d = np.diff(xy, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs(wrap_angle(np.diff(heading)))
    cusps = (np.flatnonzero(turn > cusp_angle) + 1).tolist()
    bounds = [0] + cusps + [len(xy) - 1]
    return list(zip(bounds[:-1], bounds[1:]))


@dataclasses.dataclass
class _Drive:
    """One drive segment: spline r(u), dense samples, speed profile (constant a between)."""

    spline: CubicSpline
    u: np.ndarray        # samples of the chord-length parameter [m]
    s: np.ndarray        # arc length at the samples [m]
    v: np.ndarray        # speed at the samples [m/s]
    a: np.ndarray        # acceleration on each sample span [m/s^2]
    t: np.ndarray        # time at the samples, from the start of the segment [s]
    theta: np.ndarray    # unwrapped tangent heading at the samples [rad]
    kappa: np.ndarray    # curvature at the samples [1/m]
    du_ds: np.ndarray    # 1 / |r'(u)| at the samples
    t0: float = 0.0      # start time [s]

    @property
    def duration(self) -> float:
        """Time to drive the segment [s]."""
        return float(self.t[-1])


@dataclasses.dataclass
class _Turn:
    """A turn in place from theta0 by delta [rad]: trapezoid (or triangle) in omega."""

    x: float
    y: float
    theta0: float
    delta: float
    omega_peak: float    # [rad/s]
    accel: float         # [rad/s^2]
    t_ramp: float        # [s]
    t_cruise: float      # [s]
    t0: float = 0.0

    @property
    def duration(self) -> float:
        """Time of the turn [s]."""
        return 2.0 * self.t_ramp + self.t_cruise


def _make_turn(x: float, y: float, theta0: float, delta: float, rate: float,
               accel: float) -> _Turn:
    mag = abs(delta)
    if mag <= rate * rate / accel:  # triangle: never reaches the rate
        t_ramp = math.sqrt(mag / accel)
        return _Turn(x, y, theta0, delta, accel * t_ramp, accel, t_ramp, 0.0)
    t_ramp = rate / accel
    return _Turn(x, y, theta0, delta, rate, accel, t_ramp, (mag - rate * t_ramp) / rate)


def _turn_eval(turn: _Turn, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heading offset [rad], omega [rad/s], omega_dot [rad/s^2] at local times tau."""
    a, w, tr, tc = turn.accel, turn.omega_peak, turn.t_ramp, turn.t_cruise
    sgn = 1.0 if turn.delta >= 0.0 else -1.0
    tau = np.clip(tau, 0.0, turn.duration)
    t2 = tr + tc
    ang = np.where(tau < tr, 0.5 * a * tau * tau,
                   np.where(tau < t2, 0.5 * a * tr * tr + w * (tau - tr),
                            abs(turn.delta) - 0.5 * a * (turn.duration - tau) ** 2))
    om = np.where(tau < tr, a * tau, np.where(tau < t2, w, a * (turn.duration - tau)))
    om_dot = np.where(tau < tr, a, np.where(tau < t2, 0.0, -a))
    return sgn * ang, sgn * om, sgn * om_dot


@dataclasses.dataclass(frozen=True)
class ProfileLimits:
    """The limits a path reference keeps to (already scaled by path.limit_fraction)."""

    v_cruise: float          # [m/s]
    v_max: float             # [m/s]
    omega_max: float         # [rad/s]
    wheel_speed_max: float   # [rad/s]
    accel: float             # tangential [m/s^2]
    lateral_accel: float     # [m/s^2]
    angular_accel: float     # [rad/s^2]
    turn_rate: float         # turn in place [rad/s]
    wheel_radius: float      # R_a [m]
    half_track: float        # L [m]

    @staticmethod
    def from_params(path: PathParams, limits: LimitParams, robot: RobotParams,
                    v_cruise: float) -> ProfileLimits:
        """Combine path.*, limit_fraction * limits.* and the robot's R_a, L."""
        f = path.limit_fraction
        if not v_cruise > 0.0 or not math.isfinite(v_cruise):
            raise PathError(f'path.v_cruise = {v_cruise!r}: the cruise speed must be > 0 '
                            '(0 takes scenario.v_r, which is 0 too)')
        wheel = f * limits.wheel_speed_max
        return ProfileLimits(
            v_cruise=v_cruise, v_max=f * limits.v_max, omega_max=f * limits.omega_max,
            wheel_speed_max=wheel, accel=min(path.accel_max, f * limits.accel_v_max),
            lateral_accel=path.lateral_accel_max,
            angular_accel=min(path.angular_accel_max, f * limits.accel_omega_max),
            turn_rate=min(path.turn_rate_max, f * limits.omega_max,
                          wheel * robot.wheel_radius / robot.half_track),
            wheel_radius=robot.wheel_radius, half_track=robot.half_track)


def _dense_u(u: np.ndarray) -> np.ndarray:
    """Sample the chord parameter: k per waypoint span, at least MIN_SAMPLES_PER_SPAN."""
    spans = len(u) - 1
    length = float(u[-1])
    k = max(MIN_SAMPLES_PER_SPAN, int(math.ceil(length / SAMPLE_SPACING / spans)))
    k = min(k, max(MIN_SAMPLES_PER_SPAN, MAX_SAMPLES // spans))
    frac = np.arange(k) / k
    dense = (u[:-1, None] + np.diff(u)[:, None] * frac[None, :]).reshape(-1)
    return np.append(dense, u[-1])


def _curvature(d1: np.ndarray, d2: np.ndarray, d3: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """|r'|, kappa [1/m] and dkappa/ds [1/m^2] from the u-derivatives of r(u)."""
    speed = np.hypot(d1[:, 0], d1[:, 1])
    sp = np.maximum(speed, _TINY)
    cross = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    dot = d1[:, 0] * d2[:, 0] + d1[:, 1] * d2[:, 1]
    cross3 = d1[:, 0] * d3[:, 1] - d1[:, 1] * d3[:, 0]
    kappa = cross / sp ** 3
    dkappa_du = cross3 / sp ** 3 - 3.0 * cross * dot / sp ** 5
    return speed, kappa, dkappa_du / sp


def _passes(w_cap: np.ndarray, ds: np.ndarray, accel: np.ndarray, w_start: float,
            w_end: float) -> np.ndarray:
    """
    Forward then backward pass on w = v^2 [m^2/s^2]: w_{i+1} <= w_i + 2 a_i ds_i and back.

    With c_i = 2 a_i ds_i and P_i = sum_{j<i} c_j, the forward recursion
    w_i = min(W_i, w_{i-1} + c_{i-1}) is w_i = P_i + min_{j<=i} (W_j - P_j): a cumulative
    minimum. The backward pass is the same on the reversed arrays.
    """
    w = w_cap.copy()
    w[0] = min(w[0], w_start)
    w[-1] = min(w[-1], w_end)
    c = 2.0 * accel * ds
    p = np.concatenate(([0.0], np.cumsum(c)))
    w = p + np.minimum.accumulate(w - p)
    q = np.concatenate(([0.0], np.cumsum(c[::-1])))
    wr = w[::-1]
    w = np.maximum((q + np.minimum.accumulate(wr - q))[::-1], 0.0)
    if w_end == 0.0:
        w[-1] = 0.0  # exactly at rest, not a rounding residue of the cumulative sums
    return w


def _drive_segment(xy: np.ndarray, v_pts: np.ndarray, lim: ProfileLimits,
                   v_start: float, tangent0: float | None = None) -> _Drive:
    """
    Spline, samples and speed profile of one drive segment (waypoints xy, caps v_pts).

    ``tangent0`` [rad]: the curve leaves the first waypoint along this heading (a clamped
    first derivative there instead of the natural end), for a plan taken over from a moving
    reference.
    """
    chord = np.hypot(*np.diff(xy, axis=0).T)
    u_knots = np.concatenate(([0.0], np.cumsum(chord)))
    bc: Any = 'natural'
    if tangent0 is not None:
        # u is the chord length, so |r'(u)| is about 1: a unit tangent keeps it so
        bc = ((1, np.array([math.cos(tangent0), math.sin(tangent0)])), (2, np.zeros(2)))
    from scipy.interpolate import CubicSpline
    spline = CubicSpline(u_knots, xy, axis=0, bc_type=bc)
    u = _dense_u(u_knots)
    d1, d2, d3 = spline(u, 1), spline(u, 2), spline(u, 3)
    speed_u, kappa, kappa_s = _curvature(d1, d2, d3)
    if speed_u.min() < 1e-6 * max(1.0, float(u[-1])):
        raise PathError('the curve through the waypoints stops and reverses (zero tangent); '
                        'lower path.cusp_angle to turn in place there')
    s = np.concatenate(([0.0], np.cumsum(0.5 * (speed_u[1:] + speed_u[:-1]) * np.diff(u))))
    ds = np.diff(s)
    # The caps at a sample use the larger |kappa| of its two spans, so that w (linear in s
    # between samples) stays within them over the spans as well.
    ak = np.abs(kappa)
    ak = np.maximum(ak, np.maximum(np.concatenate(([0.0], ak[:-1])),
                                   np.concatenate((ak[1:], [0.0]))))
    aks = np.abs(kappa_s)
    aks = np.maximum(aks, np.maximum(np.concatenate(([0.0], aks[:-1])),
                                     np.concatenate((aks[1:], [0.0]))))
    v_cap = np.full_like(s, lim.v_cruise)
    if np.isfinite(v_pts).any():  # linear in u between waypoints; no v: the cruise speed
        filled = np.where(np.isfinite(v_pts), v_pts, lim.v_cruise)
        v_cap = np.minimum(v_cap, np.interp(u, u_knots, filled))
    v_cap = np.minimum(v_cap, lim.v_max)
    with np.errstate(divide='ignore'):
        v_cap = np.minimum(v_cap, lim.omega_max / ak)
        v_cap = np.minimum(v_cap, lim.wheel_speed_max * lim.wheel_radius
                           / (1.0 + lim.half_track * ak))
        w_cap = np.minimum(v_cap * v_cap, lim.lateral_accel / ak)
        w_cap = np.minimum(w_cap, 0.5 * lim.angular_accel / aks)
        ak_span = np.maximum(ak[1:], ak[:-1])
        accel = np.minimum(lim.accel, 0.5 * lim.angular_accel / ak_span)
    w = _passes(w_cap, ds, accel, v_start * v_start, 0.0)
    v = np.sqrt(w)
    a = np.diff(w) / (2.0 * ds)
    vsum = v[1:] + v[:-1]
    if (vsum <= 0.0).any():
        raise PathError('the speed profile is zero inside a segment (curvature too high)')
    t = np.concatenate(([0.0], np.cumsum(2.0 * ds / vsum)))
    theta = np.unwrap(np.arctan2(d1[:, 1], d1[:, 0]))
    return _Drive(spline, u, s, v, a, t, theta, kappa, 1.0 / speed_u)


class PathReference:
    """
    Time reference of a route; the interface of :class:`~fsmc_ros.core.trajectory.Trajectory`.

    Attributes: ``duration`` [s] (when the reference stops at the goal), ``goal``
    (x [m], y [m]), ``goal_yaw`` [rad] or None, ``length`` [m] (arc length driven),
    ``waypoints``, ``polyline()`` (dense (M, 2) samples of the curve, for cross-track
    errors and drawing).
    """

    name = 'path'
    form = 'consistent'

    def __init__(self, waypoints: Waypoints, pieces: list[Any]) -> None:
        self.waypoints = waypoints
        self.pieces = pieces
        t = 0.0
        for p in pieces:
            p.t0 = t
            t += p.duration
        self.duration = t
        self._starts = np.array([p.t0 for p in pieces])
        self.length = float(sum(p.s[-1] for p in pieces if isinstance(p, _Drive)))
        end = self.evaluate(np.array([t]))
        self.goal = (float(end.x_r[0]), float(end.y_r[0]))
        self.goal_yaw = waypoints.goal_yaw
        self._end_theta = float(end.theta_r[0])

    def polyline(self) -> np.ndarray:
        """Dense samples of the curve (M, 2) [m], every drive segment in order."""
        parts = [p.spline(p.u) for p in self.pieces if isinstance(p, _Drive)]
        return np.concatenate(parts, axis=0)

    def evaluate(self, t: Any) -> Reference:
        """Evaluate the reference at time t [s] (float or array); holds the ends outside."""
        scalar = not isinstance(t, np.ndarray)
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        out = [np.zeros_like(tt) for _ in range(7)]
        which = np.clip(np.searchsorted(self._starts, tt, side='right') - 1, 0,
                        len(self.pieces) - 1)
        for k, piece in enumerate(self.pieces):
            m = which == k
            if not m.any():
                continue
            tau = tt[m] - piece.t0
            vals = (_drive_eval(piece, tau) if isinstance(piece, _Drive)
                    else _turn_piece_eval(piece, tau))
            for o, val in zip(out, vals):
                o[m] = val
        if len(self.pieces) and hasattr(self, 'goal'):
            held = tt >= self.duration  # exactly at rest on the goal
            if held.any():
                for o, val in zip(out, (self.goal[0], self.goal[1], self._end_theta)):
                    o[held] = val
                for o in out[3:]:
                    o[held] = 0.0
        if scalar:
            return Reference(*(float(o[0]) for o in out))
        return Reference(*out)

    def initial_pose(self, offsets: tuple[float, float, float]) -> tuple[float, float, float]:
        """Robot pose at t = 0: reference pose minus the world-frame offsets."""
        ref = self.evaluate(0.0)
        return (ref.x_r - offsets[0], ref.y_r - offsets[1], ref.theta_r - offsets[2])

    def describe(self) -> str:
        """One line naming the route, its length and duration."""
        return (f'path {self.waypoints.source} ({len(self.waypoints.xy)} waypoints, '
                f'{self.length:.2f} m, {self.duration:.2f} s)')


def _drive_eval(d: _Drive, tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """Return (x, y, theta, v, omega, v_dot, omega_dot) of a drive segment at tau [s]."""
    n = len(d.t) - 1
    tau = np.clip(tau, 0.0, d.duration)
    i = np.clip(np.searchsorted(d.t, tau, side='right') - 1, 0, n - 1)
    h = tau - d.t[i]
    a = d.a[i]
    v = np.maximum(d.v[i] + a * h, 0.0)
    s = np.minimum(d.s[i] + d.v[i] * h + 0.5 * a * h * h, d.s[i + 1])
    # u(s): cubic Hermite with du/ds = 1/|r'(u)| at the samples, so that |dr/dt| = v to
    # O(h^4) in the sample spacing h (a linear u(s) would be off by the change of |r'|)
    hs = d.s[i + 1] - d.s[i]
    x = (s - d.s[i]) / hs
    x2, x3 = x * x, x * x * x
    u = ((2 * x3 - 3 * x2 + 1) * d.u[i] + (x3 - 2 * x2 + x) * hs * d.du_ds[i]
         + (-2 * x3 + 3 * x2) * d.u[i + 1] + (x3 - x2) * hs * d.du_ds[i + 1])
    r = d.spline(u)
    d1, d2, d3 = d.spline(u, 1), d.spline(u, 2), d.spline(u, 3)
    _, kappa, kappa_s = _curvature(d1, d2, d3)
    theta = np.arctan2(d1[:, 1], d1[:, 0])
    theta = theta + 2.0 * math.pi * np.round((d.theta[i] - theta) / (2.0 * math.pi))
    at_end = tau >= d.duration
    a = np.where(at_end, 0.0, a)
    return (r[:, 0], r[:, 1], theta, v, kappa * v, a, kappa_s * v * v + kappa * a)


def _turn_piece_eval(turn: _Turn, tau: np.ndarray) -> tuple[np.ndarray, ...]:
    ang, om, om_dot = _turn_eval(turn, tau)
    zero = np.zeros_like(tau)
    return (zero + turn.x, zero + turn.y, turn.theta0 + ang, zero, om, zero,
            np.where(tau >= turn.duration, 0.0, om_dot))


def parameterize(waypoints: Waypoints, path: PathParams = PathParams(),
                 limits: LimitParams = LimitParams(), robot: RobotParams = RobotParams(),
                 v_cruise: float = 2.0, start_yaw: float | None = None,
                 start_speed: float = 0.0) -> PathReference:
    """
    Time-parameterize a route within the limits; see the module docstring.

    ``start_yaw`` [rad] (default: the first waypoint's yaw, if given) adds a turn in place
    from it to the curve's tangent when ``start_speed`` is 0; ``start_speed`` [m/s] starts
    the profile moving (a new plan taken over from a moving reference), capped by what the
    first segment allows, and then the curve leaves the first waypoint along ``start_yaw``
    (no turn in place: the heading stays continuous). The goal yaw, if given, adds a final
    turn in place. Raises :class:`PathError` (cusp refused, degenerate curve, zero cruise
    speed).
    """
    lim = ProfileLimits.from_params(path, limits, robot, v_cruise)
    xy = waypoints.xy
    segments = split_at_cusps(xy, path.cusp_angle)
    if len(segments) > 1 and path.cusp == 'refuse':
        i = segments[0][1]
        raise PathError(f'{waypoints.source}: the route reverses at waypoint {i} '
                        f'({xy[i].tolist()}) and path.cusp = refuse')
    pieces: list[Any] = []
    heading: float | None = None
    if start_yaw is None:
        start_yaw = waypoints.start_yaw
    moving = start_speed > 0.0 and start_yaw is not None
    for k, (i0, i1) in enumerate(segments):
        drive = _drive_segment(xy[i0:i1 + 1], waypoints.v[i0:i1 + 1], lim,
                               start_speed if k == 0 else 0.0,
                               float(start_yaw) if k == 0 and moving else None)
        first_heading = float(drive.theta[0])
        if k == 0 and start_yaw is not None:
            heading = float(start_yaw)
        if heading is not None:
            delta = float(wrap_angle(first_heading - heading))
            # align the drive's unwrapped heading with the running heading
            shift = heading + delta - first_heading
            drive.theta = drive.theta + shift
            if abs(delta) > 1e-9 and not (k == 0 and moving):
                pieces.append(_make_turn(float(xy[i0, 0]), float(xy[i0, 1]), heading, delta,
                                         lim.turn_rate, lim.angular_accel))
        pieces.append(drive)
        heading = float(drive.theta[-1])
    goal_yaw = waypoints.goal_yaw
    if goal_yaw is not None and heading is not None:
        delta = float(wrap_angle(goal_yaw - heading))
        if abs(delta) > 1e-9:
            pieces.append(_make_turn(float(xy[-1, 0]), float(xy[-1, 1]), heading, delta,
                                     lim.turn_rate, lim.angular_accel))
    return PathReference(waypoints, pieces)


def path_reference_from_config(waypoints: Waypoints, config: Config,
                               start_yaw: float | None = None,
                               start_speed: float = 0.0) -> PathReference:
    """
    Parameterize with a config's path.*, limits, robot; v_cruise 0 -> scenario.v_r.

    The limits are the kinematic controller's (``limits.*``, and with ``plant.model:
    velocity`` the tighter of those and the base's own, ``base.*``).
    """
    from fsmc_ros.core.limits import controller_limits
    v = config.path.v_cruise or config.scenario.v_r
    return parameterize(waypoints, config.path, controller_limits(config), config.robot, v,
                        start_yaw, start_speed)


def polyline_length(polyline: np.ndarray) -> float:
    """Length of a polyline (M, 2) [m]."""
    return float(np.sum(np.hypot(*np.diff(np.asarray(polyline), axis=0).T)))


__all__ = ['PathError', 'PathReference', 'ProfileLimits', 'Waypoints',
           'load_waypoints', 'parameterize', 'path_reference_from_config', 'polyline_length',
           'split_at_cusps', 'waypoints_from_arrays']
