"""
The QoS depths the node docstrings and doc pages state are those the code uses.

``fsmc_ros.nodes.qos`` defines the profiles; each node creates its publishers and
subscriptions with one of them (subscriptions of the graph's inputs with ``input_qos``:
``DATA_QOS`` in lockstep, ``LATEST_QOS`` in realtime). Every ``- pub``/``- sub`` entry of
a node's docstring that gives a depth must give the depth of the profile the node creates
that topic with, the table of ``qos.py`` must give its constants' depths, and any other
depth stated in the nodes' docstrings or in doc/*.md must be the depth of a profile the
package defines. When qos.py changes a depth, these fail until the text follows.
"""

import ast
import importlib
from pathlib import Path
import re

import pytest
from rclpy.qos import QoSProfile

from fsmc_ros import topics as tp
from fsmc_ros.nodes import qos

ROOT = Path(__file__).resolve().parents[1]
NODES = ROOT / 'fsmc_ros' / 'nodes'
NODE_MODULES = ('dynamic_controller', 'kinematic_controller', 'simulated_plant',
                'trajectory_generator')
NUMBER = r'(\d{1,3}(?:[ _]\d{3})+|\d+)'   # 10 000, 10_000 or 10000
DEPTH = re.compile(r'\bdepth\s+' + NUMBER)
SAMPLES = re.compile(r'\bkeeps?\s+' + NUMBER + r'\s+samples')
INPUT = 'input_qos'


def _number(text):
    return int(re.sub(r'[ _]', '', text))


def _profiles(module):
    return {name: value for name, value in vars(module).items()
            if isinstance(value, QoSProfile)}


def _defined_depths():
    """Every depth a QoS profile of the package's nodes has."""
    depths = set()
    for path in sorted(NODES.glob('*.py')):
        module = importlib.import_module(f'fsmc_ros.nodes.{path.stem}')
        depths.update(p.depth for p in _profiles(module).values())
    return depths


def _topic(expr):
    """The topic name of a create_publisher/create_subscription argument, or None."""
    if isinstance(expr, ast.Call) and getattr(expr.func, 'attr', '') == 'relative':
        expr = expr.args[0]
    if isinstance(expr, ast.Attribute) and isinstance(expr.value, ast.Name) \
            and expr.value.id == 'tp':
        return getattr(tp, expr.attr)
    if isinstance(expr, ast.Constant) and isinstance(expr.value, str):
        return expr.value
    return None


def _code_qos(module_name):
    """{(pub|sub, topic): profile name or 'input_qos'} of the module and the node base."""
    out = {}
    for name in ('base', module_name):
        path = NODES / f'{name}.py'
        module = importlib.import_module(f'fsmc_ros.nodes.{name}')
        profiles = {id(p): n for n, p in vars(module).items() if isinstance(p, QoSProfile)}
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if not isinstance(node, ast.Call) or not isinstance(node.func, ast.Attribute):
                continue
            kind = {'create_publisher': 'pub', 'create_subscription': 'sub'}.get(
                node.func.attr)
            if kind is None:
                continue
            topic = _topic(node.args[1])
            arg = node.args[2 if kind == 'pub' else 3]
            if isinstance(arg, ast.Attribute) and arg.attr == INPUT:
                profile = INPUT
            elif isinstance(arg, ast.Name):
                profile = profiles.get(id(getattr(module, arg.id)), arg.id)
            else:
                continue
            if topic is not None:
                out[(kind, '/' + topic.lstrip('/') if not topic.startswith('~')
                     else topic)] = profile
    return out


def _entries(doc):
    """(pub|sub, topic, text) of the ``- pub ``X`` (...)`` entries of a docstring."""
    entries, current = [], None
    for line in doc.splitlines():
        found = re.match(r'- (pub|sub) ``([^`]+)``', line)
        if found:
            current = [found.group(1), found.group(2), line]
            entries.append(current)
        elif current is not None and line.startswith('  '):
            current[2] += ' ' + line.strip()
        else:
            current = None
    return [(kind, name if name.startswith(('/', '~')) else '/' + name, text)
            for kind, name, text in entries]


def _spaced(depth):
    """A depth as the docstrings write it: 10 000."""
    return f'{depth:,}'.replace(',', ' ')


def _input_depth_text():
    """What an entry of a topic created with ``input_qos`` says."""
    return (f'depth {_spaced(qos.DATA_QOS.depth)} in lockstep, '
            f'{_spaced(qos.LATEST_QOS.depth)} in realtime')


@pytest.mark.parametrize('name', NODE_MODULES)
def test_node_docstring_topics_give_the_depth_the_node_uses(name):
    module = importlib.import_module(f'fsmc_ros.nodes.{name}')
    used = _code_qos(name)
    checked = 0
    for kind, topic, text in _entries(module.__doc__):
        if not DEPTH.search(text):
            continue
        assert (kind, topic) in used, f'{name}: {kind} {topic} is documented, not created'
        profile = used[(kind, topic)]
        if profile == INPUT:
            assert _input_depth_text() in text, f'{name}: {kind} {topic}: {text}'
        else:  # a profile of qos.py, or the node's own (the generator's PLAN_QOS)
            depth = getattr(qos if profile in _profiles(qos) else module, profile).depth
            assert {_number(n) for n in DEPTH.findall(text)} == {depth}, \
                f'{name}: {kind} {topic} has depth {depth}: {text}'
        checked += 1
    assert checked >= 3, name  # the Topics list was found


def test_the_qos_table_gives_the_constants_depths():
    rows = re.findall(r'^``(\w+_QOS)``.*\s(\d+)$', qos.__doc__, re.MULTILINE)
    assert {name for name, _ in rows} == set(_profiles(qos))
    for name, depth in rows:
        assert int(depth) == getattr(qos, name).depth, name


def test_every_stated_depth_is_one_the_package_defines():
    """The nodes' docstrings (qos.py's history paragraph aside) and the doc pages."""
    depths = _defined_depths()
    texts = {f'fsmc_ros/nodes/{p.name}': ast.get_docstring(ast.parse(p.read_text()))
             or '' for p in sorted(NODES.glob('*.py')) if p.name != 'qos.py'}
    texts.update({f'doc/{p.name}': p.read_text(encoding='utf-8')
                  for p in sorted((ROOT / 'doc').glob('*.md'))})
    stated = 0
    for where, text in texts.items():
        for pattern in (DEPTH, SAMPLES):
            for number in pattern.findall(text):
                assert _number(number) in depths, f'{where}: depth {number}'
                stated += 1
    assert stated >= 20
