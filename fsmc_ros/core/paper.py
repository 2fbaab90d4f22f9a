"""
The paper's published figures and scenario constants (Sec. 5 and Table 1).

Kept apart from the parameter defaults (``config/paper.yaml``) because these are facts to
compare against, not settings.
"""

import math

# Table 1 of the paper: (before [s], after [s], mean |x_e| [m], mean |y_e| [m], |theta_e|).
PAPER_TABLE1: dict[str, tuple[float, ...]] = {
    'circle': (2.0, 7.0, 0.1216, 0.0682, 0.0293),
    'sine': (3.0, 7.0, 0.1218, 0.0685, 0.0292),
    'specific': (2.0, 7.0, 0.1893, 0.1315, 0.0282),
}
# Keys of Table 1's rows in the metrics of :mod:`fsmc_ros.core.metrics`, in the same order.
TABLE1_KEYS: tuple[str, ...] = ('convergence_time_before_s', 'convergence_time_after_s',
                                'mean_abs_xe', 'mean_abs_ye', 'mean_abs_theta_e')
# Initial errors of Sec. 5 (x [m], y [m], theta [rad]): the one place that says them
# (scenario.initial_error: auto takes them for these trajectories).
PAPER_INITIAL_ERROR: dict[str, tuple[float, float, float]] = {
    'circle': (2.0, 1.0, math.pi / 6), 'sine': (2.0, 1.0, math.pi / 6),
    'specific': (3.0, 2.0, math.pi / 6),
}
