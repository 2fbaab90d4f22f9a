"""
User cache directory of the package: the numba compile cache and the fuzzy control surface.

``~/.cache/fsmc_ros`` (``$XDG_CACHE_HOME/fsmc_ros`` when set); the numba cache is
``$NUMBA_CACHE_DIR`` when set, else ``<cache>/numba``. A directory that cannot be created or
written is not an error: the callers then compute in memory.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path
from collections.abc import Iterable

import numpy as np

from fsmc_ros import __version__


def cache_root() -> Path:
    """Return the package's user cache directory (not created)."""
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(base) / 'fsmc_ros'


def numba_cache_dir() -> Path:
    """Return the numba cache directory: ``$NUMBA_CACHE_DIR`` or ``<cache root>/numba``."""
    env = os.environ.get('NUMBA_CACHE_DIR')
    return Path(env) if env else cache_root() / 'numba'


def writable_dir(path: Path) -> bool:
    """Create ``path`` if needed and check that a file can be written in it."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError:
        return False
    return True


def digest(parts: Iterable[str]) -> str:
    """Return a short hex digest of the strings ``parts`` and the package version."""
    h = hashlib.sha256(__version__.encode())
    for part in parts:
        h.update(b'\0' + part.encode())
    return h.hexdigest()[:20]


def load_array(name: str) -> np.ndarray | None:
    """Return the cached array ``<cache root>/<name>.npy``, or None (missing or unreadable)."""
    path = cache_root() / f'{name}.npy'
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError):
        return None


def store_array(name: str, array: np.ndarray) -> bool:
    """Write ``array`` atomically to the cache; return False when the cache is unwritable."""
    path = cache_root() / f'{name}.npy'
    if not writable_dir(path.parent):
        return False
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix='.npy.tmp')
        with os.fdopen(fd, 'wb') as f:
            np.save(f, array, allow_pickle=False)
        os.replace(tmp, path)
    except OSError:
        return False
    return True
