# Copyright 2026 hyperarm maintainers
# SPDX-License-Identifier: Apache-2.0
"""The view's ROS-free half: its channel table, its parameter mapping, and the shipped layout."""

import json

import foxglove
from foxglove import layouts
from hyperarm_control import cli
from hyperarm_control.law.presets import Preset
from hyperarm_control.records.bag_writer import message_definition
from hyperarm_control.view import channels
from hyperarm_sim.config.params import DEFAULT_PRESET, FIELDS
from hyperarm_sim.errors import ParameterError
from hyperarm_sim.interface import (BACKBONE, BASE_FRAME, CLOCK, COMMAND, CONTROLLER_NODE,
                                    DIAGNOSTICS, GAIN_STATUS, RECORDED_TOPICS, STATE,
                                    status_name, TENDON_MOMENT, TRACKING, TRACKING_FIELDS)
from hyperarm_sim.ros.node_support import message_class
import pytest

PUBLISHED = {'/' + t for t in (STATE, TENDON_MOMENT, BACKBONE, COMMAND, TRACKING, DIAGNOSTICS,
                               CLOCK)}
"""What the simulator and the controller publish, in the root namespace."""

# The classic layout format that Foxglove's "Import from file..." reads: each panel's config,
# keyed "<panel type>!<id>". The keys each config may hold are the SDK's own (foxglove.layouts
# is generated from Foxglove's layout schema), plus the title every panel can carry.
PANEL_TITLE = 'foxglovePanelTitle'
PANEL_CONFIGS = {'3D': layouts.ThreeDeeConfig, 'Plot': layouts.PlotConfig,
                 'DiagnosticSummary': layouts.DiagnosticsSummaryConfig,
                 'DiagnosticStatusPanel': layouts.DiagnosticsDetailConfig, 'Parameters': None}
NESTED = {('3D', 'cameraState'): layouts.ThreeDeeCameraState}


def keys(config_class) -> set[str]:
    """Return the JSON keys a config class of foxglove.layouts writes (its _to_dict)."""
    return set(config_class()._to_dict())


@pytest.fixture(scope='module')
def layout() -> dict:
    return channels.load_layout()


def leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert set(node) <= {'first', 'second', 'direction', 'splitPercentage'}, node
    assert node['direction'] in ('row', 'column') and 0 < node.get('splitPercentage', 50) < 100
    return leaves(node['first']) + leaves(node['second'])


def test_the_layout_has_the_classic_layout_structure(layout):
    assert set(layout) == {'configById', 'globalVariables', 'userNodes', 'playbackConfig',
                           'layout'}
    panels = layout['configById']
    placed = leaves(layout['layout'])
    assert sorted(placed) == sorted(panels), 'every panel placed once, none missing'
    for panel_id, config in panels.items():
        kind, _, suffix = panel_id.partition('!')
        assert kind in PANEL_CONFIGS and suffix, panel_id
        allowed = keys(PANEL_CONFIGS[kind]) if PANEL_CONFIGS[kind] else set()
        assert set(config) - {PANEL_TITLE} <= allowed, (panel_id, set(config) - allowed)
        for (panel, key), nested in NESTED.items():
            if kind == panel and key in config:
                assert set(config[key]) <= keys(nested), (panel_id, key)
        for series in config.get('paths', []):
            assert set(series) <= keys(layouts.PlotSeries), (panel_id, series)
            assert series['timestampMethod'] == 'receiveTime'  # the timeline's, live and bag
        for settings in config.get('topics', {}).values():
            assert set(settings) <= keys(layouts.BaseRendererRosMarkerTopicSettings)
        for layer in config.get('layers', {}).values():
            assert set(layer) <= keys(layouts.BaseRendererGridLayerSettings)


def test_the_layout_shows_what_the_brief_asks_for(layout):
    panels = layout['configById']
    three_d = panels['3D!hyperarm']
    assert three_d['followTf'] == BASE_FRAME and set(three_d['topics']) == {'/' + BACKBONE}
    plotted = {s['label']: s['value'] for p in panels.values() for s in p.get('paths', [])}
    tracking = '/' + TRACKING
    for label in ('e', 'y', 'y_d'):
        assert plotted[label] == f'{tracking}.data[{TRACKING_FIELDS.index(label)}]'
    assert plotted['tau (commanded)'] == f'{tracking}.data[{TRACKING_FIELDS.index("tau")}]'
    limit = Preset.load(DEFAULT_PRESET).gains.tau_limit
    assert float(plotted['+tau_limit (presets)']) == limit == -float(
        plotted['-tau_limit (presets)'])  # a number is a reference line
    assert panels['DiagnosticSummary!hyperarm']['topicToRender'] == '/' + DIAGNOSTICS
    assert panels['DiagnosticStatusPanel!hyperarm']['selectedName'] == status_name(
        CONTROLLER_NODE, GAIN_STATUS)
    assert 'Parameters!hyperarm' in panels
    exposed = channels.ParameterMap('/').targets
    assert {'/hyperarm_controller.k1', '/hyperarm_controller.k2'} <= set(exposed)


def test_every_topic_the_layout_names_is_published_and_every_path_resolves(layout):
    named = channels.layout_topics(layout)
    assert named and named <= PUBLISHED and named <= set(channels.root_topics())
    types = {'/' + t.relative: t.msg_type for t in channels.VIEWED_TOPICS}
    for panel in layout['configById'].values():
        for series in panel.get('paths', []):
            topic = channels.topic_of(series['value'])
            if topic is None:
                float(series['value'])  # not a topic: a reference line
                continue
            node = message_class(types[topic])()
            for part in series['value'][len(topic) + 1:].split('.'):
                name, _, index = part.partition('[')
                node = getattr(node, name)
                if index:
                    assert int(index.rstrip(']')) < len(TRACKING_FIELDS)
                    node = 0.0
            assert isinstance(node, float), series['value']


