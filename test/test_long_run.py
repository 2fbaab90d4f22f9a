"""
One-hour lockstep run: no growth of memory or step time, metrics equal to simulate().

Not in the default run (``-m "not long"`` in setup.cfg). The documented command::

    .venv/bin/python -m pytest -m long -s test/test_long_run.py

``scenario.dt`` is 0.01 s (360 000 lockstep steps for 3600 s; at the paper's 1 ms it would
be 3.6 M steps, many hours on a 2-core machine). ``FSMC_LONG_RUN_S`` sets another simulated
duration, e.g. ``FSMC_LONG_RUN_S=120`` for a two-minute check of the same test.
The test samples each node process's RSS and the plant's step count every
``SAMPLE_PERIOD`` s of wall time, and checks: every node's RSS at the end within
``RSS_GROWTH_KB`` of its value after the first quarter; the step rate of the last quarter at
least ``RATE_KEEP`` of the first quarter's; every Table 1 metric equal to ``simulate()``.
"""

import math
import os

import pytest

pytest.importorskip('rclpy')

from fsmc_ros.core.config import load_config  # noqa: E402
from fsmc_ros.core.simulation import simulate  # noqa: E402
from reliability_harness import long_run  # noqa: E402

pytestmark = [pytest.mark.graph, pytest.mark.long]

DURATION = float(os.environ.get('FSMC_LONG_RUN_S', '3600'))   # simulated [s]
DT = 0.01               # [s]
SAMPLE_PERIOD = 5.0     # [s] wall time between samples
RSS_GROWTH_KB = 8192    # allowed RSS growth of a node from the first quarter to the end
RATE_KEEP = 0.7         # last-quarter step rate / first-quarter step rate, at least


def _quarter(items, which):
    n = max(1, len(items) // 4)
    return items[:n] if which == 'first' else items[-n:]


def test_one_hour_lockstep_no_growth_and_equal_to_simulate():
    config = load_config(None, {'scenario.duration': DURATION, 'scenario.dt': DT,
                                'scenario.reference': 'consistent'})
    run = long_run(config, domain_id=221, sample_period=SAMPLE_PERIOD)
    result = run.result
    samples = [s for s in run.samples if s.rss_kb]
    assert len(samples) >= 4, 'too few samples: lengthen the run'
    rates = run.step_rates()
    first, last = _quarter(rates, 'first'), _quarter(rates, 'last')
    rate_first, rate_last = sum(first) / len(first), sum(last) / len(last)
    print(f'\n{DURATION:g} s simulated at dt = {DT:g} s in {result.run_wall_s:.1f} s wall: '
          f'{result.series["t"].size - 1} steps, '
          f'{(result.series["t"].size - 1) / result.run_wall_s:.0f} steps/s overall; '
          f'first quarter {rate_first:.0f} steps/s, last quarter {rate_last:.0f} steps/s')
    tenth = max(1, len(rates) // 10)
    print('  step rate by tenth of the run [steps/s]: ' + ' '.join(
        f'{sum(rates[i:i + tenth]) / len(rates[i:i + tenth]):.0f}'
        for i in range(0, len(rates), tenth)))
    base = samples[max(1, len(samples) // 4) - 1]
    end = samples[-1]
    for name in sorted(end.rss_kb):
        print(f'  {name}: RSS {base.rss_kb[name] / 1024:.1f} MB after the first quarter -> '
              f'{end.rss_kb[name] / 1024:.1f} MB at the end, peak '
              f'{end.hwm_kb[name] / 1024:.1f} MB')
    print(f'  collector (this process, keeps every message by design): '
          f'{end.self_rss_kb / 1024:.1f} MB; its lag behind the plant (steps, sampled '
          f'from the 1 Hz diagnostics): first quarter max '
          f'{max(s.steps - s.received for s in _quarter(samples, "first"))}, last quarter max '
          f'{max(s.steps - s.received for s in _quarter(samples, "last"))}')
    for name in end.rss_kb:
        assert end.rss_kb[name] - base.rss_kb[name] < RSS_GROWTH_KB, name
    assert rate_last >= RATE_KEEP * rate_first, (rate_first, rate_last)
    offline = simulate(config)
    assert result.series['t'].size == offline['t'].size
    expected = offline.metrics()
    for key, value in expected.items():
        got = result.metrics[key]
        if isinstance(value, float) and value is not None and math.isfinite(value):
            assert got == pytest.approx(value, rel=1e-9, abs=1e-9), key
        else:
            assert got == value, key
    assert all(code == 0 for code in result.exit_codes.values()), result.exit_codes
