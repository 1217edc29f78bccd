"""capture_node's stepping: one loop for lockstep, paced and as-fast-as-possible runs.

A mixin of CaptureNode (ros/node.py), beside ros/publishing.py. The timer's tick steps the run
at node.real_time_factor (paced by ros/pacer.py; 0: as fast as it can for TICK_WALL_S a tick);
in lockstep only `~/step` moves it, node.step_periods control periods at a time. Each way goes
through `_step_loop`: control period by control period (a chunk ends at the next record
instant), the commands delivered taken and updated before each, the state noted after it.

The node runs on one thread (a SingleThreadedExecutor): the tick, the services and the
callbacks never overlap, so none of them locks the run. A tick steps for at most TICK_WALL_S
(45 ms) of wall time (the steps it owes beyond are carried over by the pacer), so a service
waits for at most that plus one control period's stepping. Commands are taken from their
subscriptions at every control period, also within a tick. Parameter changes are checked by
the on-set callback and queued; they take effect between ticks and before a service acts.
"""
from __future__ import annotations

import time

import rclpy
from rcl_interfaces.msg import SetParametersResult

from tethernet_ros import interface as names
from tethernet_ros.capture.run import DIVERGED
from tethernet_ros.errors import ConfigError
from tethernet_ros.ros.pacer import TICK_WALL_S


def take_delivered(sub):
    """The messages the middleware has delivered to `sub` and the executor not yet taken.

    rclpy has no public `take` (rclcpp has Subscription::take); `rclpy.wait_for_message`
    itself drains through this internal, `sub.handle.take_message(type, raw)`, which returns
    (message, info) or None. test_node_stepping.py fails if that changes."""
    with sub.handle:
        while (taken := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
            yield taken[0]


class Stepping:
    """The tick, `~/step`, the stepping loop, the commands' update, parameters between ticks."""

    def _tick(self) -> None:
        if not rclpy.ok(context=self.context):
            return  # shutting down
        self._apply_parameters()
        self._take_commands()
        now = time.perf_counter()
        if self.cfg.node.lockstep:  # only ~/step moves the run, and publishes its topics
            if self._due('diagnostics', self.cfg.node.diagnostics_rate_hz, now, False):
                self._emit(self.pub_diag, self._diagnostics(self.run.time_s))
            return
        if self.run.running:
            self._advance(now)
        self._publish_due(now)

    def _advance(self, now: float) -> None:
        """A tick's stepping: the steps the pacer owes, for at most TICK_WALL_S of wall time;
        at factor 0, as many as TICK_WALL_S of wall time takes."""
        run, node_cfg = self.run, self.cfg.node
        factor, period = node_cfg.real_time_factor, 1.0 / node_cfg.step_rate_hz
        if factor > 0:
            n_steps = self.pacer.steps(now, factor, period, run.solver.dt_s)
            if n_steps == 0:
                return
            taken, stepping = self._step_loop(steps=n_steps, deadline=now + TICK_WALL_S,
                                              publish=False)
        else:  # as fast as it can: messages due between record intervals, /clock once a tick
            taken, stepping = self._step_loop(deadline=now + TICK_WALL_S, clock=False)
        if run.state != DIVERGED:
            self.pacer.took(now, taken, stepping, run.time_s, factor, period, run.solver.dt_s)
        self._end_if_over()

    def _step_loop(self, *, steps: int | None = None, periods: int | None = None,
                   deadline: float | None = None, publish: bool = True,
                   clock: bool = True) -> tuple[int, float]:
        """Step control period by control period until `steps` steps or `periods` periods
        are taken, the wall clock passes `deadline` or the run stops. After each period the
        state is noted and, if `publish`, the messages due go out (/clock with them if
        `clock`); without `publish`, only the markers of an instant the net falls asleep or
        wakes at. Returns the steps taken and the wall time (s) spent stepping."""
        run, s = self.run, self.run.solver
        taken, done, stepping = 0, 0, 0.0
        while run.running:
            if ((steps is not None and taken >= steps) or (periods is not None and done >= periods)
                    or (deadline is not None and time.perf_counter() >= deadline)):
                break
            chunk = run.stride - s.steps % run.stride
            if steps is not None:
                chunk = min(chunk, steps - taken)
            self._sample_sensor()  # on simulated time, also when the tick publishes at its end
            self._take_commands()
            start = time.perf_counter()
            self._control()
            taken += run.advance(chunk)
            spent = time.perf_counter() - start
            stepping += spent
            self._wall['solver'] += spent
            done += 1
            self._note_state()
            if publish:
                self._publish_due(time.perf_counter(), clock=clock)
            else:  # if the net fell asleep or woke, its markers now
                self._publish_due(time.perf_counter(), turn_only=True)
        return taken, stepping

    def _end_if_over(self) -> None:
        """Once the run is over (finished or diverged): everything once more, the log closed."""
        run = self.run
        if run.state == DIVERGED or run.finished:
            if run.state == DIVERGED:
                self.get_logger().error(f'run stopped: {run.error}; call {names.RESET}')
            self._publish_all(force=True)
            self.close_log()

    def _control(self) -> None:
        """At a control period: commands timed out, a body-frame wrench re-resolved."""
        if self.run.running:
            n = self.cfg.node
            self.commands.update(self.run, n.command_timeout_s, n.command_fallback,
                                 self._chaser_rotation())

    # -- lockstep -------------------------------------------------------------------------
    def _on_step(self, request, response):
        """Lockstep: advance node.step_periods control periods, publish, then answer. Every
        command (and log.extra_topics message) delivered before it is taken first, in the
        order sent (`_take_commands` at each period): a GNC node's answer to a state is logged
        at that state's time."""
        self._apply_parameters()
        run, periods = self.run, self.cfg.node.step_periods
        why = ('node.lockstep is false: the node steps on its own' if not self.cfg.node.lockstep
               else '' if run.running
               else f'nothing to step in state "{run.state}"' + (
                   ' (paused)' if run.paused else ' (run finished)' if run.finished
                   else f'; call {names.LAUNCH} first' if run.state == 'idle' else ''))
        if why:
            response.success, response.message = False, f'step refused: {why}'
            return response
        taken, _ = self._step_loop(periods=periods)
        self._end_if_over()
        response.success = run.state != DIVERGED
        response.message = (f'{run.error}' if not response.success else
                            f't = {run.time_s:.6f} s after {taken} steps'
                            + (f', run finished ({run.state})' if run.finished else ''))
        return response

    # -- parameters -----------------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        """Check a change against the configuration it will make, and queue it."""
        with self._params_lock:
            cfg, rate, lockstep = self._pending or (self.cfg, False, False)
            try:
                changed = cfg.replace(**{p.name: p.value for p in params})
            except ConfigError as exc:
                return SetParametersResult(successful=False, reason=str(exc))
            self._pending = (changed, rate or any(p.name == 'node.step_rate_hz' for p in params),
                             lockstep or any(p.name == 'node.lockstep' for p in params))
        return SetParametersResult(successful=True)

    def _apply_parameters(self) -> None:
        """The queued parameter changes, applied (with the run's lock held)."""
        with self._params_lock:
            pending, self._pending = self._pending, None
        if pending is None:
            return
        self.cfg, rate, lockstep = pending
        if rate:
            self._timer.timer_period_ns = int(1e9 / self.cfg.node.step_rate_hz)
        if lockstep:
            self.pacer.restart()  # leaving lockstep: no wall time is owed for the steps