def test_the_layout_moves_into_a_namespace_whole(layout, tmp_path):
    moved = channels.namespaced_layout(layout, '/arm1')
    assert channels.layout_topics(moved) == {'/arm1' + t for t in
                                             channels.layout_topics(layout)}
    assert json.dumps(moved).count('/arm1/') == json.dumps(layout).count('"/hyperarm/') + \
        json.dumps(layout).count('"/diagnostics"')
    out = tmp_path / 'arm1.json'
    assert cli.main(['view', '--namespace', 'arm1', '--layout-out', str(out)]) == 0
    assert json.loads(out.read_text()) == moved


def test_the_channels_are_the_recorded_topics_with_their_bag_schemas():
    table = channels.channel_table('/arm1')
    assert [c.topic for c in table] == ['/arm1/' + t.relative for t in channels.VIEWED_TOPICS]
    for spec in table:
        assert spec.schema == message_definition(spec.msg_type)
        own = spec.schema.split('\n===')[0].splitlines()  # then each dependency, as rosbag2
        fields = [line.split()[1] for line in own if line and '=' not in line.split()[1]]
        assert fields == list(message_class(spec.msg_type).get_fields_and_field_types())
    relayed = {t.relative for t in channels.VIEWED_TOPICS}
    assert relayed | set(channels.LEFT_OUT) == set(RECORDED_TOPICS)
    assert not relayed & set(channels.LEFT_OUT)
    loop = {STATE, TENDON_MOMENT, COMMAND}
    for topic in channels.VIEWED_TOPICS:
        assert not topic.qos.keep_all and not topic.qos.transient_local
        assert topic.qos.reliable == (topic.relative not in loop)  # best effort: the loop


def test_the_parameter_map_names_the_live_parameters_as_foxglove_bridge_does():
    arm = channels.ParameterMap('/arm1')
    assert arm.nodes == ['/arm1/hyperarm_controller', '/arm1/hyperarm_sim']
    assert arm.target('/arm1/hyperarm_controller.desired.amplitude') == (
        '/arm1/hyperarm_controller', 'desired.amplitude')
    assert arm.target('/arm1/hyperarm_sim.stale_commands') == ('/arm1/hyperarm_sim',
                                                               'stale_commands')
    assert all(FIELDS[name].live for _, name in arm.targets.values())
    assert arm.name('/arm1/hyperarm_controller', 'arm.length') is None  # read-only
    with pytest.raises(ParameterError, match='is not a live parameter'):
        arm.target('/arm1/hyperarm_controller.arm.length')
    with pytest.raises(ParameterError, match='is not a live parameter'):
        arm.target('/hyperarm_controller.k1')  # another namespace's


@pytest.mark.parametrize('name, sent, typed', [
    ('k1', 30, 30.0), ('k1', 30.5, 30.5), ('enforce_gain_conditions', False, False),
    ('stale_commands', 'pause', 'pause')])
def test_a_value_from_foxglove_takes_the_schemas_type(name, sent, typed):
    node = 'hyperarm_sim' if name == 'stale_commands' else 'hyperarm_controller'
    path, got_name, value = channels.ParameterMap('/').request(
        foxglove.Parameter(f'/{node}.{name}', value=sent))
    assert (path, got_name) == (f'/{node}', name)
    assert value == typed and type(value) is type(typed)


@pytest.mark.parametrize('name, sent, rule', [
    ('hyperarm_controller.k1', 'fast', 'must be a number'),
    ('hyperarm_controller.k1', True, 'must be a number'),
    ('hyperarm_controller.k1', None, 'cannot be unset'),
    ('hyperarm_controller.k1', [1.0, 2.0], 'must be a number'),
    ('hyperarm_controller.enforce_gain_conditions', 1, 'must be true or false'),
    ('hyperarm_sim.stale_commands', 3, 'must be a string')])
def test_a_value_of_another_type_is_refused_with_the_reason(name, sent, rule):
    with pytest.raises(ParameterError, match=rule):
        channels.ParameterMap('/').request(foxglove.Parameter(f'/{name}', value=sent))


def test_a_float_goes_to_foxglove_as_a_float():
    whole = channels.foxglove_parameter('/hyperarm_controller.k1', 18.0)
    assert whole.type == foxglove.ParameterType.Float64 and whole.get_value() == 18.0
    assert channels.foxglove_parameter('/x.flag', True).get_value() is True
    assert channels.foxglove_parameter('/x.t', float('inf')).get_value() == 'inf'


@pytest.mark.parametrize('host, loopback', [('127.0.0.1', True), ('localhost', True),
                                            ('::1', True), ('0.0.0.0', False),
                                            ('192.0.2.7', False), ('arm.example', False)])
def test_only_loopback_keeps_the_server_to_this_machine(host, loopback):
    assert channels.is_loopback(host) is loopback


def test_sets_are_off_unless_allowed_and_the_gain_checks_are_never_set():
    """Any web page on the machine can reach 127.0.0.1: the view sets nothing by default."""
    assert 'read-only' in channels.set_refusal('/hyperarm_controller.k1', 'k1', False)
    assert channels.set_refusal('/hyperarm_controller.k1', 'k1', True) is None
    for allowed in (False, True):
        assert 'never set' in channels.set_refusal(
            '/hyperarm_controller.enforce_gain_conditions', 'enforce_gain_conditions', allowed)


def test_a_namespace_that_is_no_ros_namespace_is_one_line_and_exit_2(capsys):
    assert cli.main(['view', '--namespace', 'arm-1']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '--namespace' in err[0] and 'arm-1' in err[0]
