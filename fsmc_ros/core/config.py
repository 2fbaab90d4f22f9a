"""
The one parameter loader: YAML files (plain or ROS 2 ``ros__parameters``) to a ``Config``.

A file may hold nested sections (``kinematic: {k: 30}``) or dotted keys (``kinematic.k: 30``),
optionally wrapped the way ``--ros-args --params-file`` expects (``/**: ros__parameters:``),
so the same ``config/*.yaml`` feeds ``fsmc sim`` and the nodes. Values not given keep the
defaults of the dataclasses in :mod:`fsmc_ros.core.params`, which are the paper's Sec. 5.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any
from collections.abc import Mapping, Sequence

import yaml

# flatten, config_from_flat, parameter_specs and ConfigError live with the parameter classes;
# they are re-exported here, beside the loader, for the callers that read files.
from fsmc_ros.core.params import (Config, config_from_flat, ConfigError, flatten,  # noqa: F401
                                  parameter_specs, shorten)

MAX_CONFIG_BYTES = 256 << 10  # a parameter file is a few kB; 1 MB took PyYAML seconds
MAX_PARAMETERS = 10_000  # flattened entries; aliases can repeat a mapping exponentially
MAX_DEPTH = 64  # nesting levels; a parameter file needs about five


class _DepthLimitedLoader(yaml.SafeLoader):
    """The pure-Python safe loader with a nesting limit (libyaml has its own, 1000)."""

    _depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise ConfigError(f'YAML nested more than {MAX_DEPTH} levels')
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


# libyaml is much faster and refuses deep nesting early; both construct only plain data
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', None) or _DepthLimitedLoader


def config_dirs() -> list:
    """Directories searched for named config files, most specific first."""
    dirs = [Path(__file__).resolve().parents[2] / 'config',
            Path(sys.prefix) / 'share' / 'fsmc_ros' / 'config']
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share' / 'fsmc_ros' / 'config')
    return dirs


def find_config(name: str = 'paper.yaml') -> Path:
    """Path of a config file given by path or by name in the package's config directory."""
    path = Path(name)
    if path.exists():
        return path
    for d in config_dirs():
        if (d / name).is_file():
            return d / name
    raise ConfigError(f'config file not found: {name}')


def _flatten_mapping(data: Mapping[str, Any], prefix: str, out: dict[str, Any],
                     depth: int = 0) -> None:
    if depth > MAX_DEPTH:
        raise ConfigError(f'sections nested more than {MAX_DEPTH} levels')
    for key, value in data.items():
        if not isinstance(key, str):
            raise ConfigError(shorten(f'parameter names must be strings, got {key!r}'))
        name = f'{prefix}.{key}' if prefix else key
        if isinstance(value, Mapping):
            _flatten_mapping(value, name, out, depth + 1)
            continue
        if isinstance(value, list) and any(isinstance(v, (list, Mapping)) for v in value):
            raise ConfigError(shorten(f'{name}: a list of lists or mappings is not a '
                                      'parameter value'))
        out[name] = value
        if len(out) > MAX_PARAMETERS:
            raise ConfigError(f'more than {MAX_PARAMETERS} parameters (aliases repeating '
                              'a section?)')


def _unwrap_ros(data: Mapping[str, Any]) -> Mapping[str, Any]:
    """
    Merge the ``ros__parameters`` of every node section of a ROS 2 parameter file.

    Undotted names outside the config's sections (``rate``, ``odom_timeout``,
    ``use_sim_time``...) are the nodes' own parameters, declared by the nodes: they are left
    to them. A dotted name under an unknown section is still refused as unknown.
    """
    if not any(isinstance(v, Mapping) and 'ros__parameters' in v for v in data.values()):
        return data
    sections = {key.split('.', 1)[0] for key in flatten(Config())}
    merged: dict[str, Any] = {}
    for node, body in data.items():
        if not (isinstance(body, Mapping) and isinstance(body.get('ros__parameters'), Mapping)):
            raise ConfigError(f'section {node!r}: expected a mapping with ros__parameters')
        flat: dict[str, Any] = {}
        _flatten_mapping(body['ros__parameters'], '', flat)
        merged.update({k: v for k, v in flat.items() if '.' in k or k in sections})
    return merged


def values_from_yaml_text(text: str, source: str = '<string>') -> dict[str, Any]:
    """Parse YAML text (safe loader only) into dotted parameter values."""
    try:
        data = yaml.load(text, Loader=_SAFE_LOADER)  # noqa: S506 - a safe loader
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark is not None else ''
        problem = getattr(exc, 'problem', None) or type(exc).__name__
        raise ConfigError(shorten(f'{source}: malformed YAML{where}: {problem}')) from None
    except (RecursionError, ConfigError) as exc:
        raise ConfigError(f'{source}: {exc or "YAML nested too deeply"}') from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ConfigError(shorten(f'{source}: unreadable value: {exc}')) from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise ConfigError(f'{source}: expected a mapping of parameters, got '
                          f'{type(data).__name__}')
    flat: dict[str, Any] = {}
    try:
        _flatten_mapping(_unwrap_ros(data), '', flat)
    except ConfigError as exc:
        raise ConfigError(f'{source}: {exc}') from None
    return flat


