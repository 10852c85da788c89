"""The exceptions porolines raises: one base class, so callers can catch
all; and the hint added to a message about a misspelt name."""

import difflib


class PorolinesError(Exception):
    """Base class of every error porolines raises on purpose."""


class CaseError(PorolinesError):
    """A case file is malformed or invalid; ``problems`` holds one line each."""

    def __init__(self, problems: list[str]):
        self.problems = problems
        super().__init__("\n".join(problems))


class ResultFileError(PorolinesError):
    """A result file is missing, truncated or not a porolines result."""


class LawError(PorolinesError):
    """A constitutive law is unknown, misconfigured or returned bad values.

    Attributes
    ----------
    section : str or None
        The case section the error belongs to ("plugins", "law",
        "permeability"), set when a case's laws are built
        (:func:`porolines.materials.materials`); None for a law made
        outside a case.
    """

    def __init__(self, *args, section: str | None = None):
        super().__init__(*args)
        self.section = section


class PluginError(LawError):
    """A plugin failed to load or registered something malformed."""


class RestartError(PorolinesError):
    """A run cannot continue from a result: not the same physics, or a
    schedule that does not begin with the phases the result ran."""


class ExportError(PorolinesError):
    """An export of a result cannot be made as asked (times that are no outputs)."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or kill during a command's work, saying what it kept: "2 of
    4 runs finished, kept study/a.h5, study/b.h5 (no table or plot)"."""


class SteadyStateError(PorolinesError):
    """The semi-analytic steady state does not exist or cannot be found."""


class SolverError(PorolinesError):
    """A solve failed part-way.

    Attributes
    ----------
    phase : str
        Name of the phase in which the failure happened.
    time : float
        Dimensionless time (units of T_pe) of the failure.
    law : str
        Name of the stress law in use.
    cause : str
        What went wrong, in words.
    solution : porolines.Solution
        Everything computed up to the failure (output times before it).
    reason : str
        How the phase ended, as its record says: "failed", "interrupted",
        or the physical limit reached ("limit: zero porosity", "limit: rim").
    when : str
        The time as people read it, in the case's units ("12.5 s"; default
        in T_pe).
    stats : dict
        The solver's statistics up to the failure (steps, residual calls,
        ...; see ``Solution.stats``); empty until the solver gives them.
    """

    def __init__(self, phase, time, law, cause, solution, reason="failed", when=None,
                 stats: dict | None = None):
        self.phase, self.time, self.law, self.cause = phase, time, law, cause
        self.solution, self.reason = solution, reason
        self.stats: dict = dict(stats or {})
        self.when = when = when or f"{time:.6g} T_pe"
        if reason == "interrupted":
            super().__init__(f"interrupted at t = {when} in phase '{phase}'")
        else:
            super().__init__(f"solve failed in phase '{phase}' at t = {when} (law '{law}'): {cause}")


def closest(word: str, known) -> str | None:
    """The name among ``known`` that ``word`` is a near miss of, or None."""
    close = difflib.get_close_matches(str(word), [str(k) for k in known], n=1, cutoff=0.6)
    return close[0] if close else None


def did_you_mean(word: str, known) -> str:
    """' (did you mean 'outer_radius'?)' for a near miss among ``known``, or ''."""
    close = closest(word, known)
    return f" (did you mean '{close}'?)" if close else ""
