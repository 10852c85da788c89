"""Which stress law do the data support (issue 25): each law fitted to the
same data, ranked by information criteria.

Each law is fitted by :func:`porolines.fit.fit` with the fields asked for
(by default K k and eta k) plus its own numeric parameters,
``law.parameters.*`` (the hysteretic law's ``unloading``, the
stress-dependent law's ``sigma_ref`` and ``exponent``), but for those held
(``fixed``). A law other than the case's keeps those of the case's law
parameters it knows (the elastic law, say) and its own defaults for the
rest, which are its fit's start.

Criteria, for n points with residual sum of squares RSS (in the display
unit of the areas, mm^2 or mL, squared) and k = p + 1 estimated parameters
(p fitted fields and the variance of the noise), from the maximum of the
Gaussian log-likelihood of independent errors of one unknown variance,
ln L = -n/2 (ln(2 pi RSS / n) + 1):

    AIC  = -2 ln L + 2 k
    AICc = AIC + 2 k (k + 1) / (n - k - 1)    (None when n <= k + 1)
    BIC  = -2 ln L + k ln n

These assume the likelihood at its maximum, the joint fit's; a sequential
fit does not minimise the RSS of all the data, so its criteria are upper
bounds of the joint fit's.

The Akaike weight of a law is exp(-D/2) / sum over laws of exp(-D/2), D
its AICc above the smallest (Burnham & Anderson 2002, sec. 2.9); the BIC
weight likewise.

The preferred law (:func:`preference`): the one of fewest parameters among
the laws within ``SAME`` (2) of the smallest AICc. So a law nested in
another (Kelvin-Voigt in hysteretic, at unloading 1) is kept unless the
extra parameter lowers the AICc by more than 2: on data made by the simpler
law, the more complex one wins only when its likelihood-ratio statistic
exceeds about 4 (for one extra parameter, 4.6 % of noise draws). The
verdict (:func:`verdict`) says how strongly: ``WEAK`` (4) and ``STRONG``
(10) on the AICc gap to the next law, as Burnham & Anderson read it.
"""

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import fit as fitting
from .case import LawChoice
from .casefile import CaseError, check_case, load_case
from .errors import PorolinesError
from .scales import display

SAME = 2.0  # laws within this AICc of the best are not told apart by the data
WEAK = 4.0  # an AICc gap to the next law up to this is weak support
STRONG = 10.0  # and above this, strong (between: clear)


@dataclass
class LawFit:
    """One law's fit: its ``law`` name, the fit (or ``failure``, why it
    could not be made), and its information criteria (:func:`criteria`,
    None without a fit); ``weight`` and ``bic_weight`` once compared."""

    law: str
    result: fitting.FitResult | None
    failure: str | None = None
    criteria: dict | None = None
    weight: float | None = None
    bic_weight: float | None = None

    @property
    def parameters(self) -> int | None:
        """k: the fitted fields and the noise variance."""
        return None if self.result is None else len(self.result.problem.fields) + 1


@dataclass
class Comparison:
    """The laws' fits in the order asked, the preferred law's name (None
    when no law could be fitted) and the verdict line."""

    fits: list[LawFit]
    preferred: str | None
    verdict: str


def criteria(rss: float, n: int, k: int) -> dict:
    """AIC, AICc (None when n <= k + 1) and BIC of a least-squares fit with
    residual sum of squares ``rss`` over ``n`` points and ``k`` estimated
    parameters (the noise variance among them); see the module docstring."""
    minus_two_log_l = n * (math.log(2 * math.pi * rss / n) + 1)
    aic = minus_two_log_l + 2 * k
    aicc = aic + 2 * k * (k + 1) / (n - k - 1) if n > k + 1 else None
    return {"aic": aic, "aicc": aicc, "bic": minus_two_log_l + k * math.log(n)}


def weights(values: list[float]) -> list[float]:
    """Akaike (or BIC) weights of criteria ``values``: exp(-D/2) normalised,
    D each value above the smallest."""
    best = min(values)
    raw = [math.exp(-(v - best) / 2) for v in values]
    return [r / sum(raw) for r in raw]


def law_choice(case: Path, law: str, loaded) -> LawChoice | None:
    """The law section that makes ``loaded`` (the case file ``case``,
    parsed, its plugins loaded) use the stress law ``law``: its name, and of
    the case's law parameters those the law knows; None when it is the
    case's law. CaseError for an unknown law."""
    from .plugins import laws

    known = laws()
    if law not in known:
        raise CaseError([f"{case}: --compare-laws {law}: no such stress law (laws: "
                         f"{', '.join(sorted(known))})"])
    if loaded.law.name == law:
        return None
    accepted = known[law].cls.Parameters.model_fields
    return LawChoice(name=law, parameters={k: v for k, v in loaded.law.parameters.items()
                                           if k in accepted})


