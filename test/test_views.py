"""The ready-made views (config/capture.rviz, config/foxglove_*.json): each parses, is
installed under share/, and names only topics and fields that exist: the bag layout's
message paths (and the fields its user script reads) are evaluated on the messages of a
real capture_node bag with commands in it, and of a `tethernet simulate` bag; the live
layout's against the live view's channels and the names the node sends on them."""
import ast
import json
import re
import subprocess
import sys
import time
from collections import defaultdict

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from tethernet_ros import interface as names
from tethernet_ros.live import streamer

from conftest import CONFIG_DIR

ROOT = CONFIG_DIR.parent
RVIZ_TYPES = {'rviz_default_plugins/MarkerArray': 'visualization_msgs/msg/MarkerArray',
              'rviz_default_plugins/PoseArray': 'geometry_msgs/msg/PoseArray',
              'rviz_default_plugins/Odometry': 'nav_msgs/msg/Odometry'}
NODE_TOPICS = {names.resolved(n, block=k): kind for n, kind, *_ in names.TOPICS
               for k in range(1, 11)}


def _layout(name):
    layout = json.loads((CONFIG_DIR / name).read_text())
    assert set(layout) >= {'configById', 'layout'}

    def panels(tree):  # every panel id the layout tree shows
        return [tree] if isinstance(tree, str) else panels(tree['first']) + panels(
            tree['second'])
    shown = panels(layout['layout'])
    assert sorted(shown) == sorted(layout['configById'])  # no panel hidden, none missing
    return layout['configById']


def _message_paths(panels):
    """(topic or full message path) -> panel id, for every topic a panel names."""
    paths = {}
    for panel_id, cfg in panels.items():
        kind = panel_id.split('!')[0]
        if kind == '3D':
            paths.update({topic: panel_id for topic in cfg['topics']})
            assert cfg['followTf'] in (names.FRAME_ID, names.TARGET_FRAME), panel_id
        elif kind in ('Plot', 'StateTransitions'):
            assert cfg['paths'], panel_id
            paths.update({p['value']: panel_id for p in cfg['paths']})
        else:
            raise AssertionError(f'{panel_id}: a panel type this test does not check')
    return paths


def _followers(panels) -> dict:
    """The 3-D panels that follow the target: panel id -> config (one at least)."""
    out = {i: cfg for i, cfg in panels.items() if i.startswith('3D!')
           and cfg['followTf'] == names.TARGET_FRAME}
    assert out, 'no 3-D panel follows the target'
    for cfg in out.values():
        assert cfg['followMode'] in ('follow-position', 'follow-pose')
    return out


def _user_scripts(name) -> dict:
    """The layout's user scripts: output topic -> (input topics, the `event.message` field
    paths the script reads, e.g. `.pose.pose.position`)."""
    out = {}
    for script in json.loads((CONFIG_DIR / name).read_text())['userNodes'].values():
        code = script['sourceCode']
        inputs = re.search(r'export const inputs = \[([^\]]*)\]', code).group(1)
        output = re.search(r'export const output = "(/studio_script/[^"]+)"', code).group(1)
        out[output] = (re.findall(r'"([^"]+)"', inputs),
                       re.findall(r'event\.message((?:\.\w+)+)', code))
    return out


_STEP = re.compile(r'\.(\w+)|\[(\d+)\]|\[:\]\{(\w+)=="([^"]*)"\}')


def _evaluate(path, messages):
    """(values, messages): what a Foxglove message path selects from the decoded messages of
    its topic (attributes or dicts: `/topic.field.sub[k]`, `[:]{key=="value"}` filters) and
    how many messages the topic has. KeyError, AttributeError or IndexError if a field or an
    index does not exist."""
    topic = max((t for t in messages if path == t or path.startswith(t + '.')), key=len,
                default=None)
    if topic is None:
        raise KeyError(f'{path}: no such topic')
    rest, out = path[len(topic):], []
    if not rest:
        return messages[topic], len(messages[topic])
    for message in messages[topic]:
        values, pos = [message], 0
        while pos < len(rest):
            m = _STEP.match(rest, pos)
            assert m, f'{path}: cannot parse {rest[pos:]!r}'
            field, index, key, wanted = m.groups()
            if field is not None:
                values = [v[field] if isinstance(v, dict) else getattr(v, field) for v in values]
            elif index is not None:
                values = [v[int(index)] for v in values]
            else:
                values = [item for v in values for item in v if getattr(item, key) == wanted]
            pos = m.end()
        out += values
    return out, len(messages[topic])


def _decoded(mcap_path) -> dict:
    """Topic -> its decoded messages, in the bag's order."""
    out = defaultdict(list)
    with open(mcap_path, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages():
            out[channel.topic].append(decoded)
    return out


@pytest.fixture(scope='module')
def bag_messages(tmp_path_factory):
    bag = tmp_path_factory.mktemp('views') / 'run'
    proc = subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', 'simulate', '--mcap',
                           str(bag), '--set', 'solver.duration_s=2.5'],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return _decoded(bag / 'run_0.mcap')


