"""Shared test set-up: keep DDS on loopback and give this run its own domain."""

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# DDS must never leave loopback; set before anything imports rclpy.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(90 + os.getpid() % 10))
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
