"""The package imports only downward and has no import cycle (an AST walk, no rclpy)."""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / 'fsmc_ros'
# Each room may import only from rooms of a lower rank (and from itself).
RANK = {
    'core': 0,
    'topics': 1,
    'physics': 1,
    'bag': 2,
    'analysis': 3,
    'studies': 3,
    'nodes': 4,
    'graph': 5,
    'bench': 6,
    'commands': 7,
    'cli': 8,
}


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix('').parts)
    if parts[-1] == '__init__':
        parts.pop()
    return '.'.join(parts)


def _imports(path: Path) -> set:
    """Every fsmc_ros module imported anywhere in ``path`` (also inside functions)."""
    return _imports_of(path.read_text(encoding='utf-8'), _module_name(path),
                       path.name == '__init__.py')


def _imports_of(source: str, module: str, is_package: bool) -> set:
    tree = ast.parse(source)
    here = module.split('.')
    if not is_package:
        here = here[:-1]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name.startswith('fsmc_ros'))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = '.'.join(here[:len(here) - node.level + 1])
                mod = f'{base}.{node.module}' if node.module else base
            else:
                mod = node.module or ''
            if not mod.startswith('fsmc_ros'):
                continue
            out.add(mod)
            # ``from fsmc_ros.commands import sim`` imports the module fsmc_ros.commands.sim
            for a in node.names:
                if (PACKAGE.parent / Path(*f'{mod}.{a.name}'.split('.'))).with_suffix(
                        '.py').exists() or (PACKAGE.parent / Path(
                            *f'{mod}.{a.name}'.split('.')) / '__init__.py').exists():
                    out.add(f'{mod}.{a.name}')
    return out


def _room(module: str) -> str:
    parts = module.split('.')
    return parts[1] if len(parts) > 1 else ''


def _graph() -> dict:
    return {_module_name(p): _imports(p) for p in sorted(PACKAGE.rglob('*.py'))}


def test_every_module_belongs_to_a_ranked_room():
    rooms = {_room(m) for m in _graph()} - {''}
    assert rooms <= set(RANK), f'rooms without a rank: {sorted(rooms - set(RANK))}'


def test_no_module_imports_upward():
    upward = []
    for module, deps in _graph().items():
        room = _room(module)
        if not room:
            continue
        for dep in deps:
            target = _room(dep)
            if target and target != room and RANK[target] > RANK[room]:
                upward.append(f'{module} -> {dep}')
    assert not upward, 'imports upward: ' + '; '.join(sorted(upward))


def test_no_import_cycle():
    graph = _graph()
    graph = {m: {d for d in deps if d in graph and d != m} for m, deps in graph.items()}
    # A package's __init__ re-exporting its modules is not a cycle through them.
    for m, deps in graph.items():
        graph[m] = {d for d in deps if not m.startswith(d + '.')}
    state, stack, cycles = {}, [], []

    def visit(m: str) -> None:
        state[m] = 'open'
        stack.append(m)
        for d in sorted(graph[m]):
            if state.get(d) == 'open':
                cycles.append(' -> '.join(stack[stack.index(d):] + [d]))
            elif d not in state:
                visit(d)
        stack.pop()
        state[m] = 'done'

    for m in sorted(graph):
        if m not in state:
            visit(m)
    assert not cycles, 'import cycles: ' + '; '.join(cycles)


@pytest.mark.parametrize('source, expected', [
    ('from fsmc_ros.commands import sim\n', {'fsmc_ros.commands', 'fsmc_ros.commands.sim'}),
    ('def f():\n    import fsmc_ros.cli\n', {'fsmc_ros.cli'}),
])
def test_the_walk_sees_module_and_function_imports(source, expected):
    assert _imports_of(source, 'fsmc_ros.core.probe', False) == expected


def test_the_walk_resolves_relative_imports():
    assert _imports_of('from .errors import BagError\n', 'fsmc_ros.bag.reader', False) == {
        'fsmc_ros.bag.errors'}
