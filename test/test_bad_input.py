"""Every command refuses bad input cleanly: exit 2, one stderr line naming the culprit, no
traceback, nothing written. Each case runs the real command in a subprocess, in an empty
working directory (which must stay empty), with its own copy of the inputs (which must stay
unchanged)."""
import os
import socket
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest

from conftest import CONFIG_DIR
from ros_harness import EXE as CAPTURE_NODE
from ros_harness import claimed_domain

DEFAULT = (CONFIG_DIR / 'default.yaml').read_text()
MCAP_MAGIC = b'\x89MCAP0\r\n'


def _campaign(body: str) -> str:
    return DEFAULT + '\ntethernet_campaign:\n' + body


def _params(old: str, new: str) -> str:
    assert old in DEFAULT
    return DEFAULT.replace(old, new, 1)


FILES = {  # name in the inputs directory -> text (str) or bytes
    'garbage.bin': b'\x00\xff\xfe binary \x89\x01',
    'empty.yaml': '',
    'bad.yaml': 'tethernet_capture: [\n',
    'list.yaml': 'tethernet_capture: {ros__parameters: [1, 2]}\n',
    'fast.yaml': _params('speed_mps: 30.0', "speed_mps: 'fast'"),
    'unknown_key.yaml': _params('speed_mps: 30.0', 'speed_mps: 30.0\n      nope: 1.0'),
    'unknown_section.yaml': _params('ros__parameters:', 'ros__parameters:\n    junk: 3'),
    'too_fast.yaml': _params('speed_mps: 30.0', 'speed_mps: 900.0'),
    'int_for_double.yaml': _params('speed_mps: 30.0', 'speed_mps: 30'),
    'float_for_int.yaml': _params('subdivisions: 1', 'subdivisions: 1.0'),
    'text.mcap': 'hello\n',
    'magic_only.mcap': MCAP_MAGIC + b'no records',
    'afile': 'an existing file\n',
    'c_runs.yaml': _campaign('  runs: abc\n'),
    'c_seed.yaml': _campaign('  seed: -3\n'),
    'c_section.yaml': _campaign('  dispersion: {}\n'),
    'c_scalar.yaml': DEFAULT + '\ntethernet_campaign: 3\n',
    'c_list.yaml': _campaign('  dispersions: [1, 2]\n'),
    'c_sd.yaml': _campaign('  dispersions:\n    launch.speed_mps: {distribution: normal, '
                           'sd: abc}\n'),
    'c_per_block.yaml': _campaign('  dispersions:\n    launch.speed_mps: {distribution: '
                                  'normal, sd: 1, per_block: maybe}\n'),
    'c_nominal.yaml': _campaign('  dispersions:\n    launch.speed_mps: {distribution: normal, '
                                'sd: 1, min: 31, max: 35}\n'),
    'c_uniform_sd.yaml': _campaign('  dispersions:\n    launch.speed_mps: {distribution: '
                                   'uniform, sd: 1, min: 20, max: 35}\n'),
    'c_pointing.yaml': _campaign('  dispersions:\n    pointing_deg: {distribution: normal, '
                                 'sd: 1, min: -80}\n'),
    'c_block_speed.yaml': _campaign('  runs: 40\n  dispersions:\n    launch.speed_mps: '
                                    '{distribution: normal, sd: 300, per_block: true}\n'),
    'c_draw.yaml': _campaign('  runs: 3\n  dispersions:\n    net.mesh_m: {distribution: '
                             'normal, sd: 0.1}\n'),
    'adir/.keep': '',
    'other_campaign/results.jsonl': '{"index": 0, "overrides": {}, "blocks": {}, '
                                    '"stowed_seed": 1}\n',
    'not_results/results.jsonl': '[1, 2, 3]\n',
    'r_bad_json/campaign.json': '{\n',
    'r_not_summary/campaign.json': '{"runs": 3}\n',
    'r_empty_sweep/sweep.json': '[]\n',
    'r_sweep_row/sweep.json': '[{"launch.speed_mps": 20.0}]\n',
}


def _write_inputs(root: Path) -> None:
    for name, content in FILES.items():
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(content, bytes):
            path.write_bytes(content)
        else:
            path.write_text(content)


def _snapshot(root: Path) -> dict:
    return {str(p.relative_to(root)): (p.stat().st_size, p.stat().st_mtime_ns)
            for p in sorted(root.rglob('*'))}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


