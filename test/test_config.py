"""Configuration: one schema, validated once, clear errors naming key and range."""
import dataclasses
import subprocess
import sys

import pytest

from tethernet_ros.cli.main import main
from tethernet_ros.config import FIELDS, Config, dump_params_file, load_config, validate_value
from tethernet_ros.errors import ConfigError, ConfigWarning

from conftest import CONFIG_DIR


def test_shipped_configs_load_and_are_complete():
    for path in CONFIG_DIR.glob('*.yaml'):
        cfg = load_config(path)
        assert set(cfg.flat()) == set(FIELDS)


def test_paper_config_is_the_papers_baseline(paper_config_path):
    cfg = load_config(paper_config_path)
    assert cfg.launch.block_mass_kg == 0.17 and cfg.launch.speed_mps == 30.0
    assert cfg.environment.gravity_mps2 == 0.0
    assert (cfg.net.length_m, cfg.net.width_m, cfg.net.mesh_m) == (16.0, 8.0, 0.8)


def test_override_applies_and_is_typed():
    cfg = load_config(overrides=['launch.speed_mps=20', 'net.subdivisions=2'])
    assert cfg.launch.speed_mps == 20.0 and isinstance(cfg.launch.speed_mps, float)
    assert cfg.net.subdivisions == 2


@pytest.mark.parametrize('text, fragment', [
    ('launch.speed_mps=-1', 'launch.speed_mps = -1.0: out of range, allowed [0, 500]'),
    ('net.subdivisions=2.5', 'net.subdivisions = 2.5: must be an integer in [1, 16]'),
    ('net.subdivisions=0', 'allowed [1, 16]'),
    ('solver.dt_s=abc', "solver.dt_s = 'abc': must be a number in [0, 0.1]"),
    ('launch.speed=3', "unknown config key 'launch.speed'"),
    ('speed', 'expected KEY=VALUE'),
    ('net.mesh_m=0.7', 'must be a whole multiple'),
])
def test_bad_values_name_key_and_range(text, fragment):
    with pytest.raises(ConfigError) as err:
        load_config(overrides=[text])
    assert fragment in str(err.value)


def test_bad_file_layout_is_refused(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('net: {length_m: 16.0}\n')
    with pytest.raises(ConfigError, match='ros__parameters'):
        load_config(bad)
    bad.write_text('tethernet_capture:\n  ros__parameters:\n    net: {length_m: -3.0}\n')
    with pytest.raises(ConfigError, match=r'net.length_m = -3.0: out of range, allowed \[1, 200\]'):
        load_config(bad)


def test_dump_round_trips(tmp_path):
    cfg = load_config(overrides=['launch.block_mass_kg=0.19'])
    path = tmp_path / 'round.yaml'
    path.write_text(dump_params_file(cfg))
    assert load_config(path) == cfg


def test_validate_value_rejects_bool_for_number():
    with pytest.raises(ConfigError):
        validate_value('launch.speed_mps', True)


def test_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Config().net.length_m = 3.0  # type: ignore[misc]


def test_cli_bad_value_exits_2_without_traceback():
    proc = subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', 'simulate', '--set',
                           'launch.speed_mps=900'], capture_output=True, text=True)
    assert proc.returncode == 2
    assert 'launch.speed_mps = 900' in proc.stderr and 'allowed [0, 500]' in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_cli_refused_dt_exits_2(capsys):
    assert main(['simulate', '--set', 'solver.dt_s=0.05']) == 2
    err = capsys.readouterr().err
    assert 'exceeds the stable step' in err


def test_builtin_defaults_are_config_default_yaml():
    assert load_config(CONFIG_DIR / 'default.yaml') == Config()


def test_docs_config_reference_is_generated_from_the_schema():
    from tethernet_ros.config import reference_markdown
    page = (CONFIG_DIR.parent / 'docs' / 'config.md').read_text()
    block = page.split('<!-- config-reference:start -->\n')[1].split(
        '<!-- config-reference:end -->')[0]
    assert block == reference_markdown()


