"""Continuing a run from an earlier result, complete or partial: the checks
that it is the same run, and the point where it goes on.

A result holds the solver's state at every output. A run that ended a
phase continues with the next phase from the state it ended in, exactly as
an uninterrupted run would; a run that stopped inside a phase (interrupted,
failed, or killed before it could say) continues that phase from its last
output, with IDA restarted there.
"""

from dataclasses import dataclass, field

import numpy as np
from pydantic import ValidationError
from yaml import YAMLError

from .case import Case
from .casefile import read_yaml
from .errors import RestartError
from .solution import Solution

PHYSICS = ("cell", "fluid", "packing", "dimensionless", "law", "permeability")
NUMERICS = ("cells", "stretching")
ENDED = ("duration", "steady", "closed")  # the reasons of a phase that ran to its end


@dataclass(frozen=True)
class Resume:
    """Where a run continues: in phase ``index`` (which started at
    ``start``, T_pe) from time ``time`` with unknowns ``y`` and branches
    ``branch``; ``within`` says whether the phase itself goes on from there
    (a run that stopped inside it) or starts there (the phase before ended)."""

    index: int
    start: float
    time: float
    y: np.ndarray
    branch: np.ndarray | None
    within: bool


@dataclass
class Continuation:
    """A run that continues ``previous``: where it goes on (``resume``) and
    the phase records of ``previous`` it keeps (``kept``), checked once
    (:meth:`porolines.simulation.Simulation.continuation`); ``hold``: its
    hold of the lock of the result file it reads (a
    ``porolines.simulation.SourceHold``, None until one is taken), kept
    until the solve that continues it ends, or the plan is dropped."""

    previous: Solution
    resume: Resume
    kept: list
    hold: object = field(default=None, repr=False, compare=False)


def resume_point(sim, previous: Solution, source: str):
    """Where the run of ``sim`` continues ``previous`` (the result in
    ``source``): a :class:`Resume` and the phase records
    of ``previous`` to keep. RestartError if it is not the same run."""
    if not len(previous) or previous.history is None:
        raise RestartError(f"{source}: holds no outputs to continue from")
    differs = _differences(_case_of(previous, source), sim.case)
    if differs:
        raise RestartError(f"{source}: not the same physics as this case: {differs}")
    if previous.kinematics.grid.cells != sim.grid.cells:  # the grid it ran on, whatever its text says
        raise RestartError(f"{source}: ran on {previous.kinematics.grid.cells} cells, this case "
                           f"has {sim.grid.cells}: give numerics.cells = "
                           f"{previous.kinematics.grid.cells}")
    last = len(previous) - 1
    index = int(previous.phase[last])
    records = list(previous.phases)
    ended = bool(records) and len(records) == index + 1 and records[-1].reason in ENDED
    kept = records if ended else records[:index]
    ran = index + 1
    theirs, ours = _case_of(previous, source).parameters().phases, sim.parameters.phases
    if ran > len(ours):
        raise RestartError(f"{source}: ran {ran} phases, more than the {len(ours)} of this "
                           "case's schedule: lengthen it (schedule.cycles) to continue it")
    for k in range(ran):
        if _spec(theirs[k]) != _spec(ours[k]):
            raise RestartError(f"{source}: this case's schedule does not begin with the "
                               f"{ran} phase(s) that {source} ran: phase "
                               f"{phase_place(sim.case, k)} differs")
    if ended and ran == len(ours):
        raise RestartError(f"{source}: ran all {ran} phases of this case already; "
                           "lengthen the schedule to continue it")
    time = previous.scales.to_model("time", float(previous["time"][last]))
    h = previous.history
    branch = None if h.branch is None else np.asarray(h.branch[last])
    if ended:
        return Resume(index + 1, time, time, np.asarray(h.y[last]), branch, False), kept
    first = int(np.flatnonzero(previous.phase == index)[0])
    start = previous.scales.to_model("time", records[index].start if len(records) > index
                                     else float(previous["time"][first]))
    return Resume(index, start, time, np.asarray(h.y[last]), branch, True), kept


def phase_place(case: Case, index: int) -> str:
    """Phase ``index`` of a run (from 0, over every cycle) by its name and
    its place in the case, as --set counts: "'injection 2' (schedule.phases.0)"."""
    name = case.parameters().phases[index].name
    return f"'{name}' (schedule.phases.{index % len(case.schedule.phases)})"


def _spec(phase) -> tuple:
    """What makes two phases the same: rate or pressure, duration and end events."""
    return phase.control, phase.rate, phase.duration, tuple(sorted(phase.until))


def _case_of(previous: Solution, source: str) -> Case:
    """The case that made ``previous``, from the YAML it carries (validated
    as data: its laws are not made)."""
    try:
        return Case.model_validate(read_yaml(previous.case, unique_keys=False))
    except (YAMLError, ValidationError, TypeError):
        raise RestartError(f"{source}: its case cannot be read back") from None


def _differences(theirs: Case, ours: Case) -> str:
    """The fields of physics and grid that differ, as 'field (here X, there Y)', or ''."""
    found = []
    for section in PHYSICS:
        found += _diff(section, _dump(getattr(theirs, section)), _dump(getattr(ours, section)))
    for key in NUMERICS:
        a, b = getattr(theirs.numerics, key), getattr(ours.numerics, key)
        if a != b:
            found.append(f"numerics.{key} (here {b!r}, there {a!r})")
    return "; ".join(found)


def _dump(section):
    return None if section is None else section.model_dump(mode="json")


def _diff(path: str, theirs, ours) -> list[str]:
    if isinstance(theirs, dict) and isinstance(ours, dict):
        return [line for key in dict.fromkeys([*theirs, *ours])
                for line in _diff(f"{path}.{key}", theirs.get(key), ours.get(key))]
    return [] if theirs == ours else [f"{path} (here {ours!r}, there {theirs!r})"]
