"""
Whether the compiled loop is ready, and what a command does while it is not.

numba compiles the kernel of :mod:`fsmc_ros.core.kernel` once per install into the user
cache (``<cache>/numba/kernel-<digest>``, :func:`kernel_cache_dir`); a compile takes tens of
seconds, a load from the cache a fraction of one. ``.ci/setup`` compiles every kernel at
install into the install cache, which an empty user cache copies on import
(:func:`seed_from_install`): then nothing below compiles. This module decides, without
importing numba, which loop a command runs (doc/first_run.md):

- a single simulation (:func:`single_run_engine`) runs compiled when its kernel is
  compiled in this process or marked ready in the cache, else interpreted (the same
  source, the same results bit for bit), and a detached, low-priority process compiles
  the kernel for the next runs (:func:`start_background_compile`);
- a batch or a study compiles what it runs, once, in the process that calls it (a study:
  before its worker processes fork, so they inherit it), saying so on stderr first
  (:func:`compiling`).

A kernel is *ready* when its stamp ``ready-<name>`` is in the cache directory: written by
the process that compiled (or loaded) it with the cache writable, holding the numba
install it was compiled with. ``FSMC_ENGINE=compiled`` or ``interpreted`` forces a loop;
``FSMC_BACKGROUND_COMPILE=0`` keeps single runs from starting a background compile. The
compiles themselves: :mod:`fsmc_ros.core.precompile`.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import json
import os
import sys
import time
from pathlib import Path
from typing import Any
from collections.abc import Iterator, Sequence

from fsmc_ros.core import cache as _cache

# The sources compiled into the kernel (fsmc_ros/core/<file>): the cache directory is named
# by their digest, since numba itself checks only the file of the entry point.
SOURCE_FILES = ('mathlib.py', 'laws.py', 'kinematic.py', 'dynamic.py', 'limits.py',
                'plant.py', 'disturbance.py', 'fuzzy.py', 'base.py', 'metric_passes.py',
                'kernel.py')
# The kernels, by the entry point that runs them, and what they are to a user.
KERNELS = {'run_serial': 'single-run', 'run_parallel': 'batch',
           'run_laws_serial': 'study', 'run_laws_parallel': 'study', 'passes': 'metrics',
           'replay_base': 'identification replay'}
# [s] compile times measured on a loaded 2-core machine (2026-12), said until this install
# has measured its own (compile-times.json in the numba cache).
DEFAULT_COMPILE_S = {'run_serial': 20.0, 'run_parallel': 25.0, 'run_laws_serial': 15.0,
                     'run_laws_parallel': 20.0, 'passes': 2.0, 'replay_base': 8.0}
# A cold single run longer than this many steps compiles rather than run interpreted
# (~30 us a step interpreted: ~6 s, the order of a compile).
INTERPRETED_STEPS_MAX = 200_000
# At most this many runs' metrics are computed by the interpreted passes on a cold cache.
INTERPRETED_ROWS_MAX = 8
# A process's one simulation of at most this many steps runs interpreted while numba is not
# imported, even on a warm cache: importing numba and loading the kernel take ~0.4 s (the
# 2-core development VM, 2026-12), ~15 000 interpreted steps (fsmc bench: sim_cold_process_s).
ONE_RUN_STEPS_MAX = 15_000
# A command's metrics over at most this many samples (runs x steps) are computed by the
# passes as written while numba is not imported, even on a warm cache: importing numba and
# loading the compiled passes take ~1.1 s (the 2-core development VM, 2026-12), the passes
# as written ~0.017 ms a sample (10 001 samples: 0.17 s), the same floats.
PASSES_SAMPLES_MAX = 50_000
ENGINES = ('auto', 'compiled', 'interpreted')
LOCK = 'compiling.pid'
LOG = 'background-compile.log'
_NOTED: set[str] = set()
_LOADED: set[str] = set()  # kernels compiled or loaded in this process
_ONE_RUN = [False]  # inside one_run(): this process runs one simulation and its metrics


def kernel_cache_dir() -> Path:
    """Return the kernel's compile cache: ``<numba cache>/kernel-<digest of the sources>``."""
    here = Path(__file__).parent
    text = (here.joinpath(name).read_text(encoding='utf-8') for name in SOURCE_FILES)
    return _cache.numba_cache_dir() / f'kernel-{_cache.digest(text)}'