def law_overrides(choice: LawChoice | None) -> list[str]:
    """The ``--set`` texts of a :func:`law_choice` (none for the case's law)."""
    if choice is None:
        return []
    return [f"law.name={choice.name}", f"law.parameters={json.dumps(choice.parameters)}"]


def own_fields(law) -> list[str]:
    """The dotted paths of the numeric parameters of the stress law ``law``
    (made through the plugins): ``law.parameters.NAME``."""
    return [f"law.parameters.{name}" for name, value in dict(law.parameters).items()
            if isinstance(value, float)]


def problems(cases: list[Path], data: list[Path], overrides: list[str], fields: list[str],
             laws: list[str], fixed: list[str], method: str = "joint") -> dict:
    """The fit problem (:func:`porolines.fit.problem`) of each law, by name:
    ``fields`` plus the law's own parameters not ``fixed``; every one
    checked before anything runs (CaseError)."""
    source = str(cases[0])
    if len(laws) < 2:
        raise CaseError([f"{source}: --compare-laws: give two laws or more, e.g. "
                         "kelvin-voigt,hysteretic"])
    repeated = sorted({law for law in laws if laws.count(law) > 1})
    if repeated:
        raise CaseError([f"{source}: --compare-laws {repeated[0]}: given twice"])
    found, held, bases, variants = {}, set(), {}, {}

    def base(path: Path):
        """The case file ``path`` with ``overrides``: read once for every law."""
        if Path(path) not in bases:
            bases[Path(path)] = load_case(path, overrides)  # its plugins loaded too
        return bases[Path(path)]

    def variant(path: Path, law: str, choice: LawChoice | None) -> tuple:
        """The case of ``path`` with the stress law ``law`` (``choice``; None:
        its own), derived from its base, and its laws, checked as loading the
        file with the choice's ``--set`` texts checks them: once per file and law."""
        key = (Path(path), law)
        if key not in variants:
            case = base(path) if choice is None else base(path).varied({"law": choice})
            variants[key] = case, check_case(case, str(path))
        return variants[key]

    first = base(cases[0]).law
    for path in cases[1:]:  # each law is set alike in every file, from the first's
        if base(path).law != first:
            raise CaseError([f"{path}: --compare-laws: its law ({base(path).law.name}, "
                             f"{dict(base(path).law.parameters)}) is not that of {source} "
                             f"({first.name}, {dict(first.parameters)}): compare laws on "
                             "case files that share theirs"])
    for law in laws:
        choice = law_choice(cases[0], law, base(cases[0]))
        every = own_fields(variant(cases[0], law, choice)[1][0])
        held |= set(fixed) & set(every)
        own = [f for f in every if f not in fields and f not in fixed]
        found[law] = fitting.problem(cases, data, [*overrides, *law_overrides(choice)],
                                     [*fields, *own], method,
                                     lambda path, _, law=law, choice=choice:
                                     variant(path, law, choice))
    stray = [f for f in fixed if f not in held]
    if stray:
        raise CaseError([f"{source}: --fixed {stray[0]}: not a numeric parameter of any law "
                         f"compared ({', '.join(laws)})"])
    return found


def compare(problems: dict, method: str = "joint", intervals: str = "auto", executor=None,
            on_warning=None, noise: float | None = None, max_runs: int | None = None,
            stream=None) -> Comparison:
    """Fit each law's problem (:func:`problems`) as :func:`porolines.fit.fit`
    does (its warnings to ``on_warning``, each prefixed with the law), then
    rank them. A law whose fit fails (a run limit, a failed model run, no
    field determined) is kept with why, and left out of the ranking; when
    no field of any law is determined, the first law's NotDetermined is
    raised (exit 2). On a terminal ``stream`` (default: stderr) one line
    shows the law being fitted and its fit's progress
    (:class:`porolines.fit.FitProgress`), each warning on a line of its own."""
    import sys

    from .progress import Line

    line = Line(sys.stderr if stream is None else stream)
    fits, undetermined = [], []
    try:
        for number, (law, problem) in enumerate(problems.items(), 1):
            progress = fitting.FitProgress(problem, name=f"{law} (law {number} of "
                                                         f"{len(problems)})")

            def shown(runs, rms, limit, progress=progress):
                line.show(progress.line(runs, rms, limit))

            def told(text, law=law):
                line.close()
                if on_warning:
                    on_warning(f"{law}: {text}")

            try:
                result = fitting.fit(problem, method, intervals, executor, told, noise, max_runs,
                                     shown if line.live else None)
            except fitting.NotDetermined as exc:
                undetermined.append(exc)
                told(f"the fit failed: {exc}")
                fits.append(LawFit(law, None, str(exc)))
                continue
            except CaseError:  # bad input stays bad input (exit 2), whichever law meets it
                raise
            except PorolinesError as exc:
                told(f"the fit failed: {exc}")
                fits.append(LawFit(law, None, str(exc)))
                continue
            rss = float(np.sum((result.residuals * _area_factor(result)) ** 2))
            fits.append(LawFit(law, result, None, criteria(rss, result.problem.data.size,
                                                           len(problem.fields) + 1)))
    finally:
        line.close()
    if undetermined and len(undetermined) == len(fits):
        raise undetermined[0]
    return rank(fits)


