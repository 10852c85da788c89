"""How far a run has got through its schedule, in the case's own time
units, and about how long the rest will take on this machine."""

import math
import time

from .case import Parameters


class Progress:
    """The progress line of a run: ``line(index, elapsed)`` after each
    output (``elapsed``: T_pe since phase ``index`` started), e.g.
    ``injection 1: t = 45/135 s; about 20 s left``. The estimate is the
    wall time per unit of simulated time so far, times the simulated time
    left: of the schedule when every phase has a duration, else of the
    phase (none for a phase that only an event ends)."""

    def __init__(self, parameters: Parameters, clock=time.perf_counter):
        self.phases, self.scales, self.clock = parameters.phases, parameters.scales, clock
        self.first = None  # (wall time, schedule time) of the first update

    def line(self, index: int, elapsed: float) -> str:
        phase = self.phases[index]
        factor, unit = self.scales.display("time")
        total = f"/{phase.duration * factor:.4g}" if math.isfinite(phase.duration) else ""
        text = f"{phase.name}: t = {elapsed * factor:.4g}{total} {unit}"
        left = self.wall_left(index, elapsed)
        if left is None:
            return text
        return f"{text}; {'less than 1 s' if left < 1 else 'about ' + wall_time(left)} left"

    def wall_left(self, index: int, elapsed: float) -> float | None:
        """Wall seconds the run should still take (None while unknown)."""
        durations = [p.duration for p in self.phases]
        done = sum(durations[:index]) + elapsed
        now = self.clock()
        if self.first is None:
            self.first = now, done
            return None
        wall, start = now - self.first[0], self.first[1]
        if done <= start:
            return None
        per_unit = wall / (done - start)
        if all(map(math.isfinite, durations)):
            return max(sum(durations) - done, 0.0) * per_unit
        if math.isfinite(durations[index]):
            return max(durations[index] - elapsed, 0.0) * per_unit
        return None


def wall_time(seconds: float) -> str:
    """A wall time as people say it: '8 s', '3 min', '1 h 20 min'."""
    if seconds < 60:
        return f"{seconds:.0f} s"
    if seconds < 3600:
        return f"{seconds / 60:.0f} min"
    return f"{seconds // 3600:.0f} h {seconds % 3600 / 60:.0f} min"


class Line:
    """One line of progress kept current on a terminal ``stream`` (each
    :meth:`show` rewrites it: carriage return, erase the line), silent
    when the stream is no terminal; :meth:`close` ends it with a newline,
    before a warning goes on a line of its own, and at the end."""

    def __init__(self, stream):
        self.stream, self.shown = stream, False
        try:
            self.live = bool(stream.isatty())
        except (AttributeError, ValueError):  # no isatty, or a closed stream
            self.live = False

    def show(self, text: str):
        if self.live:
            self.stream.write(f"\r\033[K  {text}")
            self.stream.flush()
            self.shown = True

    def close(self):
        if self.shown:
            self.stream.write("\n")
            self.stream.flush()
            self.shown = False

    def erase(self):
        """Take the line shown away, leaving the cursor where it began."""
        if self.shown:
            self.stream.write("\r\033[K")
            self.stream.flush()
            self.shown = False
