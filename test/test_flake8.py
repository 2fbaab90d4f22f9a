"""Lint with ament_flake8 (the ROS 2 flake8 configuration, 99 columns)."""

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PATHS = [str(ROOT / p) for p in ('fsmc_ros', 'test', 'launch', 'setup.py')]
# In a fresh process: flake8 forks its workers, and a fork of this pytest process (rclpy's
# and numba's threads running) can crash in the child, which left flake8 waiting forever.
LINT = ('import sys\n'
        'from ament_flake8.main import main_with_errors\n'
        'rc, errors = main_with_errors(argv=sys.argv[1:])\n'
        'print("\\n".join(errors))\n'
        'sys.exit(rc)\n')


@pytest.mark.flake8
@pytest.mark.linter
def test_flake8():
    """No flake8 errors in the package, its tests and launch files."""
    out = subprocess.run([sys.executable, '-c', LINT, *PATHS], capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, 'Found code style errors / warnings:\n' + out.stdout[-5000:]