CACHE_DIR = kernel_cache_dir()


def _install_ready(source: Path) -> bool:
    """Whether an install cache's kernel directory holds a stamp for this numba install."""
    return any(_stamp_holds(stamp) for stamp in source.glob('ready-*'))


def seed_from_install() -> int:
    """
    Copy the install's compiled kernels into the user cache when it lacks them.

    The kernels compiled at install (``python -m fsmc_ros.core.precompile --install``) are
    in ``<install cache>/numba/kernel-<digest>`` (:func:`fsmc_ros.core.cache.install_cache_root`):
    a user cache without them takes them, with their stamps, so that no command of a
    prepared install compiles (doc/first_run.md). Returns the number of files copied.
    """
    if all(is_ready(name) for name in KERNELS):
        return 0
    # A stamp of another numba install (another venv on this user cache) is replaced by the
    # install's; numba's files are named by the source's path, so another checkout's sit
    # beside the install's.
    return _cache.seed_from_install(Path('numba') / CACHE_DIR.name, CACHE_DIR, _install_ready,
                                    skip=(LOCK, LOG), stale=_stale_stamp)


def _stale_stamp(path: Path) -> bool:
    """Whether ``path`` is a stamp that is not of this numba install."""
    return path.name.startswith('ready-') and not _stamp_holds(path)


def note(message: str) -> None:
    """Print ``fsmc: message`` on stderr (what a command is doing before a wait)."""
    print(f'fsmc: {message}', file=sys.stderr, flush=True)


def engine_setting() -> str:
    """Return ``FSMC_ENGINE`` (auto, compiled or interpreted; auto when unset)."""
    value = os.environ.get('FSMC_ENGINE', 'auto').strip().lower() or 'auto'
    if value not in ENGINES:
        raise ValueError(f'FSMC_ENGINE={value!r}: expected one of {", ".join(ENGINES)}')
    return value


@functools.lru_cache(maxsize=1)
def _numba_install() -> str:
    """Return what identifies the numba install and the Python (the stamps' content)."""
    spec = importlib.util.find_spec('numba')
    origin = spec.origin if spec is not None and spec.origin else ''
    try:
        mtime = os.stat(origin).st_mtime_ns if origin else 0
    except OSError:
        mtime = 0
    return f'{origin} {mtime} {sys.version_info[0]}.{sys.version_info[1]}'


def _stamp(name: str) -> Path:
    return CACHE_DIR / f'ready-{name}'


def _stamp_holds(path: Path) -> bool:
    """Whether the stamp file ``path`` is of this numba install."""
    try:
        return path.read_text(encoding='utf-8') == _numba_install()
    except OSError:
        return False


def is_ready(name: str) -> bool:
    """Whether kernel ``name`` is in the cache for this numba install (its stamp)."""
    return _stamp_holds(_stamp(name))


def _dispatchers(name: str) -> list[Any]:
    """Return the dispatchers of kernel ``name`` (the four metric passes for passes)."""
    kernel = sys.modules.get('fsmc_ros.core.kernel')
    if kernel is None:
        return []
    names = (('error_pass', 'series_pass', 'series_pass4', 'effort_pass')
             if name == 'passes' else (name,))
    return [getattr(kernel, n) for n in names]


def loaded(name: str) -> bool:
    """Whether kernel ``name`` is compiled (or loaded) in this process already."""
    if name in _LOADED:
        return True  # a dispatcher does not forget (and asking it costs ~0.1 ms)
    found = _dispatchers(name)
    if found and all(d.signatures for d in found):
        _LOADED.add(name)
        return True
    return False


def _compiled_here(name: str) -> bool:
    """Whether this process compiled (not loaded from the cache) some of kernel ``name``."""
    return any(any(d.stats.cache_misses.values()) for d in _dispatchers(name))


def _times_file() -> Path:
    return _cache.numba_cache_dir() / 'compile-times.json'


def estimate_s(name: str) -> float:
    """Return the expected compile time of kernel ``name`` [s]: this install's last, or ours."""
    try:
        value = float(json.loads(_times_file().read_text(encoding='utf-8'))[name])
    except (OSError, ValueError, KeyError, TypeError):
        return DEFAULT_COMPILE_S[name]
    return value if value > 0.0 else DEFAULT_COMPILE_S[name]