def _area_factor(result) -> float:
    """The display unit of the fit's areas (or volumes) per SI unit."""
    measure, si_unit = result.problem.measure
    return display(si_unit, measure)[0]


def rank(fits: list[LawFit]) -> Comparison:
    """The comparison of ``fits``: the weights of those with an AICc, the
    preferred law and the verdict."""
    ranked = [f for f in fits if f.criteria and f.criteria["aicc"] is not None]
    if ranked:
        for f, w, b in zip(ranked, weights([f.criteria["aicc"] for f in ranked]),
                           weights([f.criteria["bic"] for f in ranked])):
            f.weight, f.bic_weight = w, b
    preferred = preference(ranked, "aicc")
    return Comparison(fits, preferred.law if preferred else None, verdict(fits, ranked))


def preference(ranked: list[LawFit], criterion: str) -> LawFit | None:
    """The law of fewest parameters among those within SAME of the smallest
    ``criterion`` ('aicc' or 'bic'; ties: the smaller criterion)."""
    if not ranked:
        return None
    best = min(f.criteria[criterion] for f in ranked)
    near = [f for f in ranked if f.criteria[criterion] - best < SAME]
    return min(near, key=lambda f: (f.parameters, f.criteria[criterion]))


def verdict(fits: list[LawFit], ranked: list[LawFit]) -> str:
    """One line: which law the data support and how strongly, or that they
    do not distinguish the laws; whether BIC agrees; and whether the
    preferred law itself fails to describe the data (lack of fit)."""
    if not ranked:
        return ("no law could be compared: " + "; ".join(
            f"{f.law}: {f.failure or 'too few points for AICc'}" for f in fits))
    chosen = preference(ranked, "aicc")
    best = min(f.criteria["aicc"] for f in ranked)
    near = [f.law for f in ranked if f.criteria["aicc"] - best < SAME]
    others = [f for f in ranked if f.law not in near]
    if len(ranked) == 1:
        line = f"only {chosen.law} could be compared"
    elif len(near) > 1:
        line = (f"the data do not distinguish {', '.join(near)} (AICc within {SAME:g} of the "
                f"best); the one of fewest parameters, {chosen.law}, is preferred")
    else:
        gap = min(f.criteria["aicc"] for f in others) - chosen.criteria["aicc"]
        strength = "weakly" if gap <= WEAK else "clearly" if gap <= STRONG else "strongly"
        runner = min(others, key=lambda f: f.criteria["aicc"]).law
        line = (f"the data support {chosen.law} {strength}: Akaike weight {chosen.weight:.3g}, "
                f"AICc {gap:.3g} below {runner}'s (evidence ratio {_ratio(gap)})")
    by_bic = preference(ranked, "bic")
    if by_bic.law != chosen.law:
        line += f"; BIC prefers {by_bic.law}"
    if chosen.result.lack_of_fit:
        line += (f"; but {chosen.law} shows lack of fit (rms "
                 f"{chosen.result.check['rms_over_noise']:.2g} times the noise): none of these "
                 "laws describes the data, the ranking only orders them")
    failed = [f.law for f in fits if f.result is None]
    if failed:
        line += f"; not fitted: {', '.join(failed)}"
    return line


def _ratio(gap: float) -> str:
    """exp(gap / 2), the evidence ratio of an AICc gap, readable when huge."""
    return f"{math.exp(gap / 2):.3g}" if gap < 1400 else f"exp({gap / 2:.4g})"


def report(comparison: Comparison) -> dict:
    """The comparison as a JSON-ready dict: ``laws``, one entry per law in
    the order asked (law; parameters, rms, rms_units, model_runs, warnings,
    lack_of_fit, fit_check, correlations and condition_number as
    :func:`porolines.fit.report` gives them;
    estimated, its k; aic, aicc, bic, weight, bic_weight; failed, why it
    could not be fitted, else None), ``preferred`` (a law, or None) and
    ``verdict``."""
    laws = []
    for f in comparison.fits:
        entry = {"law": f.law, "failed": f.failure, "estimated": f.parameters,
                 "aic": None, "aicc": None, "bic": None, "weight": f.weight,
                 "bic_weight": f.bic_weight, "lack_of_fit": None}
        if f.result is not None:
            entry |= {k: v for k, v in fitting.report(f.result).items()
                      if k in ("parameters", "rms", "rms_units", "model_runs", "warnings",
                               "lack_of_fit", "fit_check", "correlations", "condition_number")}
            entry |= f.criteria
        laws.append(entry)
    return {"laws": laws, "preferred": comparison.preferred, "verdict": comparison.verdict}