CLI = [sys.executable, '-m', 'tethernet_ros.cli']
NODE = [str(CAPTURE_NODE), '--ros-args']
P = '{in}/'  # stands for the inputs directory

CASES = [  # (id, command, expected fragment of the one-line message[, extra env])
    # the command line itself
    ('no-command', CLI, 'the following arguments are required: command'),
    ('unknown-command', CLI + ['fly'], "invalid choice: 'fly'"),
    # simulate: the config file
    ('sim-config-missing', CLI + ['simulate', '--config', P + 'nope.yaml'],
     'cannot read config {in}/nope.yaml: No such file or directory'),
    ('sim-config-dir', CLI + ['simulate', '--config', P + 'adir'], 'Is a directory'),
    ('sim-config-binary', CLI + ['simulate', '--config', P + 'garbage.bin'],
     'garbage.bin: not a text (UTF-8) file'),
    ('sim-config-empty', CLI + ['simulate', '--config', P + 'empty.yaml'],
     'empty.yaml: expected "tethernet_capture: ros__parameters: ..."'),
    ('sim-config-bad-yaml', CLI + ['simulate', '--config', P + 'bad.yaml'],
     'bad.yaml is not valid YAML: '),
    ('sim-config-list', CLI + ['simulate', '--config', P + 'list.yaml'],
     'list.yaml: ros__parameters must be a mapping of sections'),
    ('sim-config-wrong-type', CLI + ['simulate', '--config', P + 'fast.yaml'],
     "fast.yaml: launch.speed_mps = 'fast': must be a number in [0, 500]"),
    ('sim-config-unknown-key', CLI + ['simulate', '--config', P + 'unknown_key.yaml'],
     "unknown config key 'launch.nope'; launch keys: block_mass_kg, speed_mps"),
    ('sim-config-unknown-section', CLI + ['simulate', '--config', P + 'unknown_section.yaml'],
     "unknown config section 'junk'; sections: net, launch"),
    ('sim-config-out-of-range', CLI + ['simulate', '--config', P + 'too_fast.yaml'],
     'too_fast.yaml: launch.speed_mps = 900.0: out of range, allowed [0, 500]'),
    # simulate: options
    ('sim-set-syntax', CLI + ['simulate', '--set', 'speed'], "--set 'speed': expected KEY=VALUE"),
    ('sim-set-yaml', CLI + ['simulate', '--set', 'launch.speed_mps=[1'],
     "--set 'launch.speed_mps=[1': the value is not valid YAML"),
    ('sim-set-section', CLI + ['simulate', '--set', 'nope.x=1'],
     "unknown config key 'nope.x'; sections: net, launch"),
    ('sim-ensemble-text', CLI + ['simulate', '--ensemble', 'x'],
     "argument --ensemble: invalid int value: 'x'"),
    ('sim-ensemble-zero', CLI + ['simulate', '--ensemble', '0'],
     'run.ensemble = 0: out of range, allowed [1, 1000]'),
    ('sim-seed-negative', CLI + ['simulate', '--seed', '-1'],
     'run.seed = -1: out of range, allowed [0, 2147483647]'),
    ('sim-speed-zero', CLI + ['simulate', '--set', 'launch.speed_mps=0'],
     'launch.speed_mps = 0: the blocks would never leave the cabin; allowed (0, 500]'),
    ('sim-dt-over-duration', CLI + ['simulate', '--set', 'solver.duration_s=0.02', '--set',
                                    'solver.dt_s=0.05', '--set', 'solver.record_interval_s=0.01'],
     'solver.dt_s = 0.05: must not exceed solver.duration_s = 0.02'),
    ('sim-target-encloses-launcher', CLI + ['simulate', '--set', 'target.distance_m=1',
                                            '--set', 'target.body_x_m=4'],
     'target.distance_m = 1: the target body (body_x_m = 4) would enclose the launcher'),
    ('sim-spin-axis-zero', CLI + ['simulate', '--set', 'target.spin_axis_z=0'],
     'target.spin_axis_x/y/z = 0, 0, 0'),
    ('sim-out-is-file', CLI + ['simulate', '--out', P + 'afile'],
     '--out {in}/afile: exists and is not a directory'),
    ('sim-out-under-file', CLI + ['simulate', '--out', P + 'afile/sub'],
     '--out {in}/afile/sub: {in}/afile is not a directory'),
    ('sim-mcap-dir', CLI + ['simulate', '--mcap', P + 'adir'],
     '--mcap {in}/adir: already exists'),
    ('sim-mcap-ensemble', CLI + ['simulate', '--mcap', 'run.mcap', '--ensemble', '2'],
     '--mcap logs one run: run.ensemble = 2'),
    ('sim-from-log-missing', CLI + ['simulate', '--from-log', P + 'nope.mcap'],
     '--from-log {in}/nope.mcap: no such bag directory or .mcap file'),
    ('sim-from-log-text', CLI + ['simulate', '--from-log', P + 'text.mcap'],
     'text.mcap: not an MCAP log (it does not start with the MCAP magic bytes)'),
    ('sim-from-log-empty', CLI + ['simulate', '--from-log', P + 'empty.yaml'],
     'not an MCAP log (an empty file)'),
    ('sim-from-log-no-metadata', CLI + ['simulate', '--from-log', P + 'magic_only.mcap'],
     "magic_only.mcap: no 'tethernet_run' metadata; not a tethernet run log"),
    ('sim-from-log-and-config', CLI + ['simulate', '--from-log', P + 'magic_only.mcap',
                                       '--config', str(CONFIG_DIR / 'default.yaml')],
     '--from-log takes the config from the log: drop --config'),
    # log info / recover
    ('log-info-missing', CLI + ['log', 'info', P + 'nope.mcap'], 'log {in}/nope.mcap: no such'),
    ('log-info-dir', CLI + ['log', 'info', P + 'adir'],
     'adir: no metadata.yaml and 0 .mcap files; expected a run log bag directory'),
    ('log-info-text', CLI + ['log', 'info', P + 'text.mcap'], 'text.mcap: not an MCAP log'),
    ('log-info-broken', CLI + ['log', 'info', P + 'magic_only.mcap'],
     'magic_only.mcap: not a complete MCAP file'),
    ('log-no-subcommand', CLI + ['log'], 'the following arguments are required: {info,recover}'),
    ('log-recover-missing', CLI + ['log', 'recover', P + 'nope.mcap', 'fixed.mcap'],
     'BROKEN {in}/nope.mcap: no such bag directory or .mcap file'),
    ('log-recover-text', CLI + ['log', 'recover', P + 'text.mcap', 'fixed.mcap'],
     'BROKEN {in}/text.mcap: not an MCAP log'),
    ('log-recover-fixed-exists', CLI + ['log', 'recover', P + 'magic_only.mcap', P + 'afile'],
     'FIXED {in}/afile: exists; remove it or choose another name'),
    ('log-recover-fixed-dir', CLI + ['log', 'recover', P + 'magic_only.mcap', P + 'adir'],
     'FIXED {in}/adir: is a directory'),
    ('log-recover-one-arg', CLI + ['log', 'recover', P + 'magic_only.mcap'],
     'the following arguments are required: fixed'),
    # replay, plot
    ('replay-missing', CLI + ['replay', P + 'nope.mcap'],
     'log {in}/nope.mcap: no such bag directory or .mcap file'),
    ('replay-text', CLI + ['replay', P + 'text.mcap'], 'text.mcap: not an MCAP log'),
    ('replay-no-metadata', CLI + ['replay', P + 'magic_only.mcap', '--save', 'x.rrd'],
     "no 'tethernet_run' metadata"),
    ('replay-save-dir', CLI + ['replay', P + 'magic_only.mcap', '--save', P + 'adir'],
     '--save {in}/adir: is a directory'),
    ('replay-port-range', CLI + ['replay', P + 'magic_only.mcap', '--serve', '--port', '70000'],
     "argument --port: '70000': must be an integer in [1, 65535]"),
    ('replay-port-without-serve', CLI + ['replay', P + 'magic_only.mcap', '--port', '9000'],
     '--port applies to --serve only'),
    ('replay-save-and-spawn', CLI + ['replay', P + 'magic_only.mcap', '--save', 'x.rrd',
                                     '--spawn'], 'not allowed with argument --save'),
    ('plot-no-out', CLI + ['plot', P + 'magic_only.mcap'],
     'the following arguments are required: --out'),
    ('plot-missing', CLI + ['plot', P + 'nope.mcap', '--out', 'plots'],
     'no such bag directory or .mcap file'),
    ('plot-out-is-file', CLI + ['plot', P + 'magic_only.mcap', '--out', P + 'afile'],
     '--out {in}/afile: exists and is not a directory'),
    ('plot-no-metadata', CLI + ['plot', P + 'magic_only.mcap', '--out', 'plots'],
     "no 'tethernet_run' metadata"),
    # ballistics
    ('ballistics-config-missing', CLI + ['ballistics', '--config', P + 'nope.yaml'],
     'cannot read config'),
    ('ballistics-speed-zero', CLI + ['ballistics', '--set', 'launch.speed_mps=0'],
     'launch.speed_mps = 0'),
    ('ballistics-out-is-file', CLI + ['ballistics', '--out', P + 'afile'],
     '--out {in}/afile: exists and is not a directory'),
    # sweep
    ('sweep-no-vary', CLI + ['sweep'], 'the following arguments are required: --vary'),
    ('sweep-vary-syntax', CLI + ['sweep', '--vary', 'launch.speed_mps'],
     "--vary 'launch.speed_mps': expected KEY=VALUE"),
    ('sweep-vary-empty', CLI + ['sweep', '--vary', 'launch.speed_mps='],
     "--vary 'launch.speed_mps=': give at least one value"),
    ('sweep-vary-unknown', CLI + ['sweep', '--vary', 'launch.nope=1,2'],
     "--vary 'launch.nope=1,2': unknown config key 'launch.nope'"),
    ('sweep-vary-range', CLI + ['sweep', '--vary', 'launch.speed_mps=20,1000'],
     'launch.speed_mps = 1000.0: out of range, allowed [0, 500]'),
    ('sweep-vary-not-sweepable', CLI + ['sweep', '--vary', 'run.seed=1,2'],
     'run.seed cannot be swept'),
    ('sweep-vary-twice', CLI + ['sweep', '--vary', 'launch.speed_mps=20',
                                '--vary', 'launch.speed_mps=30'],
     'launch.speed_mps is already varied'),
    ('sweep-grid-point', CLI + ['sweep', '--vary', 'net.mesh_m=0.8,0.7'],
     'sweep point net.mesh_m=0.7: net.length_m = 16: must be a whole multiple'),
    ('sweep-ensemble-zero', CLI + ['sweep', '--vary', 'launch.speed_mps=20', '--ensemble', '0'],
     "argument --ensemble: '0': must be an integer in [1, 1000]"),
    ('sweep-seed-negative', CLI + ['sweep', '--vary', 'launch.speed_mps=20', '--seed', '-1'],
     "argument --seed: '-1': must be an integer in [0, 2147483647]"),
    ('sweep-set-run', CLI + ['sweep', '--vary', 'launch.speed_mps=20', '--set', 'run.seed=3'],
     '--set run.* has no effect here'),
    ('sweep-vary-inert', CLI + ['sweep', '--vary', 'closing.delay_s=0,1'],
     'closing.delay_s is used only with closing.trigger=delay (this config has '
     'closing.trigger=blocks); add --set closing.trigger=delay'),
    ('sweep-out-is-file', CLI + ['sweep', '--vary', 'launch.speed_mps=20', '--out',
                                 P + 'afile'], '--out {in}/afile: exists and is not a directory'),
    # campaign: the file
    ('campaign-no-config', CLI + ['campaign'], 'the following arguments are required: --config'),
    ('campaign-missing', CLI + ['campaign', '--config', P + 'nope.yaml'],
     'cannot read campaign file {in}/nope.yaml'),
    ('campaign-binary', CLI + ['campaign', '--config', P + 'garbage.bin'],
     'not a text (UTF-8) file'),
    ('campaign-runs-type', CLI + ['campaign', '--config', P + 'c_runs.yaml'],
     "tethernet_campaign.runs = 'abc': must be an integer in [1, 1000000]"),
    ('campaign-seed-range', CLI + ['campaign', '--config', P + 'c_seed.yaml'],
     'tethernet_campaign.seed = -3: must be an integer in [0, 2147483647]'),
    ('campaign-unknown-key', CLI + ['campaign', '--config', P + 'c_section.yaml'],
     "tethernet_campaign: unknown key(s) ['dispersion']; allowed: runs, seed, dispersions"),
    ('campaign-not-mapping', CLI + ['campaign', '--config', P + 'c_scalar.yaml'],
     'tethernet_campaign must be a mapping of runs, seed, dispersions'),
    ('campaign-dispersions-list', CLI + ['campaign', '--config', P + 'c_list.yaml'],
     'tethernet_campaign.dispersions: expected a mapping'),
    ('campaign-sd-type', CLI + ['campaign', '--config', P + 'c_sd.yaml'],
     "dispersions.launch.speed_mps.sd = 'abc': must be a number"),
    ('campaign-per-block-type', CLI + ['campaign', '--config', P + 'c_per_block.yaml'],
     "launch.speed_mps.per_block = 'maybe': must be true or false"),
    ('campaign-nominal-outside', CLI + ['campaign', '--config', P + 'c_nominal.yaml'],
     'the nominal value 30 lies outside [min, max] = [31, 35]'),
    ('campaign-uniform-sd', CLI + ['campaign', '--config', P + 'c_uniform_sd.yaml'],
     'a uniform dispersion takes min and max, not sd'),
    ('campaign-pointing-limit', CLI + ['campaign', '--config', P + 'c_pointing.yaml'],
     'pointing_deg.min = -80: allowed [-45, 45]'),
    ('campaign-invalid-draw', CLI + ['campaign', '--config', P + 'c_draw.yaml'],
     'run 0 (seed 0) draws an invalid config: net.length_m = 16: must be a whole multiple'),
    ('campaign-block-speed-zero', CLI + ['campaign', '--config', P + 'c_block_speed.yaml'],
     'run 0 (seed 0) draws an invalid config: block 2: launch.speed_mps = 0: the blocks '
     'would never leave the cabin; allowed (0, 500]'),
    # campaign: options and output
    ('campaign-runs-zero', CLI + ['campaign', '--config', P + 'c_draw.yaml', '--runs', '0'],
     "argument --runs: '0': must be an integer in [1, 1000000]"),
    ('campaign-workers-zero', CLI + ['campaign', '--config', P + 'c_draw.yaml', '--workers',
                                     '0'], "argument --workers: '0': must be an integer in [1, "),
    ('campaign-seed-text', CLI + ['campaign', '--config', P + 'c_draw.yaml', '--seed', 'x'],
     "argument --seed: 'x': must be an integer"),
    ('campaign-set-range', CLI + ['campaign', '--config', str(CONFIG_DIR / 'campaign.yaml'),
                                  '--set', 'solver.duration_s=-1'],
     'solver.duration_s = -1.0: out of range, allowed [0.01, 7200]'),
    ('campaign-out-is-file', CLI + ['campaign', '--config', str(CONFIG_DIR / 'campaign.yaml'),
                                    '--out', P + 'afile'], 'exists and is not a directory'),
    ('campaign-other-results', CLI + ['campaign', '--config', str(CONFIG_DIR / 'campaign.yaml'),
                                      '--runs', '2', '--out', P + 'other_campaign'],
     'other_campaign: holds results of another campaign (its run 0 differs'),
    ('campaign-not-results', CLI + ['campaign', '--config', str(CONFIG_DIR / 'campaign.yaml'),
                                    '--runs', '2', '--out', P + 'not_results'],
     'results.jsonl, line 1: not a campaign result'),
    ('campaign-scheduler-syntax', CLI + ['campaign', '--config', str(CONFIG_DIR / 'campaign.yaml'),
                                         '--scheduler', 'my-cluster'],
     "--scheduler 'my-cluster': expected tcp://HOST:PORT"),
    ('campaign-scheduler-and-workers', CLI + ['campaign', '--config',
                                              str(CONFIG_DIR / 'campaign.yaml'), '--scheduler',
                                              'tcp://127.0.0.1:8786', '--workers', '2'],
     '--workers starts a local cluster: drop it with --scheduler'),
    ('campaign-scheduler-absent', CLI + ['campaign', '--config', str(CONFIG_DIR / 'campaign.yaml'),
                                         '--runs', '2', '--scheduler',
                                         'tcp://127.0.0.1:{port}'],
     'Dask scheduler tcp://127.0.0.1:{port}: no answer',
     {'DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT': '2s'}),
    # report
    ('report-missing', CLI + ['report', P + 'nope'], '{in}/nope: no such directory'),
    ('report-file', CLI + ['report', P + 'afile'], '{in}/afile: not a directory'),
    ('report-not-campaign', CLI + ['report', P + 'adir'],
     'adir: not a campaign or sweep directory (it has no campaign.json or sweep.json)'),
    ('report-bad-json', CLI + ['report', P + 'r_bad_json'], 'campaign.json: not valid JSON'),
    ('report-not-summary', CLI + ['report', P + 'r_not_summary'],
     'campaign.json: not a campaign summary (no capture_probability'),
    ('report-empty-sweep', CLI + ['report', P + 'r_empty_sweep'],
     'sweep.json: not a sweep table (a non-empty list of rows)'),
    ('report-sweep-row', CLI + ['report', P + 'r_sweep_row'],
     'sweep.json: row 0 is not a sweep row (no max_long_side_m'),
    # mission
    ('mission-domain-text', CLI + ['mission'], "ROS_DOMAIN_ID = 'abc': must be an integer in "
     '[0, 232]', {'ROS_DOMAIN_ID': 'abc'}),
    ('mission-domain-range', CLI + ['mission'], "ROS_DOMAIN_ID = '500'",
     {'ROS_DOMAIN_ID': '500'}),
    ('mission-discovery-range', CLI + ['mission'],
     "ROS_AUTOMATIC_DISCOVERY_RANGE = 'NETWORK': must be one of SUBNET, LOCALHOST",
     {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'NETWORK'}),
    ('mission-out-is-file', CLI + ['mission', '--out', P + 'afile'],
     '--out {in}/afile: exists and is not a directory'),
    ('mission-config-missing', CLI + ['mission', '--config', P + 'nope.yaml'],
     'cannot read config'),
    ('mission-speed-zero', CLI + ['mission', '--set', 'launch.speed_mps=0'],
     'launch.speed_mps = 0'),
    # capture_node
    ('node-stray-argument', [str(CAPTURE_NODE), 'config/default.yaml'],
     "unexpected argument 'config/default.yaml'; usage: capture_node"),
    ('node-params-missing', NODE + ['--params-file', P + 'nope.yaml'],
     'cannot read params file {in}/nope.yaml: No such file or directory'),
    ('node-params-dir', NODE + ['--params-file', P + 'adir'], 'Is a directory'),
    ('node-params-binary', NODE + ['--params-file', P + 'garbage.bin'],
     'not a text (UTF-8) file'),
    ('node-params-empty', NODE + ['--params-file', P + 'empty.yaml'],
     'params file {in}/empty.yaml: expected "tethernet_capture: ros__parameters: ..."'),
    ('node-params-bad-yaml', NODE + ['--params-file', P + 'bad.yaml'], 'is not valid YAML'),
    ('node-params-int-for-double', NODE + ['--params-file', P + 'int_for_double.yaml'],
     'launch.speed_mps = 30: a double parameter, write 30.0'),
    ('node-params-float-for-int', NODE + ['--params-file', P + 'float_for_int.yaml'],
     'net.subdivisions = 1.0: an integer parameter'),
    ('node-params-unknown-key', NODE + ['--params-file', P + 'unknown_key.yaml'],
     "unknown config key 'launch.nope'"),
    ('node-params-unknown-section', NODE + ['--params-file', P + 'unknown_section.yaml'],
     "unknown config section 'junk'"),
    ('node-params-file-no-value', NODE + ['--params-file'], '--params-file needs a value'),
    ('node-p-syntax', NODE + ['-p', 'launch.speed_mps'],
     "-p 'launch.speed_mps': expected KEY:=VALUE"),
    ('node-p-type', NODE + ['-p', 'launch.speed_mps:=fast'],
     "-p launch.speed_mps:=fast: launch.speed_mps = 'fast': must be a number in [0, 500]"),
    ('node-p-int-for-double', NODE + ['-p', 'launch.speed_mps:=30'], 'write 30.0'),
    ('node-p-range', NODE + ['-p', 'launch.speed_mps:=900.0'],
     'launch.speed_mps = 900.0: out of range, allowed [0, 500]'),
    ('node-p-unknown', NODE + ['-p', 'launch.nope:=1.0'], "unknown config key 'launch.nope'"),
    ('node-p-cross-key', NODE + ['-p', 'net.mesh_m:=0.7'],
     'net.length_m = 16: must be a whole multiple (>= 2) of net.mesh_m = 0.7'),
    ('node-unknown-ros-flag', NODE + ['--bogus'], "unknown ROS argument '--bogus'"),
    ('node-log-level', NODE + ['--log-level', 'loud'], "--log-level 'loud': the level must be"),
    ('node-domain-id', [str(CAPTURE_NODE)], "ROS_DOMAIN_ID = 'x1'", {'ROS_DOMAIN_ID': 'x1'}),
]