def parse_overrides(items: Sequence[str] | None) -> dict[str, Any]:
    """
    Parse ROS 2 style ``NAME:=VALUE`` overrides (``-p base.omega_gain:=0.6``) to dotted values.

    The value is read as a YAML scalar, as in a parameter file, and the name must be a
    parameter of the Config (``fsmc params`` lists them); the value is then checked with the
    rest of the config (range, the checks across parameters) by :func:`apply_overrides`.
    """
    known = parameter_specs()
    flat: dict[str, Any] = {}
    for item in items or ():
        name, sep, value = item.partition(':=')
        name = name.strip()
        if not sep or not name or not value.strip():
            raise ConfigError(f'-p {item}: expected NAME:=VALUE, e.g. -p base.omega_gain:=0.6')
        parsed = values_from_yaml_text(f'{name}: {value}', f'-p {item}')
        if len(parsed) != 1:
            raise ConfigError(f'-p {item}: expected one scalar value')
        key = next(iter(parsed))
        if key not in known:
            raise ConfigError(f'-p {item}: unknown parameter {key} (fsmc params lists them)')
        flat.update(parsed)
    return flat


def apply_overrides(config: Config, overrides: Mapping[str, Any] | None,
                    source: str = '-p') -> Config:
    """
    Return ``config`` with the dotted ``overrides`` set, validated as a whole.

    An unknown name or a bad value (range, type, a check across parameters) is a
    :class:`ConfigError` that names ``source`` (what set the values: ``-p``, an option).
    """
    if not overrides:
        return config
    flat = flatten(config)
    flat.update(overrides)
    try:
        return config_from_flat(flat)
    except ConfigError as exc:
        raise ConfigError(f'{source}: {exc}') from None


def load_config(path: str | Path | None = None,
                overrides: Mapping[str, Any] | None = None) -> Config:
    """Load a config file (``config/paper.yaml`` when None) and apply dotted overrides."""
    file = find_config(str(path)) if path is not None else find_config('paper.yaml')
    try:
        if file.stat().st_size > MAX_CONFIG_BYTES:
            raise ConfigError(f'{file}: larger than {MAX_CONFIG_BYTES} bytes')
        text = file.read_text(encoding='utf-8')
    except UnicodeDecodeError as exc:
        raise ConfigError(f'{file}: cannot read: not UTF-8 text (byte {exc.start})') \
            from None
    except OSError as exc:
        raise ConfigError(f'{file}: cannot read: {exc.__class__.__name__}') from None
    flat = values_from_yaml_text(text, str(file))
    for key, value in flat.items():
        if isinstance(value, float) and math.isnan(value):
            raise ConfigError(f'{file}: {key} is NaN')
    flat.update(overrides or {})
    try:
        return config_from_flat(flat)
    except ConfigError as exc:
        raise ConfigError(f'{file}: {exc}') from None


def yaml_value(value: Any) -> str:
    """Format a parameter value the way YAML writes it (.inf, lists in brackets)."""
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return '[' + ', '.join(yaml_value(v) for v in value) + ']'
    if isinstance(value, float):
        if math.isinf(value):
            return '.inf' if value > 0 else '-.inf'
        return repr(value)
    return str(value)


def render_yaml(config: Config, header: str = '') -> str:
    """Render a config as a commented ROS 2 parameter file (``/**: ros__parameters:``)."""
    from fsmc_ros.core.params import range_text
    specs = parameter_specs()
    lines = [f'# {line}' if line else '#' for line in header.splitlines()]
    lines += ['/**:', '  ros__parameters:']
    current: list = []
    for key, value in flatten(config).items():
        parts = key.split('.')
        common = 0
        while common < min(len(current), len(parts) - 1) and current[common] == parts[common]:
            common += 1
        for depth in range(common, len(parts) - 1):
            lines.append('    ' + '  ' * depth + parts[depth] + ':')
        current = parts[:-1]
        meta = specs[key]
        unit = f" [{meta['unit']}]" if meta['unit'] else ''
        comment = f"{meta['desc']}{unit}, {range_text(meta)}"
        lines.append('    ' + '  ' * (len(parts) - 1)
                     + f'{parts[-1]}: {yaml_value(value)}  # {comment}')
    return '\n'.join(lines) + '\n'
