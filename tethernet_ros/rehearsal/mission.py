"""`tethernet mission`: the capture mission end to end, no ROS install needed.

Starts capture_node (its own ROS_DOMAIN_ID, DDS on localhost), launches, waits for the run to
end, stops the node (which finalises its log, a rosbag2 bag directory in <out>/logs),
converts the log into a rerun recording and PNGs, and reports the outcome, the indices and
every file written (the bag directory first).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from tethernet_ros import interface as names
from tethernet_ros.config import Config, dump_params_file
from tethernet_ros.errors import TethernetError
from tethernet_ros.rehearsal import ros_env

START_TIMEOUT_S = 300.0  # a first start compiles the kernels (over 120 s on 2 loaded cores)


class MissionError(TethernetError):
    """The mission could not be run to its end."""


Progress = Callable[[float, str], None]
"""Told the simulated time (s) and what is happening: the run's state, then each stage after it."""


def _wait_for_end(domain_id: int, timeout_s: float, progress: Progress) -> tuple[str, float]:
    """The run's last state and simulated time (s), once the node reports it ended."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    from tethernet_ros.capture.run import IDLE

    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain_id)
    node = rclpy.create_node('tethernet_mission', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    launched, done, state = threading.Event(), threading.Event(), {}

    def on_diag(msg):
        values = {kv.key: kv.value for kv in msg.status[0].values}
        state['state'] = msg.status[0].message
        state['time_s'] = float(values.get('sim_time_s', 0.0))
        progress(state['time_s'], state['state'])
        if state['state'] != IDLE:
            launched.set()
        if values.get('finished') == 'True' or msg.status[0].message == 'diverged':
            done.set()

    node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, on_diag, 100)
    spin = threading.Thread(target=lambda: _spin(executor), daemon=True)
    spin.start()
    try:
        client = node.create_client(Trigger, names.resolved(names.LAUNCH))
        if not client.wait_for_service(timeout_sec=START_TIMEOUT_S):
            raise MissionError('capture_node did not come up')
        future = client.call_async(Trigger.Request())
        # the answer, or the run seen started: Fast DDS can drop a response to a client the
        # node has not matched within 100 ms (a loaded machine)
        future.add_done_callback(lambda _: launched.set())
        if not launched.wait(START_TIMEOUT_S):
            raise MissionError('capture_node did not answer ~/launch')
        if future.done() and not future.result().success:
            raise MissionError(f'launch refused: {future.result().message}')
        if not done.wait(timeout_s):
            raise MissionError(f'the run did not end within {timeout_s:.0f} s')
        return state.get('state', '?'), state.get('time_s', 0.0)
    finally:
        executor.shutdown()
        spin.join(10.0)
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


def _spin(executor) -> None:
    try:
        executor.spin()
    except Exception:  # torn down by the caller
        pass


def _bags(logs: Path) -> set[Path]:
    """The run-log bag directories in `logs`."""
    return {p for p in logs.glob('tethernet_*') if p.is_dir()} if logs.exists() else set()


def run_mission(cfg: Config, out: Path, progress: Progress = lambda t, what: None) -> dict:
    """Fly the mission `cfg` through capture_node; report."""
    ros_env.check(os.environ)
    exe = Path(sys.executable).parent / 'capture_node'
    if not exe.exists():
        raise MissionError(f'{exe}: not found; install the package with its ROS extra '
                           "(pip install -e '.[ros]')")
    # the readers and plots, heavy to import, once the inputs are known good
    from tethernet_ros.capture.metrics import deployment_indices
    from tethernet_ros.logs.reader import load
    from tethernet_ros.logs.replay import replay
    from tethernet_ros.logs.tools import info
    from tethernet_ros.plots.from_log import plot_log
    out.mkdir(parents=True, exist_ok=True)
    logs = (out / 'logs').resolve()
    cfg = cfg.replace(**{'log.enabled': True, 'log.directory': str(logs)})
    params = out / 'mission_params.yaml'
    params.write_text(dump_params_file(cfg))
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    domain = ros_env.domain_id(env)
    domain = ros_env.claim_domain_id(os.getpid()) if domain is None else domain
    env['ROS_DOMAIN_ID'] = str(domain)
    before = _bags(logs)
    node = subprocess.Popen([str(exe), '--ros-args', '--params-file', str(params)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    started = time.perf_counter()
    try:
        rtf = cfg.node.real_time_factor
        budget = cfg.solver.duration_s / rtf * 3 + 120 if rtf > 0 else 600.0
        state, end_s = _wait_for_end(domain, budget, progress)
    finally:
        node.send_signal(signal.SIGINT)
        try:
            node.wait(30)
        except subprocess.TimeoutExpired:
            node.kill()
    if node.returncode != 0:
        raise MissionError(f'capture_node exited {node.returncode}: {node.stdout.read()[-2000:]}')
    new = sorted(_bags(logs) - before)
    if not new:
        raise MissionError(f'capture_node wrote no log in {logs}')
    log = new[-1]
    progress(end_s, 'reading the log')
    data = load(log)
    progress(end_s, 'writing mission.rrd')
    rrd = replay(log, save=out / 'mission.rrd', data=data)
    progress(end_s, 'drawing the plots')
    pngs = plot_log(log, out, data)
    nominal = cfg.net.length_m * cfg.net.width_m
    indices = deployment_indices(data.metric_t, data.metrics, nominal)
    report = info(log)
    return {'state': state, 'outcome': (report['result'] or {}).get('outcome'),
            'indices': {k: indices[k] for k in ('max_long_side_m', 'max_short_side_m',
                                                'max_area_m2', 'time_of_max_area_s',
                                                'deployment_distance_m', 'shape_preserving_m')},
            'messages': report['messages'], 'wall_s': time.perf_counter() - started,
            'files': [str(log), str(rrd), *map(str, pngs), str(params)]}
