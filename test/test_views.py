"""The ready-made views (config/capture.rviz, config/foxglove_*.json): each parses, is
installed under share/, and names only topics and fields that exist: the bag layout's
message paths are evaluated on the messages of a real bag, the live layout's against the
live view's channels and the names the node sends on them."""
import ast
import json
import re
import subprocess
import sys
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
            assert cfg['followTf'] == names.FRAME_ID
        elif kind in ('Plot', 'StateTransitions'):
            assert cfg['paths'], panel_id
            paths.update({p['value']: panel_id for p in cfg['paths']})
        else:
            raise AssertionError(f'{panel_id}: a panel type this test does not check')
    return paths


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


@pytest.fixture(scope='module')
def bag_messages(tmp_path_factory):
    bag = tmp_path_factory.mktemp('views') / 'run'
    proc = subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', 'simulate', '--mcap',
                           str(bag), '--set', 'solver.duration_s=2.5'],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    out = defaultdict(list)
    with open(bag / 'run_0.mcap', 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _, channel, _, decoded in reader.iter_decoded_messages():
            out[channel.topic].append(decoded)
    return out


def test_the_bag_layout_names_only_what_a_bag_holds(bag_messages):
    paths = _message_paths(_layout('foxglove_bag.json'))
    assert {t for t in paths if '.' not in t} <= set(NODE_TOPICS)  # the 3-D topics
    for path in paths:
        values, count = _evaluate(path, bag_messages)
        assert count and len(values) == count, path  # one value in every message of its topic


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


def test_the_live_layout_names_only_the_live_views_channels():
    from tethernet_ros.capture.run import CaptureRun
    from tethernet_ros.config import load_config
    metric_names = set(CaptureRun(load_config(CONFIG_DIR / 'default.yaml')).metrics())
    blocks = streamer._BLOCKS['properties']
    paths = _message_paths(_layout('foxglove_live.json'))
    assert paths, 'no panel names a topic'
    for path in paths:
        topic = path.split('.')[0]
        if path == streamer.SCENE_TOPIC:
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
