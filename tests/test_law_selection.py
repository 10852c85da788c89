"""porolines fit --compare-laws (issue 25): the information criteria by
hand, the rule that prefers the simpler of laws the data do not tell
apart, and the comparison on data made by independent solvers
(tests/independent_data.py), with the law that made them known."""

import io
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.stats import norm

import independent_data
from porolines import selection

from helpers import CASES, run

TRUTH = {"kk": 1.2e-4, "etak": 4e-4}  # Pa m^2, Pa s m^2 (issue 14's values)
SETS = ["schedule.cycles=1", "numerics.cells=40", "packing.Kk=1.4e-4 Pa*m^2",
        "packing.etak=3e-4 Pa*s*m^2"]  # the fits' start: 17 % and 25 % off
LAWS = "kelvin-voigt,hysteretic"


def test_criteria_agree_with_a_hand_computation():
    """Six residuals, k = 3: -2 ln L summed from scipy's normal density at
    the maximum-likelihood variance RSS / n; AICc and BIC by hand."""
    residuals = np.array([0.3, -0.1, 0.4, -0.2, 0.1, 0.05])
    n, k = residuals.size, 3
    rss = float(np.sum(residuals**2))  # 0.3125
    minus_two_log_l = -2 * norm.logpdf(residuals, scale=math.sqrt(rss / n)).sum()
    found = selection.criteria(rss, n, k)
    assert found["aic"] == pytest.approx(minus_two_log_l + 6, rel=1e-12)
    assert found["aicc"] == pytest.approx(minus_two_log_l + 6 + 2 * 3 * 4 / (6 - 3 - 1), rel=1e-12)
    assert found["bic"] == pytest.approx(minus_two_log_l + 3 * math.log(6), rel=1e-12)
    assert found["aic"] == pytest.approx(6 * (math.log(2 * math.pi * 0.3125 / 6) + 1) + 6)
    assert selection.criteria(rss, 4, 3)["aicc"] is None  # n - k - 1 = 0: undefined


def test_akaike_weights_by_hand():
    """Weights exp(-D/2) / sum: for criteria 10, 12, 20 they are 1, e^-1,
    e^-5 over their sum."""
    total = 1 + math.exp(-1) + math.exp(-5)
    assert selection.weights([10.0, 12.0, 20.0]) == pytest.approx(
        [1 / total, math.exp(-1) / total, math.exp(-5) / total], rel=1e-12)
    assert sum(selection.weights([1e4, 1e4 + 900.0])) == pytest.approx(1.0)


def _law(name: str, fields: int, aicc: float, bic: float, lack: bool = False):
    """A LawFit with made-up criteria and a stand-in for its fit."""
    result = SimpleNamespace(problem=SimpleNamespace(fields=[None] * fields), lack_of_fit=lack,
                             check={"rms_over_noise": 3.0 if lack else 1.0})
    return selection.LawFit(name, result, None, {"aic": aicc, "aicc": aicc, "bic": bic})


@pytest.mark.parametrize("simple, complex_, preferred, said", [
    ((100.0, 100.0), (99.0, 101.0), "simple", "do not distinguish simple, complex"),
    ((101.9, 101.0), (100.0, 100.0), "simple", "do not distinguish"),
    ((103.0, 102.0), (100.0, 101.5), "complex", "support complex weakly"),
    ((107.0, 104.0), (100.0, 101.0), "complex", "support complex clearly"),
    ((150.0, 150.0), (100.0, 100.0), "complex", "support complex strongly"),
])
def test_the_simpler_law_is_kept_unless_the_data_need_more(simple, complex_, preferred, said):
    """Among laws within 2 of the smallest AICc the one of fewest
    parameters is preferred; beyond, the verdict grades the gap (weak up
    to 4, clear up to 10, strong above)."""
    comparison = selection.rank([_law("simple", 2, *simple), _law("complex", 3, *complex_)])
    assert comparison.preferred == preferred
    assert said in comparison.verdict, comparison.verdict
    assert sum(f.weight for f in comparison.fits) == pytest.approx(1.0)


def test_the_verdict_says_when_bic_disagrees_and_when_no_law_fits():
    comparison = selection.rank([_law("simple", 2, 106.0, 100.0), _law("complex", 3, 100.0, 103.0, True)])
    assert comparison.preferred == "complex"
    assert "BIC prefers simple" in comparison.verdict
    assert "but complex shows lack of fit (rms 3 times the noise): none of these laws" in \
        comparison.verdict
    failed = selection.rank([selection.LawFit("a", None, "it broke")])
    assert failed.preferred is None and "a: it broke" in failed.verdict
    some = selection.rank([_law("simple", 2, 100.0, 100.0), selection.LawFit("b", None, "no")])
    assert some.preferred == "simple" and some.verdict.startswith("only simple could be compared")
    assert some.verdict.endswith("; not fitted: b")


