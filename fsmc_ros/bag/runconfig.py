"""
The run's configuration as an MCAP Metadata record, so that a bag carries its run.

``fsmc sim --out``, the recorder (``run_config:=true``) and ``fsmc bringup --record`` add
one Metadata record named :data:`RECORD` with the package version, the kinematic law, the
reference form and the trajectory as plain strings (for any MCAP viewer), and every
parameter of the ``Config`` as JSON under ``parameters`` (floats exact, ``Infinity`` for
inf). ``fsmc analyze`` takes the disturbance window and the threshold from it.
"""

from __future__ import annotations

import json
from typing import Any
from collections.abc import Mapping

from fsmc_ros import __version__
from fsmc_ros.core.config import Config, ConfigError, config_from_flat, flatten

from .errors import BagError

RECORD = 'fsmc_ros'
MAX_PARAMETERS_BYTES = 1 << 20  # a config is a few kB of JSON


def config_record(config: Config) -> dict[str, str]:
    """Return the Metadata record items of a run's config."""
    return {
        'package_version': __version__,
        'law': str(config.kinematic.law),
        'reference': str(config.scenario.reference),
        'trajectory': str(config.scenario.trajectory),
        'parameters': json.dumps(flatten(config), sort_keys=True),
    }


def config_from_record(items: Mapping[str, Any], where: str = 'bag') -> Config:
    """Rebuild the Config of a record; parameters this version does not know are ignored."""
    text = items.get('parameters', '')
    if not isinstance(text, str) or len(text) > MAX_PARAMETERS_BYTES:
        raise BagError(f'{where}: {RECORD} metadata record without usable parameters')
    try:
        flat = json.loads(text)
        if not isinstance(flat, dict):
            raise ValueError('not a mapping')
        known = flatten(Config())
        return config_from_flat({k: v for k, v in flat.items() if k in known})
    except (ValueError, RecursionError, ConfigError) as exc:
        message = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise BagError(f'{where}: bad {RECORD} metadata record ({message})') from None


def bag_config(reader: Any) -> Config | None:
    """Return the Config recorded in an open bag, None when it has no such record."""
    items = reader.metadata_record(RECORD)
    if items is None:
        return None
    return config_from_record(items, str(reader.path))
