"""fsmc_ros: fuzzy sliding mode trajectory tracking for differential-drive robots."""

__version__ = '0.1.0'