def test_a_comparison_whose_every_fit_fails_is_one_line_exit_1(workdir, capsys, monkeypatch):
    """Each law stops at its run limit (here lowered to 5 model runs): the
    warnings name the law, then one line, exit 1, no table written."""
    import porolines.leastsq

    monkeypatch.setattr(porolines.leastsq, "MAX_RUNS", 5)
    data = independent_data.write(workdir / "d.csv", independent_data.areas(1.2e-4, 4e-4), 0.01, 0)
    before = set(workdir.iterdir())
    status, out, err = run(capsys, "fit", workdir / "q16.yaml", "--data", data, "--compare-laws",
                           LAWS, *[a for s in SETS for a in ("--set", s)])
    assert status == 1 and out == "", err
    assert "warning: kelvin-voigt: the fit failed: the fit stopped at its limit of 5" in err
    assert err.strip().splitlines()[-1].startswith(
        "porolines: no law could be compared: kelvin-voigt: the fit stopped at its limit"), err
    assert set(workdir.iterdir()) == before


class _Terminal:
    """A stream that says it is a terminal, keeping what is written."""

    def __init__(self):
        self.text = ""

    def isatty(self):
        return True

    def write(self, text):
        self.text += text

    def flush(self):
        pass


def test_a_comparison_keeps_one_progress_line_on_a_terminal(workdir):
    """On a terminal one line shows the law being fitted, its runs and best
    rms (rewritten in place), each warning on a line of its own after it;
    off a terminal nothing (the command line's tests: no carriage return)."""
    data = independent_data.write(workdir / "d.csv", independent_data.areas(1.2e-4, 4e-4),
                                  0.01, 0)
    problems = selection.problems([workdir / "q16.yaml"], [data], SETS, ["packing.Kk",
                                  "packing.etak"], LAWS.split(","), [])
    terminal, warned = _Terminal(), []

    def warn(line):
        warned.append((line, terminal.text))

    comparison = selection.compare(problems, intervals="linearised", on_warning=warn,
                                   noise=1e-6, stream=terminal)  # 1 mm^2: lack of fit, a warning
    shown = terminal.text.split("\r\033[K  ")[1:]
    first = [t for t in shown if t.startswith("kelvin-voigt (law 1 of 2): ")]
    second = [t for t in shown if t.startswith("hysteretic (law 2 of 2): ")]
    assert first and second and len(first) + len(second) == len(shown)
    assert shown.index(second[0]) == len(first)  # one law after the other
    assert "model runs, best rms " in first[-1] and "(limit 200 runs)" in first[-1]
    runs = int(first[-1].split(": ")[1].split()[0])
    assert runs == next(f.result.model_runs for f in comparison.fits if f.law == "kelvin-voigt")
    assert terminal.text.endswith("\n")
    for line, before in warned:  # the line was ended before each warning
        assert before.endswith("\n"), (line, before[-80:])
    assert any("lack of fit" in line for line, _ in warned)
    quiet = io.StringIO()
    selection.compare(problems, intervals="linearised", stream=quiet)
    assert quiet.getvalue() == ""


def test_a_comparison_whose_laws_determine_nothing_exits_2(workdir, capsys):
    """Three points while the cavity opens (issue 25) determine neither K k
    nor eta k of either law: each law's fit fails so (warned of, naming the
    law), then the first's one line, exit 2, no table."""
    from porolines.experiments import write_data

    areas = independent_data.noisy(independent_data.areas(1.2e-4, 4e-4), 0.01, 14)
    data = write_data(workdir / "early.csv", independent_data.TIMES[:3], areas[:3],
                      ["SYNTHETIC data from an independent solver"])
    before = set(workdir.iterdir())
    status, out, err = run(capsys, "fit", workdir / "q16.yaml", "--data", data, "--compare-laws",
                           LAWS, "--fixed", "law.parameters.unloading", "--set",
                           "schedule.cycles=1", "--set", "numerics.cells=40")
    assert status == 2 and out == "", err
    lines = err.strip().splitlines()
    assert any(line.startswith("porolines: warning: hysteretic: the fit failed: ") and
               "nothing is determined by these data" in line for line in lines), err
    assert lines[-1].startswith(f"porolines: {data}: nothing is determined by these data: "
                                "packing.Kk: its 95 % interval"), lines[-1]
    assert "\r" not in err and set(workdir.iterdir()) == before


def _compare(capsys, workdir, data, *extra):
    status, out, err = run(capsys, "fit", workdir / "q16.yaml", "--data", data, "--json",
                           "--compare-laws", LAWS, "--intervals", "linearised", "--workers", "2",
                           "-o", workdir / f"{data.stem}_laws.csv", "--force",
                           *[a for s in SETS for a in ("--set", s)], *extra)
    assert status == 0, err
    return json.loads(out), err


