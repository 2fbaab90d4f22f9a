"""The benchmark of fsmc calibrate's offline part reports each step's time and the fits."""

from fsmc_ros.bench.calibrate import bench_calibrate_offline


def test_calibrate_offline_bench_reports_its_steps():
    figures = bench_calibrate_offline(duration=20.0, budget=6, runs=2)
    steps = ('calibrate_identify_s', 'calibrate_tune_s', 'calibrate_predict_s')
    assert all(figures[k] > 0.0 for k in steps)
    assert abs(figures['calibrate_offline_s'] - sum(figures[k] for k in steps)) < 1e-6
    # the model base's own log: identify explains it
    assert figures['calibrate_fit_v_percent'] > 90.0
    assert figures['calibrate_fit_omega_percent'] > 90.0
    assert (figures['calibrate_budget'], figures['calibrate_runs']) == (6, 2)