@pytest.fixture(scope='module')
def node_bag(tmp_path_factory):
    """The run log of a real capture_node (lockstep: a launch and three steps) to which a
    GNC sent a wrench above chaser.max_force_n and a winch setpoint below its range (both
    clipped, test_gnc_ros.py): a node's bag, the command topics and counts among its own."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger

    from ros_harness import NODE_START_S, Client, NodeProcess, fresh_domain_id

    logs = tmp_path_factory.mktemp('node_log')
    domain = fresh_domain_id()
    node = NodeProcess(CONFIG_DIR / 'default.yaml', f'log.directory:={logs}',
                       'node.lockstep:=true', 'node.diagnostics_rate_hz:=20.0',
                       domain_id=domain)
    client = Client(domain)
    try:
        def trigger(service):
            return client.call(Trigger, names.resolved(service), timeout=NODE_START_S)
        assert trigger(names.RESET).success  # answered once the node is up
        wrench = client.node.create_publisher(WrenchStamped,
                                              names.resolved(names.CHASER_WRENCH), 10)
        winch = client.node.create_publisher(Float64, names.resolved(names.WINCH_TENSION), 10)
        deadline = time.monotonic() + 15.0  # a failure deadline
        while not (wrench.get_subscription_count() and winch.get_subscription_count()):
            assert time.monotonic() < deadline, 'the node never subscribed to its commands'
            time.sleep(0.01)  # polling the graph: no event exists for a match
        diag = client.subscribe(DiagnosticArray, names.DIAGNOSTICS)
        assert trigger(names.LAUNCH).success
        command = WrenchStamped()
        command.header.frame_id = names.FRAME_ID
        command.wrench.force.x = 1e6
        wrench.publish(command)
        winch.publish(Float64(data=-5.0))
        def received(m):  # both commands counted in the node's latest diagnostics
            counts = {kv.key: kv.value for s in (m[-1].status if m else ())
                      if s.name == COMMANDS_STATUS for kv in s.values}
            return counts.get('wrench_received') == counts.get('winch_received') == '1'
        diag.wait_for(received)
        for _ in range(3):
            assert trigger(names.STEP).success
    finally:
        client.close()
        code = node.stop()
    assert code == 0, node.output()
    (path,) = logs.glob('*/*.mcap')
    return _decoded(path)


COMMANDS_STATUS = f'{names.NODE_NAME}: commands'  # ros/messages.py commands_status


def test_the_bag_layout_names_only_what_a_bag_holds(node_bag, bag_messages):
    panels = _layout('foxglove_bag.json')
    paths = _message_paths(panels)
    scripts = _user_scripts('foxglove_bag.json')
    assert {t for t in paths if '.' not in t} - set(scripts) <= set(NODE_TOPICS)  # 3-D topics
    named = [p for p in paths if p not in scripts]
    for path in named:
        values, count = _evaluate(path, node_bag)
        assert count and len(values) == count, path  # one value in every message of its topic
    # the commands' panels have something to draw: the clipped counts the node logged
    counted = {re.search(r'key=="(\w+)"', p).group(1): _evaluate(p, node_bag)[0][-1]
               for p in named if COMMANDS_STATUS in p}
    assert counted == {'force_clipped': '1', 'torque_clipped': '0', 'winch_clipped': '1',
                       'rejected': '0', 'timed_out': '0'}, counted
    # a `tethernet simulate` bag holds the same but what only commands make: no command
    # topics, and in /diagnostics only the solver's status
    commanded = {names.resolved(n) for n, *_ in names.COMMANDS}
    for path in named:
        topic = path.split('.')[0]
        if topic in commanded:
            assert topic not in bag_messages, path
            continue
        values, count = _evaluate(path, bag_messages)
        expected = 0 if COMMANDS_STATUS in path else count
        assert count and len(values) == expected, path
    # the target is followed through the transforms a user script makes of its odometry
    # (the 3D panel follows only frames that transforms define; a bag has no /tf)
    for panel_id, cfg in _followers(panels).items():
        (source,) = [t for t in cfg['topics'] if t in scripts]
        inputs, reads = scripts[source]
        assert inputs == [names.resolved(names.TARGET_ODOM)], panel_id
        for read in reads:
            values, count = _evaluate(inputs[0] + read, node_bag)
            assert count and len(values) == count, read
        assert {'.header', '.child_frame_id', '.pose.pose.position',
                '.pose.pose.orientation'} <= set(reads)
        assert {m.child_frame_id for m in node_bag[inputs[0]]} == {cfg['followTf']}


def test_the_bag_layout_labels_each_metric_by_its_name(bag_messages):
    metrics = names.resolved(names.METRICS)
    paths = [p for cfg in _layout('foxglove_bag.json').values() for p in cfg.get('paths', [])]
    on_metrics = [p for p in paths if p['value'].startswith(metrics + '.')]
    for p in on_metrics:
        m = re.fullmatch(re.escape(metrics) + r'\.position\[(\d+)\]', p['value'])
        assert m, p['value']  # a metric is read by its index in the JointState's position
        assert names.METRIC_NAMES[int(m.group(1))] == p['label'], p
        assert bag_messages[metrics][0].name[int(m.group(1))] == p['label'], p
    # checked: every path labelled with a metric's name (counted from the labels, not the
    # topic) was one of the paths read above, and there are some (11 today: the plots of
    # deployment, tensions, target and outcome)
    labelled = [p for p in paths if p['label'] in names.METRIC_NAMES]
    assert labelled and labelled == on_metrics, (
        f'{len(labelled)} paths labelled as metrics, {len(on_metrics)} read on {metrics}')


def test_the_bag_layout_reads_the_control_state_by_its_names(node_bag, bag_messages):
    """The setpoint, the force and their limits and the mode come from `~/control/state`,
    each path `.position[k]` labelled CONTROL_NAMES[k], as both bags name it; on the node's
    bag the commands' clipping shows: asked 1e6 N and -5 N, applied at the limits."""
    control = names.resolved(names.CONTROL_STATE)
    paths = {p['value']: p['label'] for cfg in _layout('foxglove_bag.json').values()
             for p in cfg.get('paths', []) if p['value'].startswith(control + '.')}
    assert set(paths.values()) == set(names.CONTROL_NAMES)  # every value of the topic drawn
    last = {}
    for path, label in paths.items():
        m = re.fullmatch(re.escape(control) + r'\.position\[(\d+)\]', path)
        assert m and names.CONTROL_NAMES[int(m.group(1))] == label, path
        for bag in (node_bag, bag_messages):
            assert bag[control][0].name[int(m.group(1))] == label, path
        last[label] = _evaluate(path, node_bag)[0][-1]
    # test_views' node bag: the wrench and the setpoint sent, clipped to chaser.max_force_n
    # along x and to tether.setpoint_min_n (the default mission's 40 N and 1 N)
    assert (last['force_cmd_x_n'], last['force_x_n'], last['max_force_n']) == (1e6, 40.0, 40.0)
    assert (last['winch_setpoint_cmd_n'], last['winch_setpoint_n']) == (-5.0, 1.0)
    assert names.CONTROL_MODES[int(last['mode'])] == 'external'


