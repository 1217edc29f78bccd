"""CaptureRun: the capture rules without DDS, and the same answer from every front end."""
import json
import subprocess
import sys

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from tethernet_ros import interface as names
from tethernet_ros.capture.run import (
    CAPTURED,
    CLOSING,
    CONTACT,
    DEPLOYING,
    DIVERGED,
    ENDED,
    IDLE,
    MISSED,
    WING_STRIKE,
    CaptureRun,
    RunStateError,
)
from tethernet_ros.capture.simulation import simulate
from tethernet_ros.config import load_config
from tethernet_ros.errors import DivergenceError
from tethernet_ros.logs.bag import resolve

from conftest import CONFIG_DIR, ROOT
from ros_harness import NODE_START_S, Client, NodeProcess, fresh_domain_id

MISSION = CONFIG_DIR / 'default.yaml'
WING_THEN_WRAP = ROOT / 'test' / 'wing_then_wrap.yaml'
FLAGS = ('result', 'wrapped', 'wing_strike', 'missed')


def _states(run: CaptureRun, chunk: int) -> list[str]:
    """Launch and advance in chunks to the end; the distinct states in order."""
    seen = [run.state]
    run.launch()
    while run.running:
        run.advance(chunk)
        if run.state != seen[-1]:
            seen.append(run.state)
    return seen


def test_default_mission_goes_through_its_states_in_order():
    run = CaptureRun(load_config(MISSION, ['solver.duration_s=2.5']))
    assert _states(run, 37) == [IDLE, DEPLOYING, CONTACT, CLOSING, CAPTURED]
    assert run.finished and run.solver.steps == run.end_step
    assert run.time_s == pytest.approx(2.5, abs=run.stride * run.solver.dt_s / 2)
    assert run.advance(100) == 0  # the run is over: the clock holds
    metrics = run.metrics()
    assert tuple(metrics) == names.METRIC_NAMES
    assert metrics['wrapped'] == 1.0 and metrics['wing_strike'] == 0.0
    assert metrics['missed'] == 0.0 and metrics['first_contact_s'] > 1.0
    out = run.outcome()
    assert out['result'] == 'captured' and out['wrap_time_s'] == run.wrap_time_s
    # the wrap is recorded on a record instant
    assert (run.wrap_time_s / (run.stride * run.solver.dt_s)) % 1 == pytest.approx(0, abs=1e-6)


@pytest.mark.parametrize('overrides, states, result', [
    (['target.offset_y_m=30', 'solver.duration_s=2.0'], [IDLE, DEPLOYING, MISSED], 'missed'),
    (['solver.duration_s=1.7'], [IDLE, DEPLOYING, CONTACT, ENDED], 'contact without wrap'),
])
def test_a_run_ends_in_the_state_of_its_result(overrides, states, result):
    run = CaptureRun(load_config(MISSION, overrides))
    assert _states(run, 50) == states
    assert run.outcome()['result'] == result
    assert run.metrics()['missed'] == float(result == 'missed')


def test_launch_pause_resume_and_finish():
    cfg = load_config(MISSION, ['target.enabled=false', 'contact.self_enabled=false',
                                'solver.duration_s=0.1'])
    run = CaptureRun(cfg)
    with pytest.raises(RunStateError, match='nothing to pause or resume in state "idle"'):
        run.pause(True)
    assert run.advance(10) == 0 and run.time_s == 0.0  # not launched
    run.launch()
    with pytest.raises(RunStateError, match='cannot launch in state "deploying"'):
        run.launch()
    assert run.advance(10) == 10
    run.pause(True)
    assert not run.running and run.advance(10) == 0 and run.solver.steps == 10
    with pytest.raises(RunStateError, match='already paused'):
        run.pause(True)
    run.pause(False)
    with pytest.raises(RunStateError, match='not paused'):
        run.pause(False)
    assert run.advance(10**6) == run.end_step - 10  # never past the end
    assert run.finished and run.state == ENDED and run.outcome() is None
    with pytest.raises(RunStateError, match=r'\(run finished\)'):
        run.pause(True)
    metrics = run.metrics()
    assert tuple(metrics) == names.METRIC_NAMES and metrics['wrapped'] == -1.0