@pytest.mark.parametrize('overrides, fragment', [
    (['launch.speed_mps=0'], 'launch.speed_mps = 0: the blocks would never leave the cabin'),
    (['solver.duration_s=0.02', 'solver.dt_s=0.05'], 'solver.dt_s = 0.05: must not exceed'),
    (['target.distance_m=1', 'target.body_x_m=4'], 'would enclose the launcher'),
])
def test_meaningless_configs_are_refused(overrides, fragment):
    with pytest.raises(ConfigError) as err:
        load_config(overrides=overrides)
    assert fragment in str(err.value)


def test_a_target_beside_the_launcher_is_allowed():
    cfg = load_config(overrides=['target.distance_m=1', 'target.body_x_m=4',
                                 'target.offset_y_m=20'])
    assert cfg.target.distance_m == 1.0


@pytest.mark.parametrize('overrides, fragment', [
    (['launch.angle_deg=0'], 'the net will not open'),
    (['launch.speed_mps=5', 'solver.duration_s=4'], 'the net cannot reach it'),
    (['capture.wrap_contact_s=5', 'solver.duration_s=4'], 'no run can be captured'),
])
def test_surprising_configs_warn_and_load(overrides, fragment):
    with pytest.warns(ConfigWarning, match=fragment):
        cfg = load_config(overrides=overrides)
    assert cfg.flat()[overrides[0].split('=')[0]] == float(overrides[0].split('=')[1])


def test_defaults_and_shipped_configs_do_not_warn(recwarn):
    for path in CONFIG_DIR.glob('*.yaml'):
        load_config(path)
    assert not [w for w in recwarn if issubclass(w.category, ConfigWarning)]


def test_out_of_reach_is_not_warned_with_gravity():
    """Gravity along the launch axis can carry the net further: no warning then."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter('error', ConfigWarning)
        load_config(overrides=['launch.speed_mps=5', 'environment.gravity_mps2=9.81',
                               'environment.elevation_deg=-90'])


def test_file_errors_name_the_file_and_the_key(tmp_path):
    path = tmp_path / 'run.yaml'
    path.write_text('tethernet_capture:\n  ros__parameters:\n    launch: {speed_mps: 900.0}\n')
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert str(err.value).startswith(f'config {path}: launch.speed_mps = 900.0: out of range')


def test_params_file_may_use_dotted_keys_and_ros_node_parameters(tmp_path):
    path = tmp_path / 'ros.yaml'
    path.write_text('/**:\n  ros__parameters:\n    use_sim_time: true\n'
                    '    launch.speed_mps: 20.0\n    net: {subdivisions: 2}\n')
    cfg = load_config(path)
    assert cfg.launch.speed_mps == 20.0 and cfg.net.subdivisions == 2


def test_yaml_errors_are_one_line_with_the_place(tmp_path):
    path = tmp_path / 'broken.yaml'
    path.write_text('tethernet_capture:\n  ros__parameters: {net: [1, }\n')
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert '\n' not in str(err.value) and 'at line 2, column' in str(err.value)


def test_log_extra_topics_are_parsed_and_bad_entries_named():
    from tethernet_ros.config import recorded_topics
    from tethernet_ros.interface import ESTIMATE_ERROR, ESTIMATE_ODOM
    # the default: the example GNC node's estimate and its error, in order
    assert recorded_topics(Config().log.extra_topics) == {
        ESTIMATE_ODOM: 'nav_msgs/msg/Odometry', ESTIMATE_ERROR: 'sensor_msgs/msg/JointState'}
    assert recorded_topics('none') == {}
    assert recorded_topics(' /my_gnc/plan:nav_msgs/msg/Path , /a:std_msgs/msg/Float64') == {
        '/my_gnc/plan': 'nav_msgs/msg/Path', '/a': 'std_msgs/msg/Float64'}
    for text, why in (('my_gnc/plan:nav_msgs/msg/Path', 'not topic:package/msg/Type'),
                      ('/a:Float64', 'not topic:package/msg/Type'),
                      ('/tethernet_capture/metrics:sensor_msgs/msg/JointState', 'own topics'),
                      ('/a:std_msgs/msg/Float64,/a:std_msgs/msg/Float64', 'listed twice')):
        with pytest.raises(ConfigError) as err:
            load_config(overrides=[f'log.extra_topics={text}'])
        assert str(err.value).startswith('log.extra_topics: ') and why in str(err.value)