def _record(name: str, seconds: float | None) -> None:
    """Stamp kernel ``name`` ready and keep its compile time (an unwritable cache: nothing)."""
    if not _cache.writable_dir(CACHE_DIR):
        return
    try:
        _stamp(name).write_text(_numba_install(), encoding='utf-8')
        if seconds is not None:
            try:
                times = json.loads(_times_file().read_text(encoding='utf-8'))
            except (OSError, ValueError):
                times = {}
            times = times if isinstance(times, dict) else {}
            times[name] = round(seconds, 1)
            _times_file().write_text(json.dumps(times, sort_keys=True), encoding='utf-8')
    except OSError:
        pass


def cache_enabled() -> bool:
    """Whether numba can keep the kernel in the cache (else every process compiles it)."""
    return _cache.writable_dir(CACHE_DIR)


@contextlib.contextmanager
def compiling(name: str) -> Iterator[None]:
    """
    Around the first call of kernel ``name``: say on stderr that it compiles, then stamp it.

    Nothing is said when it is compiled in this process already or ready in the cache;
    the stamp and the compile time are written only when the call compiled or loaded it.
    """
    if loaded(name):
        yield
        return
    ready = is_ready(name)
    if not ready:
        where = (f'cache {CACHE_DIR}' if cache_enabled()
                 else 'the cache is not writable: in memory, for this process only')
        note(f'compiling the {KERNELS[name]} kernel, once per install: '
             f'~{estimate_s(name):.0f} s ({where})')
    t0 = time.perf_counter()
    yield
    if not ready and loaded(name):
        _record(name, time.perf_counter() - t0 if _compiled_here(name) else None)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def background_compile_pid() -> int | None:
    """Return the pid of the background compile of this cache, if one runs."""
    try:
        pid = int((CACHE_DIR / LOCK).read_text(encoding='utf-8').split()[0])
    except (OSError, ValueError, IndexError):
        return None
    return pid if _alive(pid) else None


def _spawn_detached(args: list[str], env: dict[str, str], log: Path) -> int:
    """
    Start ``args`` in a session of its own, output appended to ``log``; return its pid.

    ``posix_spawn`` leaves no Popen object behind (whose collection would warn while the
    child still runs); elsewhere a Popen in a new session.
    """
    if hasattr(os, 'posix_spawn'):
        return os.posix_spawn(args[0], args, env, setsid=True, file_actions=[
            (os.POSIX_SPAWN_OPEN, 0, os.devnull, os.O_RDONLY, 0),
            (os.POSIX_SPAWN_OPEN, 1, str(log), os.O_WRONLY | os.O_CREAT | os.O_APPEND,
             0o644),
            (os.POSIX_SPAWN_DUP2, 1, 2)])
    import subprocess
    with open(log, 'ab') as out:
        return subprocess.Popen(args, env=env, stdin=subprocess.DEVNULL, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True).pid


def start_background_compile(names: Sequence[str]) -> int | None:
    """
    Compile kernels ``names`` in a detached, low-priority process; return its pid.

    One at a time per cache (the lock file ``compiling.pid``): a compile that runs already
    is not started twice (its pid is returned). None when disabled
    (``FSMC_BACKGROUND_COMPILE=0``) or when the cache is not writable (a compile would not
    outlive its process). Its output goes to ``background-compile.log`` in the cache.
    """
    if os.environ.get('FSMC_BACKGROUND_COMPILE', '1').strip() == '0' or not cache_enabled():
        return None
    running = background_compile_pid()
    if running is not None:
        return running
    lock = CACHE_DIR / LOCK
    with contextlib.suppress(OSError):
        lock.unlink()  # a stale lock: its process is gone
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except OSError:
        return background_compile_pid()  # another process took it just now
    args = [sys.executable, '-m', 'fsmc_ros.core.precompile', *names]
    env = dict(os.environ, FSMC_ENGINE='compiled')
    env.pop('FSMC_BACKGROUND_COMPILE', None)
    try:
        pid = _spawn_detached(args, env, CACHE_DIR / LOG)
    except OSError:
        os.close(fd)
        with contextlib.suppress(OSError):
            lock.unlink()
        return None
    os.write(fd, f'{pid}\n'.encode())
    os.close(fd)
    return pid