def test_divergence_stops_the_run_in_the_diverged_state():
    cfg = load_config(MISSION, ['target.enabled=false', 'contact.self_enabled=false',
                                'solver.cfl_fraction=1.0', 'solver.damping_ratio=0.0',
                                'launch.unfold_resistance_n=0.0', 'solver.duration_s=20.0'])
    run = CaptureRun(cfg)
    run.launch()
    while run.running:
        run.advance(1000)
    assert run.state == DIVERGED and not run.finished
    assert isinstance(run.divergence, DivergenceError) and 'diverged at t =' in run.error
    assert run.advance(1000) == 0
    with pytest.raises(DivergenceError):
        simulate(cfg)  # simulate raises it


# -- wing strike, then wrap: one answer from every front end ---------------------------------
@pytest.fixture(scope='module')
def wing_case():
    cfg = load_config(WING_THEN_WRAP)
    result = simulate(cfg)
    return cfg, result.outcome, result.dt_s * CaptureRun(cfg).stride


def _same(outcome: dict, reference: dict, interval_s: float) -> None:
    assert {k: outcome[k] for k in FLAGS} == {k: reference[k] for k in FLAGS}
    assert outcome['wrap_time_s'] == pytest.approx(reference['wrap_time_s'], abs=interval_s)


def _metric_flags(metrics: dict) -> dict:
    return {k: metrics[k] for k in ('wrapped', 'wing_strike', 'missed')}


WANT_METRICS = {'wrapped': 1.0, 'wing_strike': 1.0, 'missed': 0.0}


def test_the_case_strikes_a_wing_before_it_wraps(wing_case):
    _, out, _ = wing_case
    assert out['first_contact_s'] < out['wing_strike_time_s'] < out['wrap_time_s']
    assert out['wrapped'] and out['wing_strike'] and not out['captured']
    assert out['result'] == 'wing strike'


def test_capture_run_in_odd_chunks_agrees_with_simulate(wing_case):
    cfg, out, interval = wing_case
    run = CaptureRun(cfg)
    assert _states(run, 7) == [IDLE, DEPLOYING, CONTACT, WING_STRIKE]
    _same(run.outcome(), out, interval)
    assert run.wrap_time_s == out['wrap_time_s']  # the same record instant
    assert _metric_flags(run.metrics()) == WANT_METRICS


def _log(path):
    """(outcome in the log's result metadata, last ~/metrics values) of a run log (its bag
    directory or .mcap)."""
    with open(resolve(path), 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        last = None
        for _, _, _, msg in reader.iter_decoded_messages(topics=[names.resolved(names.METRICS)]):
            last = dict(zip(msg.name, msg.position))
    return json.loads(meta['tethernet_result']['json'])['outcome'], last


def test_simulate_mcap_log_agrees(wing_case, tmp_path):
    _, out, interval = wing_case
    path = tmp_path / 'run.mcap'
    proc = subprocess.run([sys.executable, '-m', 'tethernet_ros.cli', 'simulate', '--config',
                           str(WING_THEN_WRAP), '--mcap', str(path), '--json'],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    _same(json.loads(proc.stdout)['outcome'], out, interval)
    logged, metrics = _log(path)
    _same(logged, out, interval)
    assert _metric_flags(metrics) == WANT_METRICS


def _values(diag) -> dict:
    return {kv.key: kv.value for kv in diag.status[0].values}


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def test_the_node_agrees_over_dds(wing_case, tmp_path):
    _, out, interval = wing_case
    domain = fresh_domain_id()
    node = NodeProcess(WING_THEN_WRAP, f'log.directory:={tmp_path}',
                       'node.real_time_factor:=1.0', domain_id=domain)
    client = Client(domain)
    try:
        diag = client.subscribe(DiagnosticArray, names.DIAGNOSTICS)
        metrics = client.subscribe(JointState, names.resolved(names.METRICS))
        client.call(Trigger, names.resolved(names.RESET), timeout=NODE_START_S)  # the node is up
        assert client.call(Trigger, names.resolved(names.LAUNCH)).success
        done = diag.wait_for(lambda m: next((_values(d) for d in m
                                             if _values(d)['finished'] == 'True'), None),
                             timeout=120.0)
        assert done['state'] == WING_STRIKE
        end = float(done['sim_time_s']) - 1e-4  # the clock holds at the end
        final = metrics.wait_for(lambda m: next((x for x in m if _stamp(x) >= end), None))
        assert _metric_flags(dict(zip(final.name, final.position))) == WANT_METRICS
    finally:
        client.close()
        assert node.stop() == 0, node.output()
    (path,) = tmp_path.glob('tethernet_*')  # the node's bag directory
    logged, last = _log(path)
    _same(logged, out, interval)
    assert _metric_flags(last) == WANT_METRICS
