"""The progress line of a run: the case's time units, the end of every
phase reached, and an estimate of the wall time left."""

import pytest

import porolines
from porolines.casefile import load_case
from porolines.progress import Progress

from helpers import CASES, dimensionless_case, q16_phases


class Clock:
    """A wall clock the test moves by hand."""

    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_progress_counts_in_seconds_and_estimates_the_rest_of_the_schedule():
    """q16 (6 phases of 135 s, T_pe = 1.5 s): 10 s of simulated time per
    wall second leaves (810 - 20) / 10 = 79 s after 20 s."""
    parameters = load_case(CASES / "q16.yaml").parameters()
    t_pe = parameters.scales.time
    clock = Clock()
    progress = Progress(parameters, clock)
    assert progress.line(0, 10 / t_pe) == "injection 1: t = 10/135 s"
    clock.now = 1.0
    assert progress.line(0, 20 / t_pe) == "injection 1: t = 20/135 s; about 1 min left"
    assert progress.wall_left(0, 20 / t_pe) == pytest.approx(79.0, rel=1e-12)
    clock.now = 80.0
    assert progress.line(5, 135 / t_pe) == "relaxation 3: t = 135/135 s; less than 1 s left"


def test_a_phase_ended_by_an_event_estimates_nothing_past_the_phases_with_a_duration():
    parameters = load_case(CASES / "rates.yaml").parameters()
    clock = Clock()
    progress = Progress(parameters, clock)
    progress.line(0, 1.0)
    clock.now = 2.0
    assert progress.line(0, 3.0) == "injection: t = 4.5 s"  # no duration, no estimate
    dimensionless = Progress(dimensionless_case(q16_phases()).parameters(), clock)
    assert dimensionless.line(1, 45.0) == "relaxation: t = 45/90 T_pe"


@pytest.mark.parametrize("integrator", ["ida", "explicit", "compiled"])
def test_progress_reaches_the_end_of_every_phase(integrator):
    """The last progress call of each phase is at its end (the output
    interval, 7 T_pe, does not divide the phases' 90 T_pe)."""
    calls = []
    case = dimensionless_case(q16_phases(), beta=5.0, output_interval=7.0, integrator=integrator)
    porolines.solve(case, progress=lambda index, phase, t: calls.append((index, t)))
    last = {index: t for index, t in calls}
    assert last == {0: pytest.approx(90.0, abs=1e-9), 1: pytest.approx(90.0, abs=1e-9)}
    assert [t for index, t in calls if index == 0][:2] == pytest.approx([7.0, 14.0])


def test_a_line_on_a_terminal_is_rewritten_ended_or_erased():
    """porolines.progress.Line: each show rewrites the line; close ends it
    with a newline, erase takes it away; neither writes twice, and off a
    terminal nothing is written."""
    import io

    from porolines.progress import Line

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    terminal = Terminal()
    line = Line(terminal)
    line.show("a")
    line.show("b")
    line.close()
    line.close()
    line.show("c")
    line.erase()
    line.erase()
    assert terminal.getvalue() == "\r\033[K  a\r\033[K  b\n\r\033[K  c\r\033[K"
    quiet = io.StringIO()
    off = Line(quiet)
    off.show("a")
    off.erase()
    off.close()
    assert quiet.getvalue() == ""