@dataclass
class Outcome:
    proc: subprocess.CompletedProcess
    fragment: str
    inputs_before: dict
    inputs_after: dict
    written: list


def _run(case, root: Path) -> Outcome:
    """One case in its own working directory, with its own copy of the inputs."""
    _, command, fragment, *extra = case
    inputs, cwd = root / 'in', root / 'cwd'
    _write_inputs(inputs)
    cwd.mkdir()
    subs = {'{in}': str(inputs), '{port}': str(_free_port())}

    def fill(text: str) -> str:
        for key, value in subs.items():
            text = text.replace(key, value)
        return text

    before = _snapshot(inputs)
    with claimed_domain() as domain:
        env = {**os.environ, 'ROS_DOMAIN_ID': str(domain),
               'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', **(extra[0] if extra else {})}
        proc = subprocess.run([fill(a) for a in command], cwd=cwd, env=env,
                              capture_output=True, text=True, timeout=120)
    return Outcome(proc, fill(fragment), before, _snapshot(inputs), list(cwd.iterdir()))


@pytest.fixture(scope='module')
def outcomes(request, tmp_path_factory) -> dict[str, Outcome]:
    """The selected cases, run a few at a time (each is a short process start)."""
    selected = [item.callspec.params['case'] for item in request.session.items
                if item.module is sys.modules[__name__] and hasattr(item, 'callspec')]
    root = tmp_path_factory.mktemp('bad_input')
    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = {case[0]: pool.submit(_run, case, root / case[0]) for case in selected}
        return {name: future.result() for name, future in futures.items()}


