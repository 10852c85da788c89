"""Result files read by the rest of the ecosystem (issue 26): xarray through
h5netcdf (HDF5 dimension scales), and units strings that unit parsers
read as the right quantity (pint here; "K" for "in units of the bulk
modulus" read as kelvin)."""

import subprocess
import sys

import h5py
import numpy as np
import pint
import pytest

from porolines import results
from porolines.simulation import Simulation

from helpers import CASES, dimensionless_case, q16_phases, run

xr = pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")

UREG = pint.UnitRegistry()
FIELD_NAMES = ["r", "r_faces", "porosity_change", "stress", "pressure"]
DIMENSIONS = {"cell", "face", "unknown", "kink", "record", "point"}  # scales that hold no data


def small_run(tmp_path_factory, name: str):
    """The result of ``cases/NAME.yaml`` run through the command line, one
    cycle on 40 cells."""
    from porolines import cli

    out = tmp_path_factory.mktemp(name) / f"{name}.h5"
    status = cli.main(["run", str(CASES / f"{name}.yaml"), "-o", str(out), "--no-plots",
                       "--set", "numerics.cells=40", "--set", "schedule.cycles=1"])
    assert status == 0
    return out


@pytest.fixture(scope="module")
def q16(tmp_path_factory):
    """One q16 cycle: a physical case without K, so stresses are stored in units of K."""
    return small_run(tmp_path_factory, "q16")


@pytest.fixture(scope="module")
def pressure(tmp_path_factory):
    """A physical case that gives K (stresses in Pa) and holds a pressure."""
    return small_run(tmp_path_factory, "pressure")


@pytest.fixture(scope="module")
def dimensionless(tmp_path_factory):
    """A dimensionless hysteretic case (branches stored), with the radial
    fields stored by default (porosity not: no porosity is known)."""
    case = dimensionless_case(q16_phases(5.0, 5.0), beta=5.0, law="hysteretic",
                              law_parameters={"unloading": 0.2}, cells=20)
    out = tmp_path_factory.mktemp("dimensionless") / "d.h5"
    Simulation(case).solve(output=out)
    return out


def units_in(path) -> dict:
    """Every units string in the file: "dataset" or "object@attribute" -> units."""
    units = {}
    with h5py.File(path) as f:
        def collect(name, obj):
            for key, value in obj.attrs.items():
                if key == "units":
                    units[name] = str(value)
                elif key.endswith("_units"):
                    values = np.atleast_1d(value).astype(str)
                    for k, v in enumerate(values):
                        units[f"{name}@{key[:-6]}[{k}]"] = v
        collect("/", f)
        f.visititems(collect)
    return units


def quantity(units: str):
    return UREG.Quantity(1.0, units)


# --- import porolines; porolines.results.read(path)

