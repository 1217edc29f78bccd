"""Real-time pacing of the node's stepping loop: a pure class fed with wall-clock readings."""
from __future__ import annotations

from collections import deque

MAX_TICK_SIM_S = 0.1  # a stalled tick never makes the simulation jump more than this
WINDOW_S = 2.0        # span of the achieved real-time factor
TICK_WALL_S = 0.045   # a tick steps at most this long of wall time (at factor 0: this long),
#                       publishing what falls due between record intervals: a service waits
#                       at most this plus one control period, the executor's overhead per
#                       tick stays small


class Pacer:
    """How many solver steps each tick takes, and the real-time factor achieved.

    At a factor > 0 a tick owes (wall time since the last tick) x factor of simulated time,
    carried over in whole steps, at most MAX_TICK_SIM_S in all (a tick steps for at most
    TICK_WALL_S: what it leaves is owed to the next, never more). At factor 0 the node steps
    for TICK_WALL_S a tick (watching the clock) and only reports the steps here. Times in s;
    `now` is a monotonic clock.
    """

    def __init__(self):
        self.carry_s = 0.0
        self.last_wall_s: float | None = None
        self.step_wall_s = 0.0
        self.overruns = 0
        self._window: deque[tuple[float, float]] = deque()  # (wall, sim) samples

    def restart(self) -> None:
        """Forget the last tick (after a launch, pause or resume: no wall time is owed)."""
        self.last_wall_s = None

    def steps(self, now_s: float, factor: float, period_s: float, dt_s: float) -> int:
        """The steps this tick owes at real-time factor `factor` > 0."""
        elapsed = period_s if self.last_wall_s is None else now_s - self.last_wall_s
        self.carry_s = min(self.carry_s + elapsed * factor, MAX_TICK_SIM_S)
        self.last_wall_s = now_s
        return int(self.carry_s / dt_s)

    def took(self, now_s: float, n_steps: int, wall_s: float, sim_time_s: float,
             factor: float, period_s: float, dt_s: float) -> None:
        """Record a tick's stepping: n_steps in wall_s, reaching sim_time_s."""
        if n_steps <= 0:
            return
        self.step_wall_s = wall_s / n_steps
        if factor > 0:
            self.carry_s -= n_steps * dt_s
            if wall_s > period_s:
                self.overruns += 1
        self._window.append((now_s, sim_time_s))
        while self._window and now_s - self._window[0][0] > WINDOW_S:
            self._window.popleft()

    def achieved(self) -> float:
        """Simulated s per wall s over the last WINDOW_S (0 until two ticks stepped)."""
        if len(self._window) < 2:
            return 0.0
        (w0, s0), (w1, s1) = self._window[0], self._window[-1]
        return (s1 - s0) / (w1 - w0) if w1 > w0 else 0.0


class RateSchedule:
    """When each topic is due at its rate, on ticks that come at the timer's period with jitter.

    A topic's publications have slots one period (1 / rate) apart, the first at its first
    tick. A tick publishes the topic if it comes at most EARLY_TICKS of a tick period before
    the topic's next slot: a topic at the timer's rate then goes out on every tick, whatever
    the jitter (requiring a full period since the last publication skipped every tick that came
    a little early: 100 Hz topics on the 100 Hz timer went out at about 64 Hz), and a slower one
    on the tick nearest before each slot, so its mean rate is exact. A tick more than a period
    past the slot (a stall) starts the slots anew from itself: no burst. Times in s, monotonic.
    """

    EARLY_TICKS = 0.9

    def __init__(self):
        self._next: dict[str, float] = {}

    def due(self, name: str, rate_hz: float, now_s: float, tick_period_s: float) -> bool:
        """True if `name` is due at `now_s` (its next slot is then booked)."""
        slot = self._next.get(name, now_s)
        if now_s < slot - self.EARLY_TICKS * tick_period_s:
            return False
        period = 1.0 / rate_hz
        self._next[name] = slot + period if now_s <= slot + period else now_s + period
        return True

    def sent(self, name: str, rate_hz: float, now_s: float) -> None:
        """`name` went out out of turn at `now_s`: its slots start anew from there."""
        self._next[name] = now_s + 1.0 / rate_hz
