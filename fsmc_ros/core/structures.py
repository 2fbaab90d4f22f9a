"""
The base model's structures that ``fsmc identify`` fits and chooses between (by name).

Kept apart from :mod:`fsmc_ros.core.identify` (which loads the compiled replay): the
command line lists them without loading a compiler.
"""

# The structures, each as (second order, breakaway, drift, turn lag: a skid steer speeds up
# more slowly while it turns, base.v_lag_per_turn); the one it starts from.
STRUCTURES = {
    'first_order': (False, False, False, False),
    'second_order': (True, False, False, False),
    'first_order+breakaway': (False, True, False, False),
    'first_order+drift': (False, False, True, False),
    'first_order+breakaway+drift': (False, True, True, False),
    'second_order+breakaway': (True, True, False, False),
    'second_order+drift': (True, False, True, False),
    'second_order+breakaway+drift': (True, True, True, False),
    'first_order+turn_lag': (False, False, False, True),
    'second_order+turn_lag': (True, False, False, True),
    'second_order+turn_lag+breakaway': (True, True, False, True),
}
PARENT = {'second_order': 'first_order', 'first_order+breakaway': 'first_order',
          'first_order+drift': 'first_order',
          'first_order+breakaway+drift': 'first_order+breakaway',
          'second_order+breakaway': 'second_order', 'second_order+drift': 'second_order',
          'second_order+breakaway+drift': 'second_order+breakaway',
          'first_order+turn_lag': 'first_order',
          'second_order+turn_lag': 'second_order',
          'second_order+turn_lag+breakaway': 'second_order+turn_lag'}
# What /odom being wheel odometry leaves identifiable: the wheels' dynamics and the delay.
WHEEL_STRUCTURES = ('first_order', 'second_order')
