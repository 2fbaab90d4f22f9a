"""config/foxglove/fsmc.json: a valid Foxglove layout naming only topics the graph has."""

import json
import re
from pathlib import Path

from fsmc_ros import topics as tp

LAYOUT = Path(__file__).resolve().parents[1] / 'config' / 'foxglove' / 'fsmc.json'
# what the live view serves: the graph's topics and its own derived channels
SERVED = set(tp.RECORDED) | {tp.PLAN, tp.LIVE_VIEW_SCENE, tp.LIVE_VIEW_TRANSFORM,
                             tp.LIVE_VIEW_LIMITS, tp.LIVE_VIEW_MARKERS}
LIMIT_FIELDS = {'v_max', 'v_min', 'omega_max', 'omega_min'}


def _layout():
    return json.loads(LAYOUT.read_text(encoding='utf-8'))


def _leaves(node):
    if isinstance(node, str):
        return [node]
    assert set(node) >= {'first', 'second', 'direction'}, node
    assert node['direction'] in ('row', 'column')
    return _leaves(node['first']) + _leaves(node['second'])


def _plot_paths(layout):
    for panel, config in layout['configById'].items():
        if panel.startswith('Plot!'):
            for path in config['paths']:
                yield panel, path


def test_layout_is_a_foxglove_layout_whose_tree_and_panels_agree():
    layout = _layout()
    assert set(layout) >= {'configById', 'layout', 'globalVariables', 'userNodes'}
    leaves = _leaves(layout['layout'])
    assert sorted(leaves) == sorted(layout['configById'])
    kinds = {panel.split('!')[0] for panel in leaves}
    assert kinds == {'3D', 'Plot', 'DiagnosticSummary'}


def test_layout_names_only_topics_that_exist():
    layout = _layout()
    named = set()
    for _, path in _plot_paths(layout):
        named.add(re.match(r'(/[^.{\[]+)', path['value']).group(1))
    config = layout['configById']
    named |= set(config['3D!fsmc_scene']['topics'])
    named.add(config['DiagnosticSummary!fsmc_diagnostics']['topicToRender'])
    assert named <= SERVED, sorted(named - SERVED)
    assert {tp.KINEMATIC_STATE, tp.LIVE_VIEW_SCENE, tp.DIAGNOSTICS} <= named


def test_state_plot_paths_index_the_fields_they_are_labelled_with():
    """Each ``/kinematic_controller/state.data[i]`` is the field its label names."""
    seen = set()
    for panel, path in _plot_paths(_layout()):
        match = re.fullmatch(re.escape(tp.KINEMATIC_STATE) + r'\.data\[(\d+)\]', path['value'])
        if match is None:
            topic, _, field = path['value'].partition('.')
            assert topic == tp.LIVE_VIEW_LIMITS and field in LIMIT_FIELDS, path
            continue
        name = path['label'].split()[0]
        assert tp.KINEMATIC_STATE_FIELDS[int(match.group(1))] == name, (panel, path)
        seen.add(name)
    assert seen == {'x_e', 'y_e', 'theta_e', 's1', 's2', 'g_hat', 'v_c', 'omega_c'}


def test_limit_lines_are_fields_the_live_view_publishes():
    from fsmc_ros.nodes.foxglove_server import LIMITS_SCHEMA
    assert set(LIMITS_SCHEMA['properties']) == LIMIT_FIELDS