def test_the_live_layout_names_only_the_live_views_channels():
    from tethernet_ros.capture.run import CaptureRun
    from tethernet_ros.config import load_config
    metric_names = set(CaptureRun(load_config(CONFIG_DIR / 'default.yaml')).metrics())
    blocks = streamer._BLOCKS['properties']
    panels = _layout('foxglove_live.json')
    paths = _message_paths(panels)
    assert paths, 'no panel names a topic'
    # the target's frame comes on the transforms channel (the node sends `launcher` to
    # `target` there: test_gnc_ros.py, test_the_live_view_carries_the_target_and_chaser_frames)
    for cfg in _followers(panels).values():
        assert streamer.TRANSFORMS_TOPIC in cfg['topics']
    for path in paths:
        topic = path.split('.')[0]
        if path in (streamer.SCENE_TOPIC, streamer.TRANSFORMS_TOPIC):
            continue
        m = re.fullmatch(r'(\w+)(?:\[(\d+)\])?', path[len(topic) + 1:])
        assert m, path
        if topic == streamer.METRICS_TOPIC:
            assert m.group(1) in metric_names and m.group(2) is None, path
        else:
            assert topic == streamer.BLOCKS_TOPIC, path
            assert blocks[m.group(1)]['type'] == 'array' and int(m.group(2)) < 10, path


def test_the_rviz_config_names_node_topics_of_its_displays_types():
    cfg = yaml.safe_load((CONFIG_DIR / 'capture.rviz').read_text())
    manager = cfg['Visualization Manager']
    assert manager['Global Options']['Fixed Frame'] == names.FRAME_ID
    topics = [(d['Class'], d['Topic']['Value']) for d in manager['Displays'] if 'Topic' in d]
    assert topics
    for display, topic in topics:
        assert NODE_TOPICS[topic] == RVIZ_TYPES[display], (display, topic)


def test_the_views_are_installed_with_the_package():
    tree = ast.parse((ROOT / 'setup.py').read_text())
    globs = {n.args[0].value for n in ast.walk(tree) if isinstance(n, ast.Call)
             and getattr(n.func, 'id', '') == 'glob'}
    for view in ('capture.rviz', 'foxglove_bag.json', 'foxglove_live.json'):
        assert any(re.fullmatch(g.replace('.', r'\.').replace('*', '.*'), f'config/{view}')
                   for g in globs), view