@pytest.fixture(scope="module")
def clean():
    """Noise-free areas of the independent solvers: Kelvin-Voigt, and the
    hysteretic law at unloading 0.7 (a relaxation 1.4 times as fast as
    Kelvin-Voigt's, not 2.5 as at the example's 0.4)."""
    return {"kelvin-voigt": independent_data.areas(TRUTH["kk"], TRUTH["etak"]),
            "hysteretic": independent_data.areas(TRUTH["kk"], TRUTH["etak"], unloading=0.7)}


@pytest.mark.parametrize("seed", [1, 2])
def test_hysteretic_data_choose_the_hysteretic_law(workdir, capsys, clean, seed):
    """1 % noise on hysteretic data (unloading 0.7): hysteretic preferred
    with weight > 0.99, its unloading interval covering 0.7; Kelvin-Voigt
    flagged as lacking fit."""
    data = independent_data.write(workdir / f"h{seed}.csv", clean["hysteretic"], 0.01, seed)
    report, err = _compare(capsys, workdir, data)
    laws = {entry["law"]: entry for entry in report["laws"]}
    assert report["preferred"] == "hysteretic", report["verdict"]
    assert laws["hysteretic"]["weight"] > 0.99 and "support hysteretic" in report["verdict"]
    assert laws["kelvin-voigt"]["lack_of_fit"] and not laws["hysteretic"]["lack_of_fit"]
    (unloading,) = [p for p in laws["hysteretic"]["parameters"]
                    if p["field"] == "law.parameters.unloading"]
    low, high = unloading["interval_95"]
    assert low < 0.7 < high
    table = (workdir / f"h{seed}_laws.csv").read_text().splitlines()
    assert table[0].startswith("law,k,rms [mm^2],noise [mm^2]") and table[2].startswith("hysteretic,4,")
    assert table[-1] == f"# verdict: {report['verdict']}"
    assert (workdir / f"h{seed}_laws.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("seed", [1, 2])
def test_kelvin_voigt_data_do_not_choose_the_more_complex_law(workdir, capsys, clean, seed):
    """1 % noise on Kelvin-Voigt data, which the hysteretic law contains at
    unloading 1: Kelvin-Voigt preferred, the hysteretic fit's unloading
    interval covering 1, neither lacking fit; K k and eta k within their
    intervals of the truth."""
    data = independent_data.write(workdir / f"k{seed}.csv", clean["kelvin-voigt"], 0.01, seed)
    report, _ = _compare(capsys, workdir, data)
    laws = {entry["law"]: entry for entry in report["laws"]}
    assert report["preferred"] == "kelvin-voigt", report["verdict"]
    assert not laws["kelvin-voigt"]["lack_of_fit"] and not laws["hysteretic"]["lack_of_fit"]
    assert laws["hysteretic"]["aic"] - laws["kelvin-voigt"]["aic"] > -4  # no real gain
    fields = {p["field"]: p for p in laws["hysteretic"]["parameters"]}
    low, high = fields["law.parameters.unloading"]["interval_95"]
    assert low < 1 < high
    for entry in laws["kelvin-voigt"]["parameters"]:
        truth = TRUTH["kk" if entry["field"] == "packing.Kk" else "etak"]
        assert entry["interval_95"][0] < truth < entry["interval_95"][1], entry


def test_the_independent_data_are_the_models(clean):
    """The two solvers agree with porolines at the fits' N = 40 to 2e-3 of
    the largest area (a fifth of the 1 % noise), so a fit's misfit is the
    law's, not the discretisation's."""
    import porolines
    from porolines.casefile import load_case
    from porolines.experiments import areas_at

    for law, sets in (("kelvin-voigt", []), ("hysteretic", ["law.name=hysteretic",
                                                            "law.parameters.unloading=0.7"])):
        case = load_case(CASES / "q16.yaml", [*SETS[:2], "packing.Kk=1.2e-4 Pa*m^2",
                                              "packing.etak=4e-4 Pa*s*m^2", *sets])
        model = areas_at(porolines.solve(case), independent_data.TIMES)
        assert np.max(np.abs(model - clean[law])) < 2e-3 * clean[law].max(), law


BAD = {
    "one law": (["--compare-laws", "hysteretic"], "give two laws or more"),
    "unknown law": (["--compare-laws", "kelvin-voigt,nope"], "--compare-laws nope: no such "
                    "stress law (laws: "),
    "twice": (["--compare-laws", "hysteretic,hysteretic"], "--compare-laws hysteretic: given twice"),
    "fixed alone": (["--fixed", "law.parameters.unloading"], "give --compare-laws too"),
    "fixed stray": (["--compare-laws", LAWS, "--fixed", "law.parameters.exponent"],
                    "--fixed law.parameters.exponent: not a numeric parameter of any law compared"),
    "table suffix": (["--compare-laws", LAWS, "-o", "t.txt"], "give a name ending in .csv"),
}


@pytest.mark.parametrize("name", sorted(BAD))
def test_bad_comparisons_are_one_line_exit_2_before_any_run(workdir, capsys, name):
    extra, message = BAD[name]
    (workdir / "d.csv").write_text("time [s], area [mm^2]\n" +
                                   "".join(f"{t}, {100 + t}\n" for t in range(1, 100, 7)))
    before = set(workdir.iterdir())
    status, _, err = run(capsys, "fit", workdir / "q16.yaml", "--data", workdir / "d.csv",
                         "--set", "schedule.cycles=1", *extra)
    assert status == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert set(workdir.iterdir()) == before


def test_a_plot_already_beside_the_table_is_kept_without_force(workdir, capsys):
    """The comparison's plot goes beside its table (CASE_laws.png): one
    there already is refused before any run, as the table would be."""
    (workdir / "d.csv").write_text("time [s], area [mm^2]\n" +
                                   "".join(f"{t}, {100 + t}\n" for t in range(1, 100, 7)))
    (workdir / "q16_laws.png").write_text("an earlier plot")
    status, _, err = run(capsys, "fit", workdir / "q16.yaml", "--data", workdir / "d.csv",
                         "--set", "schedule.cycles=1", "--compare-laws", LAWS)
    assert status == 2 and len(err.strip().splitlines()) == 1, err
    assert "q16_laws.png exists; use --force to overwrite it" in err
    assert (workdir / "q16_laws.png").read_text() == "an earlier plot"


@pytest.mark.slow
def test_the_generating_law_wins_in_nine_of_ten_seeds():
    """benchmarks/law_selection.py at 10 seeds: the law that made the data
    (Kelvin-Voigt, or hysteretic at unloading 0.4 to 0.95) is preferred in
    at least 9 of them. About 2.5 minutes on two cores; run with -m slow."""
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "benchmarks" / "law_selection.py"
    done = subprocess.run([sys.executable, script, "--seeds", "10", "--workers", "2", "--json"],
                          capture_output=True, text=True, timeout=3600)
    assert done.returncode == 0, done.stderr
    for row in json.loads(done.stdout.splitlines()[-1]):
        assert row["picked"][row["law"]] >= 9, row


def test_the_laws_compared_derive_their_cases_from_one_read_of_the_case_file(workdir,
                                                                              monkeypatch):
    """Each law's case is the case file read once, its law changed by
    model_copy: as the file read again with the law's --set texts gives it."""
    import porolines.casefile
    from porolines.casefile import load_case

    data = independent_data.write(workdir / "d.csv", independent_data.areas(1.2e-4, 4e-4),
                                  0.01, 0)
    reads, real = [], porolines.casefile._text
    monkeypatch.setattr(porolines.casefile, "_text", lambda path: reads.append(path) or real(path))
    problems = selection.problems([workdir / "q16.yaml"], [data], SETS, ["packing.Kk"],
                                  ["kelvin-voigt", "hysteretic"], [])
    assert reads == [workdir / "q16.yaml"]
    monkeypatch.undo()
    for law, problem in problems.items():
        item = problem.experiments[0]
        again = load_case(item.case_path, list(item.overrides))
        assert again.law.name == law
        assert item.case.model_dump() == again.model_dump()


def test_case_files_with_different_laws_are_refused(workdir):
    """Each law compared is set alike in every case file, from the first's
    law section: files whose own laws differ would each be fitted with
    another law under the same name, so they are refused, naming both."""
    from porolines.errors import CaseError

    other = workdir / "other.yaml"
    other.write_text((workdir / "q16.yaml").read_text().replace(
        "name: kelvin-voigt", "name: hysteretic"))
    data = independent_data.write(workdir / "d.csv", independent_data.areas(1.2e-4, 4e-4),
                                  0.01, 0)
    with pytest.raises(CaseError, match=r"other.yaml: --compare-laws: its law "
                       r"\(hysteretic.*is not that of .*q16.yaml \(kelvin-voigt"):
        selection.problems([workdir / "q16.yaml", other], [data, data], SETS, ["packing.Kk"],
                           ["kelvin-voigt", "hysteretic"], [])
    assert selection.problems([workdir / "q16.yaml", workdir / "q16.yaml"], [data, data], SETS,
                              ["packing.Kk"], ["kelvin-voigt", "hysteretic"], [])