def compile_aside(names: Sequence[str]) -> Any:
    """
    Start compiling kernels ``names`` in a child process beside this one; return it (Popen).

    For a compile this process would do after its own: on another core, the two overlap.
    None when nothing is to compile, on one core, or with an unwritable cache (the child's
    compile would not reach this process).
    """
    import subprocess
    todo = [n for n in names if not loaded(n) and not is_ready(n)]
    if not todo or (os.cpu_count() or 1) < 2 or not cache_enabled() or \
            engine_setting() == 'interpreted':
        return None
    env = dict(os.environ, FSMC_ENGINE='compiled')
    try:
        return subprocess.Popen([sys.executable, '-m', 'fsmc_ros.core.precompile', '--now',
                                 *todo], env=env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    except OSError:
        return None


def join_aside(child: Any, timeout: float = 600.0) -> None:
    """Wait for a :func:`compile_aside` child (stopped after ``timeout`` [s])."""
    if child is None:
        return
    import subprocess
    try:
        child.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        child.kill()
        child.wait()


@contextlib.contextmanager
def one_run() -> Iterator[None]:
    """
    Around the one simulation of a command (``fsmc sim``) and its metrics.

    Inside, a run of at most :data:`ONE_RUN_STEPS_MAX` steps and its metrics run
    interpreted while numba is not imported (the same results, bit for bit): loading the
    compiled loop would take longer than running it.
    """
    before = _ONE_RUN[0]
    _ONE_RUN[0] = True
    try:
        yield
    finally:
        _ONE_RUN[0] = before


def _one_run_without_numba() -> bool:
    """Whether this is inside :func:`one_run`, in a process that has not imported numba."""
    return _ONE_RUN[0] and 'numba' not in sys.modules


def _sooner_interpreted(steps: int) -> bool:
    """Whether, inside :func:`one_run`, ``steps`` finish sooner than numba would load."""
    return steps <= ONE_RUN_STEPS_MAX and _one_run_without_numba()


def single_run_engine(steps: int) -> str:
    """
    Return the loop of a single run of ``steps`` steps: ``compiled`` or ``interpreted``.

    Compiled when forced, when the kernel is in this process or ready in the cache, or
    when the run is too long to run interpreted; else interpreted, said once per process on
    stderr, with a background compile started for the next runs. Inside :func:`one_run`,
    a short run in a process without numba is interpreted, silently: it finishes first.
    """
    forced = engine_setting()
    if forced != 'auto':
        return forced
    if loaded('run_serial'):
        return 'compiled'
    if is_ready('run_serial') or steps > INTERPRETED_STEPS_MAX:
        return 'interpreted' if _sooner_interpreted(steps) else 'compiled'
    if 'single' not in _NOTED:
        _NOTED.add('single')
        pid = start_background_compile(['run_serial', 'passes'])
        if pid is not None:
            then = (f'compiling it in the background for the next runs (pid {pid}, once '
                    f'per install: ~{estimate_s("run_serial"):.0f} s; log in {CACHE_DIR / LOG})')
        elif not cache_enabled():
            then = 'the compile cache is not writable, so single runs stay interpreted'
        else:
            then = 'FSMC_BACKGROUND_COMPILE=0: no background compile'
        note('the compiled loop is not in the cache yet: this run is interpreted (the same '
             f'results, bit for bit); {then}')
    return 'interpreted'


def metric_passes_engine(rows: int, samples: int | None = None) -> str:
    """
    Return the loop of the metrics' passes over ``rows`` runs: ``compiled`` or ``interpreted``.

    Interpreted for at most :data:`INTERPRETED_ROWS_MAX` runs (a single run, a comparison
    of laws) on a cold cache, inside :func:`one_run` while numba is not imported, or, while
    numba is not imported, over at most :data:`PASSES_SAMPLES_MAX` ``samples`` (all rows
    together: a bringup's run, an analyze of a bag or two); else compiled, compiling them
    first if needed.
    """
    forced = engine_setting()
    if forced != 'auto':
        return forced
    if loaded('passes') or rows > INTERPRETED_ROWS_MAX:
        return 'compiled'
    if samples is not None and samples <= PASSES_SAMPLES_MAX and 'numba' not in sys.modules:
        return 'interpreted'
    if is_ready('passes') and not _one_run_without_numba():
        return 'compiled'
    return 'interpreted'


seed_from_install()
