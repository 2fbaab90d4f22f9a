"""
Message definitions (.msg files): lookup, parsing, and rosbag2's ``ros2msg`` schema text.

The definitions are read from the ``share/<pkg>/msg`` directories that the message packages
install, found through ament_index_python, then ``sys.prefix/share``, then each entry of
``AMENT_PREFIX_PATH``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
import os
from pathlib import Path
import re
import sys

from .errors import BagError

PRIMITIVES = {
    'bool': ('?', 1), 'byte': ('B', 1), 'char': ('B', 1), 'uint8': ('B', 1), 'int8': ('b', 1),
    'int16': ('h', 2), 'uint16': ('H', 2), 'int32': ('i', 4), 'uint32': ('I', 4),
    'int64': ('q', 8), 'uint64': ('Q', 8), 'float32': ('f', 4), 'float64': ('d', 8),
}
STRING_TYPES = ('string', 'wstring')

# The same field-type pattern rosbag2 uses to find dependencies in a .msg text.
_DEP_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_ROSBAG2_PRIMITIVES = set(PRIMITIVES) | {'string'}
SCHEMA_SEPARATOR = '=' * 80


@dataclass(frozen=True)
class Field:
    """
    One field of a message: ``base`` is a primitive, 'string' or a full type name.

    ``array`` is None for a scalar, -1 for an unbounded or bounded sequence, and N for a
    fixed-size array of N elements.
    """

    name: str
    base: str
    array: int | None
    default: str | None = None
    bound: int | None = None  # the N of a bounded sequence ``T[<=N]``
    string_bound: int | None = None  # the N of ``string<=N`` (the base or its elements)


def normalize_type(type_name: str) -> str:
    """Return ``pkg/msg/Type`` for ``pkg/Type`` or ``pkg/msg/Type``."""
    parts = type_name.split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    if len(parts) == 3:
        return type_name
    raise BagError(f'message type name not understood: {type_name!r}')


def _share_dirs(package: str) -> list[Path]:
    dirs = []
    try:
        from ament_index_python.packages import get_package_share_directory
        dirs.append(Path(get_package_share_directory(package)))
    except Exception:  # noqa: B902 - no ament index or package not in it: try the others
        pass
    dirs.append(Path(sys.prefix) / 'share' / package)
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            dirs.append(Path(prefix) / 'share' / package)
    return dirs


@lru_cache(maxsize=None)
def msg_text(type_name: str) -> str:
    """Return the text of the .msg file of a type (``pkg/msg/Type`` or ``pkg/Type``)."""
    pkg, ns, name = normalize_type(type_name).split('/')
    for share in _share_dirs(pkg):
        path = share / ns / f'{name}.msg'
        if path.is_file():
            return path.read_text(encoding='utf-8')
    raise BagError(f'no .msg definition found for {type_name} (is its package installed?)')


def schema_text(type_name: str) -> str:
    """
    Return the ``ros2msg`` definition of a type, exactly as rosbag2 stores it in MCAP.

    The type's own text comes first, then each dependency once, depth first in the sorted
    order rosbag2 uses, each after a line of 80 '=' and a line ``MSG: pkg/Type``.
    """
    seen: set[str] = set()

    def deps(text: str, package: str) -> list[str]:
        found = set()
        for match in _DEP_RE.finditer(text):
            dep = match.group(1)
            if dep in _ROSBAG2_PRIMITIVES:
                continue
            found.add(dep if '/' in dep else f'{package}/{dep}')
        return sorted(found)

    def append(type_id: str) -> str:
        text = msg_text(type_id)
        out = text
        for dep in deps(text, type_id.split('/')[0]):
            if dep not in seen:
                seen.add(dep)
                out += f'\n{SCHEMA_SEPARATOR}\nMSG: {dep}\n' + append(dep)
        return out

    return append(type_name)


def _strip_comment(line: str) -> str:
    return line.split('#', 1)[0].strip()


def parse_fields(text: str, package: str) -> tuple[Field, ...]:
    """Parse the fields (not the constants) of one .msg text."""
    fields = []
    for raw in text.splitlines():
        line = _strip_comment(raw)
        if not line:
            continue
        parts = line.split(None, 1)
        if len(parts) < 2:
            raise BagError(f'bad .msg line in {package}: {raw!r}')
        type_str, rest = parts
        name, _, default = rest.partition(' ')
        default = default.strip()
        if '=' in name or default.startswith('='):
            continue  # a constant, not part of the serialized message
        array = bound = string_bound = None
        match = re.fullmatch(r'([^\[]+)\[(<=)?(\d*)\]', type_str)
        if match:
            type_str = match.group(1)
            array = int(match.group(3)) if match.group(3) and not match.group(2) else -1
            bound = int(match.group(3)) if match.group(2) else None
        limit = re.search(r'<=(\d+)$', type_str)
        if limit:
            string_bound = int(limit.group(1))
        base = re.sub(r'<=\d+$', '', type_str)
        if base not in PRIMITIVES and base not in STRING_TYPES:
            if '/' not in base:
                base = f'{package}/{base}'
            base = normalize_type(base)
        fields.append(Field(name, base, array, default or None, bound, string_bound))
    return tuple(fields)


@lru_cache(maxsize=None)
def fields_of(type_name: str) -> tuple[Field, ...]:
    """Return the parsed fields of a type (``pkg/msg/Type``)."""
    type_name = normalize_type(type_name)
    return parse_fields(msg_text(type_name), type_name.split('/')[0])


def fields_from_schema(type_name: str, schema: str) -> dict[str, tuple[Field, ...]]:
    """Parse a ``ros2msg`` schema text (root + dependencies) into fields per type."""
    out: dict[str, tuple[Field, ...]] = {}
    blocks = re.split(r'\n?={80}\n', schema)
    root = normalize_type(type_name)
    out[root] = parse_fields(blocks[0], root.split('/')[0])
    for block in blocks[1:]:
        header, _, body = block.partition('\n')
        if not header.startswith('MSG: '):
            raise BagError(f'bad ros2msg schema for {type_name}: {header!r}')
        dep = normalize_type(header[5:].strip())
        out[dep] = parse_fields(body, dep.split('/')[0])
    return out


@lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """
    Return the ``RIHS01_...`` type description hash of a type, '' when not installed.

    It is the hash rclpy and rosbag2 use (``topic_type_hash``), read from the
    ``share/<pkg>/msg/<Type>.json`` type description that rosidl installs beside the .msg.
    """
    import json
    pkg, ns, name = normalize_type(type_name).split('/')
    for share in _share_dirs(pkg):
        path = share / ns / f'{name}.json'
        if path.is_file():
            try:
                for entry in json.loads(path.read_text(encoding='utf-8'))['type_hashes']:
                    if entry.get('type_name') == f'{pkg}/{ns}/{name}':
                        return str(entry['hash_string'])
            except (OSError, ValueError, KeyError, TypeError, AttributeError):
                return ''
    return ''