COLUMNS = ("law", "k", "rms", "noise", "rms/noise", "lag-1", "AIC", "AICc", "dAICc", "weight",
           "BIC", "BIC weight", "lack of fit")


def rows(comparison: Comparison) -> list[list[str]]:
    """The table's rows (COLUMNS), as texts; a law not fitted has only its
    name and 'failed'."""
    ranked = [f.criteria["aicc"] for f in comparison.fits if f.weight is not None]
    best = min(ranked) if ranked else None
    number = lambda v, spec: "" if v is None else format(v, spec)  # noqa: E731
    table = []
    for f in comparison.fits:
        if f.result is None:
            table.append([f.law, "", "", "", "", "", "", "", "", "", "", "", "failed"])
            continue
        c, check = f.criteria, f.result.check
        delta = None if c["aicc"] is None or best is None else c["aicc"] - best
        table.append([f.law, str(f.parameters), number(check["rms"], ".4g"),
                      number(check["noise"], ".4g"), number(check["rms_over_noise"], ".3g"),
                      number(check["lag1_autocorrelation"], ".2f"), number(c["aic"], ".2f"),
                      number(c["aicc"], ".2f"), number(delta, ".2f"), number(f.weight, ".3g"),
                      number(c["bic"], ".2f"), number(f.bic_weight, ".3g"),
                      "yes" if f.result.lack_of_fit else "no"])
    return table


def lines(comparison: Comparison) -> list[str]:
    """The comparison as text: the table, each law's fitted fields and
    their correlations (as :func:`porolines.fit.summary_lines` and
    :func:`porolines.fit.identifiability_line`) or why it failed, the verdict."""
    table = [list(COLUMNS), *rows(comparison)]
    widths = [max(len(r[j]) for r in table) for j in range(len(COLUMNS))]
    out = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip() for r in table]
    fitted = next((f.result for f in comparison.fits if f.result is not None), None)
    if fitted is not None:
        out.append(f"rms and noise in {fitted.check['units']}; k: the fitted fields and the "
                   f"noise variance; {fitted.problem.data.size} points")
    for f in comparison.fits:
        out.append(f"{f.law}:")
        out += [f"  {line}" for line in
                ([*fitting.summary_lines(f.result), fitting.identifiability_line(f.result)]
                 if f.result else [f"failed: {f.failure}"])]
    out.append(f"verdict: {comparison.verdict}")
    return out


def outputs(cases: list[Path], output: str | None, force: bool) -> tuple[Path, Path]:
    """Where the comparison goes: (the table: ``output``, or CASE_laws.csv
    beside the first case; its plot: the same name with .png); CaseError if
    either cannot be written there."""
    from .results import unwritable

    table = Path(output) if output else cases[0].with_name(f"{cases[0].stem}_laws.csv")
    plot = table.with_suffix(".png")
    problem = unwritable(table, (".csv",), force) or unwritable(plot, (".png",), force)
    if problem:
        raise CaseError([problem])
    return table, plot


def write_outputs(comparison: Comparison, table: Path, plot: Path) -> list[Path]:
    """The table (:func:`write_table`) and the plot of the fits and their
    residuals (:func:`porolines.plots.laws`)."""
    from . import plots

    return [write_table(comparison, table), plots.laws(comparison, plot)]


def write_table(comparison: Comparison, path: Path) -> Path:
    """The table as CSV (written whole, then renamed): COLUMNS, then per
    fitted field its value and 95 % interval ends, empty where a law has no
    such field; the verdict as a last comment line."""
    import csv

    from .files import replacing

    fits = [f for f in comparison.fits if f.result is not None]
    fields = list(dict.fromkeys((e.path, e.unit) for f in fits for e in f.result.estimates))
    units = fits[0].result.check["units"] if fits else ""
    header = [f"{c} [{units}]" if c in ("rms", "noise") else c for c in COLUMNS]
    for path_, unit in fields:
        shown = "" if unit == "1" else f" [{unit}]"
        header += [f"{path_}{shown}", f"{path_} low{shown}", f"{path_} high{shown}"]
    with replacing(path) as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        for f, row in zip(comparison.fits, rows(comparison)):
            found = {} if f.result is None else {e.path: e for e in f.result.estimates}
            for path_, _ in fields:
                e = found.get(path_)
                row += ["", "", ""] if e is None else [repr(e.value), repr(e.interval[0]),
                                                       repr(e.interval[1])]
            writer.writerow(row)
        handle.write(f"# verdict: {comparison.verdict}\n")
    return path
