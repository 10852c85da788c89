"""porolines export: a result file as CSV, units in the headers."""

import csv

import numpy as np
import pytest

from porolines import results

from helpers import run


def read_csv(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


@pytest.fixture(scope="module")
def q16_result(tmp_path_factory):
    """One q16 cycle (135 s injection, 135 s relaxation) on a coarse grid."""
    from porolines import cli
    from helpers import CASES

    folder = tmp_path_factory.mktemp("export")
    status = cli.main(["run", str(CASES / "q16.yaml"), "-o", str(folder / "q16.h5"),
                       "--set", "schedule.cycles=1", "--set", "numerics.cells=100"])
    assert status == 0
    return folder / "q16.h5"


def test_the_time_series_has_units_in_its_headers(q16_result, capsys, tmp_path):
    out = tmp_path / "series.csv"
    status, printed, err = run(capsys, "export", q16_result, "-o", out)
    assert status == 0 and printed == f"wrote {out}\n", err
    head, rows = read_csv(out)
    assert head == ["time [s]", "cavity_radius [mm]", "cavity_area [mm^2]",
                    "injection_pressure [K]", "injection_rate [mL/min]", "phase"]
    sol, _ = results.read(q16_result)
    assert len(rows) == len(sol)
    t, a, area, p = (np.array([float(r[k]) for r in rows]) for k in range(4))
    np.testing.assert_allclose(area, np.pi * a**2, rtol=1e-13)  # mm^2 from mm
    np.testing.assert_allclose(a, sol["cavity radius"] * 1e3, rtol=5e-15)  # 15 digits
    assert a[0] == pytest.approx(1.25, rel=1e-15) and t[-1] == pytest.approx(270.0, rel=1e-12)
    assert np.all(np.diff(t) >= 0) and np.all(p[t < 135] > 0)
    rate = np.array([float(r[4]) for r in rows])
    assert np.all(rate[t < 135] == pytest.approx(16.0, rel=1e-12)) and np.all(rate[t > 135] == 0)
    phases = [r[5] for r in rows]
    assert phases[0] == "injection" and phases[-1] == "relaxation"
    assert phases.count("injection") == np.sum(t <= 135) - 1  # the switch has a row in each phase


def test_profiles_at_chosen_times(q16_result, capsys, tmp_path):
    out = tmp_path / "q16.csv"
    status, printed, _ = run(capsys, "export", q16_result, "-o", out, "--profiles", "45,2 min,270")
    profiles = tmp_path / "q16_profiles.csv"
    assert status == 0 and printed == f"wrote {out}, {profiles}\n"
    head, rows = read_csv(profiles)
    assert head == ["time [s]", "r [mm]", "porosity_change", "porosity", "stress [K]",
                    "pressure [K]", "displacement [mm]", "solid_velocity [mm/s]"]
    values = np.array(rows, dtype=float)
    assert values.shape == (3 * 100, 8)
    np.testing.assert_allclose(np.unique(values[:, 0]), [45, 120, 270], rtol=1e-12)
    phi, porosity = values[:, 2], values[:, 3]
    np.testing.assert_allclose(porosity, 0.51 + 0.49 * phi, rtol=1e-14)  # phi_f from phi
    r = values[:, 1].reshape(3, 100)
    assert np.all(np.diff(r, axis=1) > 0) and r.max() < 105.25
    # pressure is zero at the rim and highest at the wall while injecting
    pressure = values[:, 5].reshape(3, 100)
    assert abs(pressure[0, -1]) < 1e-2 * pressure[0, 0]


def test_export_refuses_times_that_are_no_output_and_keeps_existing_files(q16_result, capsys,
                                                                         tmp_path):
    out = tmp_path / "q16.csv"
    for times, message in (("45.5", "no output at t = 45.5 s (the run has outputs from 0 to 270 s;"
                                     " the nearest is 45 s)"),
                           ("300", "no output at t = 300 s"),
                           ("soon", "'soon' is not a time"),
                           ("1 000 s", "'1 000 s' is not a time")):  # pint alone reads 0 s
        status, _, err = run(capsys, "export", q16_result, "-o", out, "--profiles", times)
        assert status == 2 and message in err and len(err.splitlines()) == 1, err
        assert not out.exists()
    out.write_text("precious")
    status, _, err = run(capsys, "export", q16_result, "-o", out)
    assert status == 2 and "--force" in err and out.read_text() == "precious"
    assert run(capsys, "export", q16_result, "-o", out, "--force")[0] == 0
    assert out.read_text().startswith("time [s],")


def test_a_dimensionless_result_is_exported_in_model_units(workdir, capsys):
    (workdir / "d.yaml").write_text("dimensionless: {a0: 0.0119, beta: 5}\n"
                                    "schedule: {phases: [{rate: 0.004, duration: 10}]}\n"
                                    "numerics: {cells: 50}\n")
    assert run(capsys, "run", workdir / "d.yaml")[0] == 0
    assert run(capsys, "export", workdir / "d.h5", "--profiles", "5")[0] == 0
    head, rows = read_csv(workdir / "d.csv")
    assert head == ["time [T_pe]", "cavity_radius [b]", "cavity_area [b^2]",
                    "injection_pressure [K]", "injection_rate [alpha]", "phase"]
    assert float(rows[0][1]) == pytest.approx(0.0119, rel=1e-14)
    assert read_csv(workdir / "d_profiles.csv")[0][:2] == ["time [T_pe]", "r [b]"]


def test_a_spherical_result_exports_the_cavity_volume(workdir, capsys):
    assert run(capsys, "run", workdir / "sphere.yaml", "--set", "numerics.cells=50")[0] == 0
    assert run(capsys, "export", workdir / "sphere.h5")[0] == 0
    head, rows = read_csv(workdir / "sphere.csv")
    assert head[2] == "cavity_volume [mL]"
    a, volume = (np.array([float(r[k]) for r in rows]) for k in (1, 2))
    np.testing.assert_allclose(volume, 4 / 3 * np.pi * a**3 * 1e-3, rtol=1e-13)  # mL from mm


def test_numbers_are_written_to_15_significant_digits(q16_result, capsys, tmp_path):
    """132 s and 16 mL/min, not 132.00000000000003 s and 16.000000000000004 mL/min."""
    from porolines.export import cell

    assert cell(132.00000000000003) == "132" and cell(np.float64(16.000000000000004)) == "16"
    assert cell(1.2345678901234567e-9) == "1.23456789012346e-09" and cell("injection") == "injection"
    out = tmp_path / "digits.csv"
    assert run(capsys, "export", q16_result, "-o", out, "--profiles", "45")[0] == 0
    for path in (out, tmp_path / "digits_profiles.csv"):
        head, rows = read_csv(path)
        numbers = [v for row in rows for v in row if v and v[0].isdigit() or v.startswith("-")]
        assert numbers and all(len(v.lstrip("-").split("e")[0].replace(".", "")
                                   .lstrip("0")) <= 15 for v in numbers)
    times = [row[0] for row in read_csv(out)[1]]
    assert "132" in times and "16" in [row[4] for row in read_csv(out)[1]]
