"""Check docstrings with ament_pep257."""

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    """No pep257 errors in the package and its launch files."""
    from ament_pep257.main import main
    rc = main(argv=[str(ROOT / 'fsmc_ros'), str(ROOT / 'launch'), str(ROOT / 'setup.py')])
    assert rc == 0, 'Found code style errors / warnings'