def test_results_read_after_a_plain_import(q16):
    done = subprocess.run([sys.executable, "-c", "import porolines\n"
                           f"sol, attrs = porolines.results.read({str(q16)!r})\nprint(len(sol))"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert int(done.stdout) > 100


def test_an_unknown_attribute_is_still_an_attribute_error():
    import porolines

    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        porolines.nothing  # noqa: B018
    assert callable(porolines.laws)  # the function, not the module porolines.laws


# --- xarray

@pytest.mark.parametrize("name", ["q16", "pressure", "dimensionless"])
def test_every_group_opens_in_xarray(name, request):
    path = request.getfixturevalue(name)
    tree = xr.open_datatree(path, engine="h5netcdf")
    for node in tree.subtree:
        for variable in node.to_dataset().data_vars.values():
            assert "units" in variable.attrs or variable.dtype.kind in "USO", (node.path,
                                                                               variable.name)
    tree.close()


ROOT_SERIES = {"cavity_radius", "cavity_area", "cavity_velocity", "injection_pressure",
               "injection_rate", "phase"}
ROOT_FIELDS = {"r", "r_faces", "porosity_change", "porosity", "stress", "pressure",
               "displacement", "solid_velocity"}  # by default, all of output.fields' list


def test_the_cavity_series_and_the_fields_in_a_plain_open_dataset(q16):
    with xr.open_dataset(q16, engine="h5netcdf") as ds:
        assert dict(ds.sizes) == {"time": ds.time.size, "cell": 40, "face": 41}
        assert ds.time.size > 100 and list(ds.coords) == ["time"]
        assert ds.time.attrs["units"] == "s" and ds.time[-1] == pytest.approx(270.0)
        assert set(ds.data_vars) == ROOT_SERIES | ROOT_FIELDS
        assert [ds[v].attrs["units"] for v in ("cavity_radius", "cavity_area",
                                               "cavity_velocity")] == ["m", "m^2", "m/s"]
        assert ds.cavity_radius.dims == ("time",) and ds.cavity_radius[0] * 1e3 == \
            pytest.approx(1.25)
        assert ds.injection_rate.attrs["units"] == "m^3/s"
        assert ds.injection_rate[0] * 6e7 == pytest.approx(16.0)
        assert ds.injection_pressure.attrs == {
            "units": "1", "long_name": "injection pressure / bulk modulus K",
            "description": "fluid pressure at the wall, p(a)"}
        assert ds.stress.dims == ("time", "cell") and ds.r_faces.dims == ("time", "face")
        assert ds.r.attrs["units"] == "m" and ds.porosity.attrs["units"] == "1"
        assert ds.stress.attrs["long_name"] == "stress / bulk modulus K"
        # the wall moves with the cavity: the first face is at r = a
        np.testing.assert_allclose(ds.r_faces[:, 0], ds.cavity_radius, rtol=1e-6)
    with xr.open_datatree(q16, engine="h5netcdf") as tree:
        assert tree["grid/xi_faces"].dims == ("face",) and tree["grid/xi_centres"].dims == ("cell",)
        assert tree["state/y"].dims == ("time", "unknown") and tree["state/y"].shape[1] == 81
        assert tree["phases/name"].values.tolist() == ["injection", "relaxation"]
        assert tree["phases/end"].attrs["units"] == "s"
        steady = tree["steady"].to_dataset()
        assert steady.stress.dims == ("rate", "point") and steady.rate.attrs["units"] == "m^3/s"
        assert steady.stress.attrs["units"] == "1"


def test_fields_and_branches_in_xarray(dimensionless):
    with xr.open_datatree(dimensionless, engine="h5netcdf") as tree:
        fields = tree.to_dataset()
        assert set(FIELD_NAMES) <= set(fields.data_vars) and "porosity" not in fields
        assert fields.stress.dims == ("time", "cell") and fields.r_faces.dims == ("time", "face")
        assert fields.stress.shape == (tree.time.size, 20) and fields.r_faces.shape[1] == 21
        assert fields.stress.attrs["long_name"] == "stress / bulk modulus K"
        assert fields.r.attrs["long_name"] == "r / b"
        assert tree["state/branch"].dims == ("time", "kink", "cell")
        assert tree["time"].attrs == {"units": "1",
                                      "long_name": "time since the start of the run / T_pe",
                                      "description": "time since the start of the run"}


# --- the radial fields: float32, by default, off with output.fields: []

def test_the_stored_fields_are_the_solution_s_to_float32_rounding(q16):
    """Each field as float32 is the field porolines derives (float64) to
    half a unit in float32's last place, 2^-24 = 6e-8 relative, zeros exact."""
    sol, _ = results.read(q16)
    with h5py.File(q16) as f:
        for name in sorted(ROOT_FIELDS):
            stored = f[name]
            assert stored.dtype == np.float32 and stored.compression == "gzip", name
            exact = sol[name.replace("_", " ")]
            np.testing.assert_array_equal(stored[()], exact.astype(np.float32), err_msg=name)
            nonzero = exact != 0
            error = np.abs(stored[()][nonzero] - exact[nonzero]) / np.abs(exact[nonzero])
            assert error.max() <= 2.0 ** -24, name


def test_no_fields_with_an_empty_list(tmp_path):
    from porolines import cli

    out = tmp_path / "bare.h5"
    assert cli.main(["run", str(CASES / "q16.yaml"), "-o", str(out), "--no-plots",
                     "--set", "numerics.cells=40", "--set", "schedule.cycles=1",
                     "--set", "output.fields=[]"]) == 0
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert set(ds.data_vars) == ROOT_SERIES
    sol, _ = results.read(out)
    assert sol["stress"].shape == (len(sol), 40)  # porolines derives them still


def test_some_fields_only(tmp_path):
    from porolines import cli

    out = tmp_path / "some.h5"
    assert cli.main(["run", str(CASES / "q16.yaml"), "-o", str(out), "--no-plots",
                     "--set", "numerics.cells=40", "--set", "schedule.cycles=1",
                     "--set", "output.fields=[r, porosity]"]) == 0
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert set(ds.data_vars) == ROOT_SERIES | {"r", "porosity"}


def test_a_full_buffer_writes_whole_chunks_and_keeps_the_rest(tmp_path, monkeypatch):
    """With a buffer of a few rows and chunks of fewer: every output is
    written once, in order, whatever was kept back at each flush."""
    from porolines.casefile import load_case

    case = load_case(CASES / "q16.yaml", ["schedule.cycles=1", "numerics.cells=20"])
    sol = Simulation(case).solve()
    monkeypatch.setattr(results, "FIELD_CHUNK_BYTES", 3 * 4 * 21)  # 3 rows of a field
    monkeypatch.setattr(results, "BUFFER_BYTES", 7 * (8 * 41 + 4 * (7 * 20 + 21)))  # 7 rows
    monkeypatch.setattr(results, "FLUSH_SECONDS", 1e9)
    path = results.write(tmp_path / "small.h5", sol, Simulation(case))
    with h5py.File(path) as f:
        assert f["stress"].chunks == (3, 20) and f["time"].shape == (len(sol),)
        np.testing.assert_array_equal(f["state/y"][()], sol.history.y)
        np.testing.assert_array_equal(f["r_faces"][()], sol["r faces"].astype(np.float32))
    back, _ = results.read(path)
    for name in ("time", "cavity area", "injection pressure"):
        np.testing.assert_array_equal(back[name], sol[name])
    np.testing.assert_array_equal(back.phase, sol.phase)


def test_a_file_with_the_cavity_in_its_old_group_still_reads(q16, tmp_path):
    """Files written before issue 26 kept the cavity's series in /cavity."""
    old = tmp_path / "old.h5"
    old.write_bytes(q16.read_bytes())
    with h5py.File(old, "r+") as f:
        f.create_group("cavity")
        for name in ("radius", "area", "velocity"):
            f.move(f"cavity_{name}", f"cavity/{name}")
    sol, _ = results.read(old)
    new, _ = results.read(q16)
    for name in ("cavity radius", "cavity area", "cavity velocity"):
        np.testing.assert_array_equal(sol[name], new[name])
    assert "cavity radius" in sol._scalars  # read, not derived


# --- units

@pytest.mark.parametrize("name", ["q16", "pressure", "dimensionless"])
def test_every_units_string_parses_and_none_is_a_temperature(name, request):
    path = request.getfixturevalue(name)
    units = units_in(path)
    assert units
    for where, u in units.items():
        q = quantity(u)
        assert not q.check("[temperature]"), (where, u)
    # a stress or pressure is a pressure where K is known, a pure number otherwise
    stresses = [w for w in units
                if w.split("/")[-1] in ("injection_pressure", "stress", "pressure")]
    assert len(stresses) >= 3
    physical = name == "pressure"
    for where in stresses:
        q = quantity(units[where])
        assert q.check("[pressure]") if physical else q.dimensionless, (where, units[where])


@pytest.mark.parametrize("name", ["q16", "pressure", "dimensionless"])
def test_every_dataset_and_every_number_has_units(name, request):
    path = request.getfixturevalue(name)
    with h5py.File(path) as f:
        def check(where, obj):
            if isinstance(obj, h5py.Dataset):
                text = obj.dtype.kind == "O"
                assert "units" in obj.attrs or text, where  # text: no units
                assert "long_name" in obj.attrs, where
            for key, value in obj.attrs.items():
                if key in ("DIMENSION_LIST", "REFERENCE_LIST", "CLASS", "NAME") or \
                        key.endswith("_units"):
                    continue
                number = np.asarray(value).dtype.kind in "fiu"
                if number and key != "units":
                    assert f"{key}_units" in obj.attrs, (where, key)
        check("/", f)
        f.visititems(check)


def test_the_units_of_the_numbers_given(q16, pressure):
    with h5py.File(q16) as f:
        assert f.attrs["T_pe_units"] == "s" and f.attrs["beta_units"] == "1"
        assert list(f.attrs["rate_units"]) == ["m^3/s", "m^3/s"]
        assert list(f["phase"].attrs["rates_units"]) == ["m^3/s", "m^3/s"]
        assert f.attrs["scale_stress_units"] == "Pa" and np.isnan(f.attrs["scale_stress"])
        assert f.attrs["stats_solve_time_s_units"] == "s" and f.attrs["stats_steps_units"] == "1"
        assert f["grid/xi_faces"].attrs["units"] == "1"
    with h5py.File(pressure) as f:
        assert list(f.attrs["rate_units"]) == ["Pa", "m^3/s"]  # a held pressure, then a rate
        assert f["injection_pressure"].attrs["units"] == "Pa"
        assert f["injection_pressure"].attrs["long_name"] == "injection pressure"


def test_stats_read_back_without_their_units(q16):
    sol, attrs = results.read(q16)
    assert not [k for k in sol.stats if k.endswith("_units")]
    assert attrs["T_pe_units"] == "s"


def test_a_file_with_the_old_units_still_reads(q16, tmp_path, capsys):
    """Files written before issue 26 say "K" for stresses in units of K;
    porolines takes its units from the scales, never from these strings."""
    old = tmp_path / "old.h5"
    old.write_bytes(q16.read_bytes())
    with h5py.File(old, "r+") as f:
        for name in ("injection_pressure", "steady/stress", "steady/pressure"):
            f[name].attrs["units"] = "K"
            del f[name].attrs["long_name"]
    sol, _ = results.read(old)
    new, _ = results.read(q16)
    np.testing.assert_array_equal(sol["injection pressure"], new["injection pressure"])
    status, out, err = run(capsys, "export", old, "-o", tmp_path / "old.csv")
    assert status == 0, err
    assert "injection_pressure [K]" in (tmp_path / "old.csv").read_text().splitlines()[0]
