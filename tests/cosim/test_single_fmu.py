"""cosim as a general FMI 2.0 importer: single FMUs run directly, start values of every type,
input files, every variable type recorded, clear refusals; proved on the Modelica Reference FMUs
in ../shared/fmus/reference/fmi2 against fmpy's own Co-Simulation loop, bit for bit."""
import csv
import pathlib
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.util import read_csv

from cosim_fixtures import cosim_bin  # noqa: F401 (pytest fixture)
from cosim_helpers import run_cosim
from ssp_builder import Component, write_system

REFERENCE = pathlib.Path(__file__).resolve().parents[3] / "shared" / "fmus" / "reference"
FMI2 = REFERENCE / "fmi2"
# Every FMI 2.0 Reference FMU there is; a placeholder that skips where ../shared is absent.
NAMES = sorted(p.stem for p in FMI2.glob("*.fmu")) or ["(../shared absent)"]


def reference_fmu(name, version="fmi2"):
    path = REFERENCE / version / f"{name}.fmu"
    if not path.exists():
        pytest.skip(f"{path} is absent: the Modelica Reference FMUs come with ../shared (CI has it)")
    return path


def read_cosim_csv(path):
    """Reads cosim's CSV with Python's csv module (fmpy's reader takes numbers only): a dict
    of column name -> list of the fields as text."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return {name: [row[i] for row in rows[1:]] for i, name in enumerate(rows[0])}


def fmpy_outputs(md):
    """The outputs that fmpy records by default (no Strings in FMI 2)."""
    return [v for v in md.modelVariables if v.causality == "output" and v.type != "String"]


def as_number(variable, fields):
    if variable.type == "Real":
        return np.array([float(x) for x in fields])
    return np.array([int(x) for x in fields])


def assert_equal_to_fmpy(ours_csv, expected, md):
    ours = read_cosim_csv(ours_csv)
    assert len(ours["time"]) == len(expected), (len(ours["time"]), len(expected))
    assert np.array_equal(np.array([float(t) for t in ours["time"]]), expected["time"])
    for v in fmpy_outputs(md):
        got = as_number(v, ours[v.name])
        want = np.asarray(expected[v.name])
        if v.type == "Boolean":
            want = want.astype(int)
        assert np.array_equal(got, want), (v.name, np.max(np.abs(got - want)))
    return ours


@pytest.mark.parametrize("name", NAMES)
def test_a_single_reference_fmu_runs_as_fmpy_runs_it_bit_for_bit(tmp_path, cosim_bin, name):
    fmu = reference_fmu(name)
    md = read_model_description(str(fmu))
    # Stair counts once per 0.2 s up to t = 9, where it asks to terminate.
    stop = 3.0 if name != "Stair" else 10.0
    step = 0.01 if name != "Stair" else 0.2
    out = tmp_path / "r.csv"
    run_cosim("run", fmu, "--step", step, "--stop-time", stop, "-o", out)
    expected = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=stop, output_interval=step)
    ours = assert_equal_to_fmpy(out, expected, md)
    # Every output is recorded, Strings and Enumerations too.
    assert set(ours) == {"time"} | {v.name for v in md.modelVariables if v.causality == "output"}


def test_defaults_come_from_the_fmus_default_experiment_as_in_fmpy(tmp_path, cosim_bin):
    fmu = reference_fmu("BouncingBall")
    out = tmp_path / "r.csv"
    run_cosim("run", fmu, "-o", out)
    expected = simulate_fmu(str(fmu), fmi_type="CoSimulation")
    assert_equal_to_fmpy(out, expected, read_model_description(str(fmu)))


def test_bouncing_ball_and_stair_events_land_where_fmpys_do(tmp_path, cosim_bin):
    ball = reference_fmu("BouncingBall")
    out = tmp_path / "ball.csv"
    run_cosim("run", ball, "--step", 0.01, "--stop-time", 3, "-o", out, "--record", "h", "v")
    r = read_csv(str(out))
    expected = simulate_fmu(str(ball), fmi_type="CoSimulation", stop_time=3, output_interval=0.01)
    bounces = np.flatnonzero((r["v"][:-1] < 0) & (r["v"][1:] > 0))
    assert len(bounces) >= 3, "the ball bounces"
    assert np.array_equal(bounces, np.flatnonzero((expected["v"][:-1] < 0) & (expected["v"][1:] > 0)))

    stair = reference_fmu("Stair")
    out = tmp_path / "stair.csv"
    result = run_cosim("run", stair, "--step", 0.2, "--stop-time", 10, "-o", out)
    assert "asked to end the simulation at t=9" in result.stdout
    r = read_csv(str(out))
    expected = simulate_fmu(str(stair), fmi_type="CoSimulation", stop_time=10, output_interval=0.2)
    steps = r["time"][1:][np.diff(r["counter"]) != 0]
    assert len(steps) >= 8
    assert np.array_equal(steps, expected["time"][1:][np.diff(expected["counter"]) != 0])
    assert r["time"][-1] == expected["time"][-1] == 9.0


def test_resource_reads_the_file_in_its_resources(tmp_path, cosim_bin):
    fmu = reference_fmu("Resource")
    with zipfile.ZipFile(fmu) as z:
        text = z.read("resources/y.txt").decode()
    out = tmp_path / "r.csv"
    run_cosim("run", fmu, "--step", 0.1, "--stop-time", 1, "-o", out)
    ours = read_cosim_csv(out)
    assert {int(y) for y in ours["y"]} == {ord(text[0])}


def feedthrough_inputs(path):
    """Ramps with an event at 0.5 (a time written twice), discrete changes on the step grid."""
    path.write_text(
        '"time","Float64_continuous_input","Float64_discrete_input","Int32_input",'
        '"Boolean_input","Enumeration_input"\n'
        "0,0,1,1,0,1\n"
        "0.5,1,1,1,0,1\n"
        "0.5,2,3,2,1,2\n"
        "1.25,-1.5,4,3,1,1\n"
        "2,0.3,4,-7,0,2\n")
    return path


def test_an_input_file_drives_feedthrough_and_comes_back_through_its_outputs(tmp_path, cosim_bin):
    fmu = reference_fmu("Feedthrough")
    inputs = feedthrough_inputs(tmp_path / "inputs.csv")
    out = tmp_path / "r.csv"
    step = 0.05
    run_cosim("run", fmu, "--step", step, "--stop-time", 2.5, "--input-file", inputs, "-o", out)
    signals = read_csv(str(inputs))
    expected = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=2.5,
                            output_interval=step, input=signals)
    md = read_model_description(str(fmu))
    ours = assert_equal_to_fmpy(out, expected, md)
    # Feedthrough's outputs after the step from t are the inputs applied at t: interpolated for
    # the continuous Real (the value after the event at 0.5), held for the rest.
    time = np.array([float(t) for t in ours["time"]])
    t_in = signals["time"]
    for k in range(len(time) - 1):
        t = time[k]
        after = np.searchsorted(t_in, t, side="right") - 1
        held = signals[max(after, 0)]
        assert float(ours["Float64_discrete_output"][k + 1]) == held["Float64_discrete_input"]
        assert int(ours["Int32_output"][k + 1]) == held["Int32_input"]
        assert int(ours["Enumeration_output"][k + 1]) == held["Enumeration_input"]
        assert int(ours["Boolean_output"][k + 1]) == held["Boolean_input"]
        if 0.5 <= t < 0.5 + 1e-12:
            want = 2.0
        else:
            unique = np.concatenate([t_in[:1], t_in[2:]])
            values = np.concatenate([signals["Float64_continuous_input"][:1],
                                     signals["Float64_continuous_input"][2:]])
            if t < 0.5:
                unique, values = t_in[:2], signals["Float64_continuous_input"][:2]
            want = np.interp(t, unique, values)
        assert float(ours["Float64_continuous_output"][k + 1]) == pytest.approx(want, abs=1e-12), t


def test_start_values_of_every_type(tmp_path, cosim_bin):
    fmu = reference_fmu("Feedthrough")
    out = tmp_path / "r.csv"
    run_cosim("run", fmu, "--step", 0.1, "--stop-time", 0.3, "-o", out,
              "--start-value", "Float64_continuous_input=2.5",
              "--start-value", "Int32_input=-4",
              "--start-value", "Boolean_input=true",
              "--start-value", "String_input=a, \"quoted\" text",
              "--start-value", "Enumeration_input=Option 2")
    ours = read_cosim_csv(out)
    assert ours["Float64_continuous_output"][-1] == "2.5"
    assert ours["Int32_output"][-1] == "-4"
    assert ours["Boolean_output"][-1] == "1"
    assert ours["String_output"][-1] == 'a, "quoted" text'
    assert ours["Enumeration_output"][-1] == "2"
    # Non-parameter start values (initial="exact"), as fmpy sets them: the ball starts higher.
    ball = reference_fmu("BouncingBall")
    run_cosim("run", ball, "--step", 0.01, "--stop-time", 0.5, "-o", out,
              "--start-value", "h=2", "--start-value", "e=0.5")
    expected = simulate_fmu(str(ball), fmi_type="CoSimulation", stop_time=0.5,
                            output_interval=0.01, start_values={"h": 2.0, "e": 0.5})
    assert_equal_to_fmpy(out, expected, read_model_description(str(ball)))


def test_start_values_and_errors_name_the_variable(tmp_path, cosim_bin):
    fmu = reference_fmu("Feedthrough")
    cases = {
        ("--start-value", "Int32_input=1.5"): "'1.5' is not an Integer",
        ("--start-value", "Enumeration_input=Option 9"): "1 (Option 1), 2 (Option 2)",
        ("--start-value", "Float64_continuous_output=1"): "Float64_continuous_output",
        ("--start-value", "nothing=1"): "has no variable 'nothing'",
        ("--record", "nothing"): "has no variable 'nothing'",
    }
    for args, message in cases.items():
        r = run_cosim("run", fmu, "--step", 0.1, "--stop-time", 0.2, *args, check=False)
        assert r.returncode != 0 and message in r.stderr, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_an_ssp_takes_start_values_by_component_and_variable(tmp_path, cosim_bin):
    ball = reference_fmu("BouncingBall")
    ssd = write_system(tmp_path / "sys", [Component("ball", "resources/b.fmu", [])], [],
                       {"resources/b.fmu": ball}, stop_time=0.5)
    out = tmp_path / "r.csv"
    run_cosim("run", ssd, "--step", 0.01, "-o", out, "--start-value", "ball.h=2",
              "--param", "ball.e=0.5")
    expected = simulate_fmu(str(ball), fmi_type="CoSimulation", stop_time=0.5,
                            output_interval=0.01, start_values={"h": 2.0, "e": 0.5})
    r = read_csv(str(out))
    assert np.array_equal(r["ball.h"], expected["h"]) and np.array_equal(r["ball.v"], expected["v"])


def test_inspect_check_record_and_plot_take_a_single_fmu(tmp_path, cosim_bin):
    fmu = reference_fmu("VanDerPol")
    assert "x0" in run_cosim("inspect", fmu).stdout
    assert run_cosim("check", fmu).stdout.strip().splitlines()[-1].startswith("ok: 1 component")
    out, png = tmp_path / "r.csv", tmp_path / "r.png"
    run_cosim("run", fmu, "--stop-time", 1, "--record", "x1", "-o", out, "--plot", png)
    assert out.read_text().splitlines()[0] == '"time","x1"'
    assert png.read_bytes()[:4] == b"\x89PNG"


def without_co_simulation(fmu, target):
    """A copy of an FMU whose modelDescription has no <CoSimulation> (Model Exchange only)."""
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(target, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                begin, end = text.index("<CoSimulation"), text.index("</CoSimulation>")
                data = (text[:begin] + text[end + len("</CoSimulation>"):]).encode()
            dst.writestr(item, data)
    return target


def test_what_is_not_a_system_or_fmu_is_refused_in_one_line(tmp_path, cosim_bin):
    accepted = "cosim accepts FMI 2.0 Co-Simulation FMUs"
    fmi3 = reference_fmu("BouncingBall", "fmi3")
    me_only = without_co_simulation(reference_fmu("BouncingBall"), tmp_path / "ME.fmu")
    text = tmp_path / "notes.fmu"
    text.write_text("just some notes\n")
    other_zip = tmp_path / "data.ssp"
    with zipfile.ZipFile(other_zip, "w") as z:
        z.writestr("readme.txt", "x")
    xml = tmp_path / "x.ssd"
    xml.write_text("<?xml version='1.0'?><html/>")
    description = tmp_path / "modelDescription.xml"
    with zipfile.ZipFile(reference_fmu("Dahlquist")) as z:
        description.write_bytes(z.read("modelDescription.xml"))
    binary = tmp_path / "blob.bin"
    binary.write_bytes(bytes(range(256)))
    cases = {
        fmi3: "an FMI 3.0 FMU",
        me_only: "an FMI 2.0 Model Exchange FMU without Co-Simulation",
        text: "a text file that is not XML",
        other_zip: "a zip archive with neither modelDescription.xml",
        xml: "an XML file whose root is <html>",
        description: "a modelDescription.xml, not an FMU",
        binary: "neither a zip archive nor XML text",
    }
    for path, what in cases.items():
        for command in ("run", "check", "inspect"):
            r = run_cosim(command, path, check=False)
            assert r.returncode != 0, (command, path)
            lines = r.stderr.strip().splitlines()
            assert len(lines) == 1 and what in lines[0] and accepted in lines[0], (command, r.stderr)


def test_a_stop_time_off_the_grid_ends_with_a_shorter_step(tmp_path, cosim_bin):
    fmu = reference_fmu("Dahlquist")
    out = tmp_path / "r.csv"
    run_cosim("run", fmu, "--step", 0.3, "--stop-time", 1, "-o", out)
    r = read_csv(str(out))
    assert r["time"][-1] == 1.0 and r["time"][-2] == 3 * 0.3
    expected = simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=1, output_interval=0.3)
    assert np.array_equal(r["time"], expected["time"]) and np.array_equal(r["x"], expected["x"])


def test_check_reads_descriptions_only_and_never_loads_a_binary(tmp_path, cosim_bin):
    fmu = reference_fmu("Dahlquist")
    broken = tmp_path / "Dahlquist.fmu"
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "binaries/linux64/Dahlquist.so":
                data = b"not a shared library"
            dst.writestr(item, data)
    assert run_cosim("check", broken).stdout.strip().splitlines()[-1].startswith("ok: 1 component")
    r = run_cosim("run", broken, "--stop-time", 1, check=False)
    assert r.returncode != 0 and "cannot load Dahlquist.so" in r.stderr, r.stderr