@pytest.mark.parametrize('case', CASES, ids=[c[0] for c in CASES])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(case, outcomes):
    out = outcomes[case[0]]
    lines = out.proc.stderr.strip().splitlines()
    assert out.proc.returncode == 2, out.proc.stderr
    assert len(lines) == 1, out.proc.stderr
    assert out.fragment in lines[0]
    assert 'Traceback' not in out.proc.stderr
    assert out.written == []                        # nothing where the command ran
    assert out.inputs_after == out.inputs_before    # nor next to its inputs


def test_a_wide_dispersion_draws_only_values_its_key_allows(tmp_path):
    """A normal draw is clipped to the key's allowed range, so every run is a valid config
    (parse_spec checks each run's draws before any runs)."""
    from tethernet_ros.rehearsal.campaign import draw, parse_spec
    path = tmp_path / 'wide.yaml'
    path.write_text(_campaign('  dispersions:\n'
                              '    target.spin_axis_x: {distribution: normal, sd: 5}\n'
                              '    launch.speed_mps: {distribution: normal, sd: 5, min: 10, '
                              'max: 50, per_block: true}\n'))
    spec = parse_spec(path, runs=40, seed=1)
    draws = [draw(spec, i) for i in range(spec.runs)]
    axis = [d['overrides']['target.spin_axis_x'] for d in draws]
    speeds = [v for d in draws for v in d['blocks']['launch.speed_mps']]
    assert min(axis) == -1.0 and max(axis) == 1.0
    assert 10.0 <= min(speeds) < 30.0 < max(speeds) <= 50.0


