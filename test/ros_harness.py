"""A real capture_node in a subprocess, and a second rclpy node in the test talking to it."""
from __future__ import annotations

import contextlib
import itertools
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor

from tethernet_ros.interface import NODE_NAMESPACE as NODE
from tethernet_ros.rehearsal.ros_env import claim_domain_id, release_domain_id

EXE = Path(sys.executable).parent / 'capture_node'
# how long a started node may take to offer its services (its kernels loaded from numba's
# cache first): a failure deadline, not a measurement. 30 s did not hold at a load average of
# 20 on 2 cores with a numba compile beside it (measured in the loaded suite runs)
NODE_START_S = 120.0
# Fast DDS sends a service's response only once the server has matched the client's response
# reader, and waits 100 ms for that (rmw_fastrtps #390): on a loaded machine the first
# response to a new client can be dropped (seen once: a reset unanswered for 120 s). Requests
# that are safe to repeat are sent again when unanswered for this long; clients are kept.
RESEND_S = 5.0
IDEMPOTENT = ('reset', 'pause', 'set_parameters', 'list_parameters')
_domains = itertools.count()


def fresh_domain_id() -> int:
    """A ROS_DOMAIN_ID of this test process's own, different for every node started and
    claimed on this machine (rehearsal.ros_env), so parallel runs never cross-talk."""
    return claim_domain_id(os.getpid() * 13 + next(_domains))


@contextlib.contextmanager
def claimed_domain():
    """A fresh ROS_DOMAIN_ID for the duration of the block (a command run in it), then
    given back: a suite holds only the domains in use (parallel suites share 232)."""
    domain = fresh_domain_id()
    try:
        yield domain
    finally:
        release_domain_id(domain)


class NodeProcess:
    def __init__(self, params_file: Path, *overrides: str, domain_id: int):
        args = [str(EXE), '--ros-args', '--params-file', str(params_file)]
        for o in overrides:
            args += ['-p', o]
        self.domain_id = domain_id
        env = {**os.environ, 'ROS_DOMAIN_ID': str(domain_id),
               'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
        self.proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)

    def stop(self, sig=signal.SIGINT, timeout=20.0) -> int:
        """Stop the node (if it still runs) and give its domain back; its exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        release_domain_id(self.domain_id)
        return self.proc.returncode

    def output(self) -> str:
        return self.proc.stdout.read() if self.proc.stdout else ''


class Collector:
    """Every message of one topic, with an event per arrival."""

    def __init__(self):
        self.messages = []
        self._cond = threading.Condition()

    def __call__(self, msg):
        with self._cond:
            self.messages.append(msg)
            self._cond.notify_all()

    def wait_for(self, predicate, timeout=30.0):
        """Wait until predicate(messages) is truthy; return its value (or raise). The
        timeout only detects a failure: it holds on a machine loaded 9x (load average 18 on
        2 cores, measured, where 10 s did not)."""
        with self._cond:
            ok = self._cond.wait_for(lambda: predicate(self.messages), timeout)
            if not ok:
                raise TimeoutError(f'condition not met in {timeout} s '
                                   f'({len(self.messages)} messages)')
            return predicate(self.messages)

    def latest(self, timeout=30.0):
        return self.wait_for(lambda m: m[-1] if m else None, timeout)


def _answered(future, timeout_s: float) -> bool:
    done = threading.Event()
    future.add_done_callback(lambda _: done.set())
    return done.wait(timeout_s)


class Client:
    def __init__(self, domain_id: int):
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = rclpy.create_node('tethernet_test_client', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()
        self._clients = {}

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:  # the executor is being torn down by close()
            pass

    def subscribe(self, msg_type, topic: str, depth: int = 1000) -> Collector:
        collector = Collector()
        self.node.create_subscription(msg_type, topic, collector, depth)
        return collector

    def call(self, srv_type, name: str, request=None, timeout=15.0):
        """The service's answer within `timeout` s; an IDEMPOTENT request is sent again every
        RESEND_S until answered."""
        client = self._clients.get((srv_type, name))
        if client is None:
            client = self._clients[(srv_type, name)] = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {name} not available')
        request = request or srv_type.Request()
        deadline = time.monotonic() + timeout
        resend = name.rsplit('/', 1)[-1] in IDEMPOTENT
        while (left := deadline - time.monotonic()) > 0:
            future = client.call_async(request)
            if _answered(future, min(left, RESEND_S) if resend else left):
                return future.result()
            client.remove_pending_request(future)
        raise TimeoutError(f'no answer from {name} in {timeout} s')

    def set_parameter(self, name: str, value):
        if isinstance(value, bool):
            pv = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
        elif isinstance(value, int):
            pv = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
        elif isinstance(value, str):
            pv = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        else:
            pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        request = SetParameters.Request(parameters=[Parameter(name=name, value=pv)])
        return self.call(SetParameters, f'{NODE}/set_parameters', request).results[0]

    def close(self):
        self.executor.shutdown()
        self._thread.join(timeout=10.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def diagnostic_values(diag) -> dict:
    """The key-values of the node's solver DiagnosticStatus (the first)."""
    return {kv.key: kv.value for kv in diag.status[0].values}


def transitions(diag) -> list[tuple[float, str]]:
    """(simulated time, state) of every state the run has been in since its last reset, as
    a /diagnostics message lists them (ros/publishing.py: `transitions`)."""
    history = diagnostic_values(diag)['transitions']
    return [(float(at), state) for at, state in (entry.split(' ', 1)
                                                 for entry in history.split('; '))]


def states_seen(diag) -> list[str]:
    return [state for _, state in transitions(diag)]


class GncExampleProcess:
    """The example GNC node (its console entry point) in the same domain as a capture_node."""

    EXE = Path(sys.executable).parent / 'tethernet_gnc_example'

    def __init__(self, *overrides: str, domain_id: int):
        args = [str(self.EXE), '--ros-args']
        for o in overrides:
            args += ['-p', o]
        env = {**os.environ, 'ROS_DOMAIN_ID': str(domain_id),
               'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
        self.proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True)

    def wait(self, timeout: float) -> int:
        """Its exit code (a lockstep run ends by itself); killed and raising on a timeout."""
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            raise TimeoutError(f'tethernet_gnc_example still running after {timeout} s: '
                               f'{self.proc.stdout.read()}') from None
