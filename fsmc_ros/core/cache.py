"""
User cache directory of the package: the numba compile cache and the fuzzy control surface.

``~/.cache/fsmc_ros`` (``$XDG_CACHE_HOME/fsmc_ros`` when set); the numba cache is
``$NUMBA_CACHE_DIR`` when set, else ``<cache>/numba``. A directory that cannot be created or
written is not an error: the callers then compute in memory.

The *install cache* (:func:`install_cache_root`, ``<sys.prefix>/share/fsmc_ros``) holds
the same files built once at install (``python -m fsmc_ros.core.precompile --install``,
which ``.ci/setup`` runs): a user cache that lacks a file takes the install's
(:func:`seed_from_install`, :func:`load_array`). doc/first_run.md.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from pathlib import Path
from collections.abc import Callable, Iterable, Sequence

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


def install_cache_root() -> Path | None:
    """
    Return the install cache ``<base>/fsmc_ros``, or None when there is none.

    The base is ``$FSMC_INSTALL_CACHE`` when set, else ``<sys.prefix>/share``:
    ``FSMC_INSTALL_CACHE`` plays the role of ``XDG_CACHE_HOME`` for the install's files;
    set empty (or to ``0``), there is no install cache.
    """
    env = os.environ.get('FSMC_INSTALL_CACHE')
    if env is not None and env.strip() in ('', '0'):
        return None
    base = Path(env) if env is not None else Path(sys.prefix) / 'share'
    return base / 'fsmc_ros'


def seed_from_install(relative: Path, target: Path, ready: Callable[[Path], bool],
                      skip: Sequence[str] = (),
                      stale: Callable[[Path], bool] = lambda path: False) -> int:
    """
    Copy the files of ``<install cache>/relative`` that ``target`` lacks; return how many.

    Only when ``ready(source_dir)`` holds; a file ``target`` has is replaced only where
    ``stale(its path)`` says so. Every file is written under a temporary name and renamed
    (two processes seeding at once write the same bytes), files named ``ready-*`` last, so
    that a stamp never precedes what it stamps. Names in ``skip`` are not copied; neither
    is anything when the target is unwritable or the install cache is missing.
    """
    root = install_cache_root()
    if root is None:
        return 0
    source = root / relative
    try:
        if source.resolve() == target.resolve() or not source.is_dir() or not ready(source):
            return 0
        files = sorted((p for p in source.rglob('*') if p.is_file() and p.name not in skip),
                       key=lambda p: (p.name.startswith('ready-'), str(p)))
        copied = 0
        for path in files:
            dest = target / path.relative_to(source)
            if dest.exists() and not stale(dest):
                continue
            dest.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=dest.parent, suffix='.seed.tmp')
            with os.fdopen(fd, 'wb') as out:
                out.write(path.read_bytes())
            os.replace(tmp, dest)
            copied += 1
    except OSError:
        return 0
    return copied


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
    """
    Return the cached array ``<cache root>/<name>.npy``, or None (missing or unreadable).

    A user cache without it reads the install cache's (:func:`install_cache_root`).
    """
    roots = [cache_root(), install_cache_root()]
    for root in roots:
        if root is None:
            continue
        try:
            return np.load(root / f'{name}.npy', allow_pickle=False)
        except (OSError, ValueError, EOFError):
            continue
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