def test_a_blocks_draw_passes_the_checks_of_a_single_run(tmp_path):
    """Per-block draws are clipped to the key's range [0, 500], but a single run refuses a
    speed of 0: so does the campaign, naming the run, the block and the field, before any
    run starts. The run and block named are the first to draw 0, found by drawing the same
    numbers here (run k's generator is seeded with (campaign seed, k))."""
    import re

    import numpy as np

    from tethernet_ros.config import ConfigError
    from tethernet_ros.rehearsal.campaign import parse_spec
    path = tmp_path / 'wide.yaml'
    path.write_text(_campaign('  dispersions:\n    launch.speed_mps: {distribution: normal, '
                              'sd: 300, per_block: true}\n'))
    with pytest.raises(ConfigError) as refused:
        parse_spec(path, runs=40, seed=1)
    found = re.search(r'run (\d+) \(seed 1\) draws an invalid config: block (\d+): '
                      r'launch\.speed_mps = 0: the blocks would never leave the cabin',
                      str(refused.value))
    assert found, refused.value
    for run in range(40):
        speeds = np.clip(np.random.default_rng([1, run]).normal(30.0, 300.0, 10), 0.0, 500.0)
        if np.any(speeds == 0.0):
            break
    assert (int(found[1]), int(found[2])) == (run, int(np.argmax(speeds == 0.0)) + 1)
