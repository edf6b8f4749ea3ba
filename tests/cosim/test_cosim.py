"""cosim against fmpy (a reference loop over FMU2Slave and fmpy.ssp) and libcosim on the same
SSP files, plus its failure handling and its inspect/check/plot commands."""
import re

import numpy as np
import pytest

import libcosim_runner
import reference
from cosim_fixtures import c_fmus, cosim_bin  # noqa: F401 (pytest fixtures)
from cosim_helpers import FMU_DIR, assert_close, read_results, run_cosim
from ssp_builder import Component, pack_ssp, write_system

IO = [("u", "input", "Real", "m"), ("y", "output", "Real", "m")]
OUT = [("y", "output", "Real", "m")]


def chain_system(directory, c_fmus):
    """a -> b -> c -> a (with a linear transformation closing the ring); parameters inline
    and from an .ssv."""
    components = [
        Component("a", "resources/c.fmu", IO, parameters={"k": 2.0}),
        Component("b", "resources/c.fmu", IO, parameter_file=("resources/b.ssv", {"k": -1.0, "x0": 0.5})),
        Component("c", "resources/c.fmu", IO, parameters={"k": 0.75, "d": 0.0}),
    ]
    connections = [("a", "y", "b", "u"), ("b", "y", "c", "u"), ("c", "y", "a", "u", (1.5, 1.0))]
    return write_system(directory, components, connections, {"resources/c.fmu": c_fmus["plain"]},
                        stop_time=2.0)


def open_chain(directory, c_fmus, stop_time=1.0):
    """driver -> b -> c, no parameters: every input that the SSD declares is connected."""
    components = [
        Component("driver", "resources/driver.fmu", OUT),
        Component("b", "resources/c.fmu", IO),
        Component("c", "resources/c.fmu", IO),
    ]
    connections = [("driver", "y", "b", "u"), ("b", "y", "c", "u")]
    fmus = {"resources/driver.fmu": c_fmus["driver"], "resources/c.fmu": c_fmus["plain"]}
    return write_system(directory, components, connections, fmus, stop_time=stop_time)


def test_results_csv_has_fmpy_layout(tmp_path, c_fmus, cosim_bin):
    ssd = chain_system(tmp_path / "sys", c_fmus)
    out = tmp_path / "r.csv"
    run_cosim("run", ssd, "--step", "0.1", "--output", out, "--record", "a.y", "b.y", "c.steps")
    lines = out.read_text().splitlines()
    assert lines[0] == '"time","a.y","b.y","c.steps"'
    assert len(lines) == 1 + 21
    r = read_results(out)
    assert r.dtype.names == ("time", "a.y", "b.y", "c.steps")
    assert r["time"][-1] == pytest.approx(2.0)
    assert list(r["c.steps"][:3]) == [0, 1, 2]


@pytest.mark.parametrize("algorithm", ["jacobi", "gauss-seidel"])
def test_open_chain_equals_fmpy_reference_loop(tmp_path, c_fmus, cosim_bin, algorithm):
    ssd = open_chain(tmp_path / "sys", c_fmus)
    out = tmp_path / "r.csv"
    record = ["driver.y", "b.y", "c.y"]
    run_cosim("run", ssd, "--step", "0.01", "--algorithm", algorithm, "--output", out,
              "--record", *record)
    expected = reference.simulate(ssd, 0.01, algorithm=algorithm, record=record)
    assert_close(read_results(out), expected, record)
    # The two algorithms really differ on a chain (Gauss-Seidel passes values within a step).
    if algorithm == "gauss-seidel":
        jacobi = reference.simulate(ssd, 0.01, algorithm="jacobi", record=record)
        assert abs(jacobi["c.y"][-1] - expected["c.y"][-1]) > 1e-3


def test_ring_with_parameters_and_transformation_equals_fmpy_loop_and_libcosim(tmp_path, c_fmus, cosim_bin):
    ssd = chain_system(tmp_path / "sys", c_fmus)
    out = tmp_path / "r.csv"
    record = ["a.y", "b.y", "c.y"]
    run_cosim("run", ssd, "--step", "0.001", "--output", out, "--record", *record)
    ours = read_results(out)
    expected = reference.simulate(ssd, 0.001, algorithm="jacobi", record=record)
    assert_close(ours, expected, record)
    cosim_lib = libcosim_runner.simulate(ssd.parent, 0.001, 2000, record)
    assert_close(ours[1:], cosim_lib, record)
    assert abs(ours["a.y"][-1]) > 0.1  # the parameters and the offset drive the ring


def test_project_fmu_between_c_fmus_equals_fmpy_and_libcosim(tmp_path, c_fmus, cosim_bin):
    activation = FMU_DIR / "Activation.fmu"
    if not activation.exists():
        pytest.fail(f"{activation} is missing: run `make fmus` first")
    one_io = [("u", "input", "Real", "1"), ("y", "output", "Real", "1")]
    components = [
        Component("source", "resources/driver.fmu", [("y", "output", "Real", "1")],
                  parameters={"k": 0.5}),
        Component("act", "resources/Activation.fmu",
                  [("u", "input", "Real", "1"), ("q", "output", "Real", "1")],
                  parameters={"tau_act": 0.02}),
        Component("sink", "resources/plain.fmu", one_io),
    ]
    connections = [("source", "y", "act", "u"), ("act", "q", "sink", "u")]
    fmus = {"resources/driver.fmu": c_fmus["driver_1"], "resources/Activation.fmu": activation,
            "resources/plain.fmu": c_fmus["plain_1"]}
    ssd = write_system(tmp_path / "sys", components, connections, fmus, stop_time=1.0)
    record = ["source.y", "act.q", "sink.y"]
    for algorithm in ["jacobi", "gauss-seidel"]:
        out = tmp_path / f"{algorithm}.csv"
        run_cosim("run", ssd, "--step", "0.001", "--algorithm", algorithm, "--output", out,
                  "--record", *record)
        ours = read_results(out)
        assert_close(ours, reference.simulate(ssd, 0.001, algorithm=algorithm, record=record), record)
        assert ours["act.q"][-1] > 0.1
        if algorithm == "jacobi":
            assert_close(ours[1:], libcosim_runner.simulate(ssd.parent, 0.001, 1000, record), record)


def built_fmus():
    return sorted(FMU_DIR.glob("*.fmu"))


def test_every_built_project_fmu_runs_alone_like_fmpy(tmp_path, cosim_bin):
    fmus = built_fmus()
    if not fmus:
        pytest.fail(f"no FMUs in {FMU_DIR}: run `make fmus` first")
    from fmpy import read_model_description
    for fmu in fmus:
        md = read_model_description(str(fmu), validate=False)
        outputs = [v.name for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        stop = float(md.defaultExperiment.stopTime) if md.defaultExperiment and md.defaultExperiment.stopTime else 0.1
        step = float(md.defaultExperiment.stepSize) if md.defaultExperiment and md.defaultExperiment.stepSize else 1e-3
        name = md.coSimulation.modelIdentifier
        ssd = write_system(tmp_path / name, [Component("m", f"resources/{fmu.name}", [])], [],
                           {f"resources/{fmu.name}": fmu}, stop_time=stop)
        record = [f"m.{o}" for o in outputs]
        out = tmp_path / f"{name}.csv"
        run_cosim("run", ssd, "--step", step, "--output", out, "--record", *record)
        assert_close(read_results(out), reference.simulate(ssd, step, record=record), record)


def test_same_ssp_runs_unchanged_in_cosim_fmpy_and_libcosim(tmp_path, c_fmus, cosim_bin):
    ssd = open_chain(tmp_path / "sys", c_fmus)
    ssp = pack_ssp(ssd.parent, tmp_path / "chain.ssp")
    out = tmp_path / "r.csv"
    record = ["driver.y", "b.y", "c.y"]
    run_cosim("run", ssp, "--step", "0.01", "--output", out, "--record", *record)
    ours = read_results(out)
    assert_close(ours[1:], libcosim_runner.simulate(ssp, 0.01, 100, record), record)

    from fmpy.ssp.simulation import simulate_ssp
    theirs = simulate_ssp(str(ssp), stop_time=1.0, step_size=0.01)
    # fmpy's loop labels the values after the step from t with t, and starts every input at 0
    # (the initial outputs here are 0): its row i is cosim's row i + 1.
    n = min(len(theirs), len(ours) - 1)
    assert n >= 99
    for path in record:
        np.testing.assert_allclose(theirs[path][:n], ours[path][1:n + 1], rtol=1e-9, atol=1e-12)


def test_units_are_converted_across_a_connection(tmp_path, c_fmus, cosim_bin):
    def final(sink_fmu, unit):
        components = [Component("driver", "resources/driver.fmu", OUT),
                      Component("sink", "resources/sink.fmu", [("u", "input", "Real", unit), OUT[0]])]
        ssd = write_system(tmp_path / unit, components, [("driver", "y", "sink", "u")],
                           {"resources/driver.fmu": c_fmus["driver"], "resources/sink.fmu": sink_fmu})
        out = tmp_path / f"{unit}.csv"
        run_cosim("run", ssd, "--step", "0.01", "--output", out, "--record", "sink.y", "sink.u")
        return read_results(out)
    metres, millimetres = final(c_fmus["plain"], "m"), final(c_fmus["sink_mm"], "mm")
    np.testing.assert_allclose(millimetres["sink.y"], 1000.0 * metres["sink.y"], rtol=1e-12)
    np.testing.assert_allclose(millimetres["sink.u"], 1000.0 * metres["sink.u"], rtol=1e-12)
    assert metres["sink.y"][-1] > 0.1


def test_incompatible_units_are_refused_with_one_line(tmp_path, c_fmus, cosim_bin):
    components = [Component("driver", "resources/driver.fmu", OUT),
                  Component("sink", "resources/sink.fmu", [("u", "input", "Real", "s"), OUT[0]])]
    ssd = write_system(tmp_path / "s", components, [("driver", "y", "sink", "u")],
                       {"resources/driver.fmu": c_fmus["driver"], "resources/sink.fmu": c_fmus["sink_s"]})
    for command in (["check", ssd], ["run", ssd, "--step", "0.1", "--output", tmp_path / "x.csv"]):
        r = run_cosim(*command, check=False)
        assert r.returncode != 0
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1, r.stderr
        assert "SystemStructure.ssd" in lines[0] and "driver.y -> sink.u" in lines[0]
        assert "'m' and 's' have different dimensions" in lines[0]
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize("status, name", [(2, "fmi2Discard"), (3, "fmi2Error"), (4, "fmi2Fatal")])
def test_fmu_failing_mid_run_stops_with_one_message_and_keeps_completed_steps(tmp_path, c_fmus, cosim_bin, status, name):
    components = [
        Component("driver", "resources/driver.fmu", OUT),
        Component("b", "resources/c.fmu", IO, parameters={"fail_time": 0.5, "fail_status": status}),
        Component("c", "resources/c.fmu", IO),
    ]
    ssd = write_system(tmp_path / "sys", components, [("driver", "y", "b", "u"), ("b", "y", "c", "u")],
                       {"resources/driver.fmu": c_fmus["driver"], "resources/c.fmu": c_fmus["plain"]})
    out = tmp_path / "r.csv"
    record = ["driver.y", "b.y", "c.y"]
    r = run_cosim("run", ssd, "--step", "0.1", "--stop-time", "1", "--output", out, "--record",
                  *record, check=False)
    assert r.returncode != 0
    lines = [line for line in r.stderr.strip().splitlines() if line]
    assert len(lines) == 1, r.stderr
    assert "component 'b'" in lines[0] and "t=0.5" in lines[0] and name in lines[0]
    assert "failing on purpose in the step from t=0.5" in lines[0]  # what the FMU logged
    ours = read_results(out)
    assert list(np.round(ours["time"], 9)) == [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]
    expected = reference.simulate(ssd, 0.1, stop_time=0.5, record=record)
    assert_close(ours, expected, record)


def write_bad(tmp_path, c_fmus, connections, components=None):
    components = components or [Component("a", "resources/c.fmu", IO), Component("b", "resources/c.fmu", IO)]
    return write_system(tmp_path, components, connections, {"resources/c.fmu": c_fmus["plain"]})


def assert_one_line_error(result, *fragments):
    assert result.returncode != 0
    assert "panicked" not in result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("cosim: error: ")
    for f in fragments:
        assert f in lines[0], (f, lines[0])


def test_malformed_or_inconsistent_systems_fail_with_one_clear_line(tmp_path, c_fmus, cosim_bin):
    out = tmp_path / "never.csv"
    # Malformed XML.
    ssd = write_bad(tmp_path / "xml", c_fmus, [("a", "y", "b", "u")])
    ssd.write_text(ssd.read_text().replace("</ssd:Elements>", ""))
    assert_one_line_error(run_cosim("run", ssd, "--step", "0.1", "-o", out, check=False),
                          str(ssd), "malformed XML")
    # Missing FMU.
    ssd = write_bad(tmp_path / "missing", c_fmus, [("a", "y", "b", "u")])
    ssd.write_text(ssd.read_text().replace('source="resources/c.fmu"', 'source="resources/nothere.fmu"', 1))
    assert_one_line_error(run_cosim("run", ssd, "--step", "0.1", "-o", out, check=False),
                          str(ssd), "component 'a'", "resources/nothere.fmu", "not found")
    # Unknown connector.
    ssd = write_bad(tmp_path / "connector", c_fmus, [("a", "yy", "b", "u")])
    assert_one_line_error(run_cosim("check", ssd, check=False),
                          str(ssd), "a.yy -> b.u", "has no variable 'yy'")
    # Type mismatch: Real output into an Integer input.
    ssd = write_bad(tmp_path / "type", c_fmus, [("a", "y", "b", "n_in")])
    assert_one_line_error(run_cosim("run", ssd, "--step", "0.1", "-o", out, check=False),
                          str(ssd), "a.y -> b.n_in", "type mismatch", "Real", "Integer")
    # Causality: an input as the start of a connection.
    ssd = write_bad(tmp_path / "causality", c_fmus, [("a", "u", "b", "u")])
    assert_one_line_error(run_cosim("check", ssd, check=False), "causality input, expected output")
    # Unknown component in a connection.
    ssd = write_bad(tmp_path / "element", c_fmus, [("a", "y", "zz", "u")])
    assert_one_line_error(run_cosim("check", ssd, check=False), str(ssd), "element 'zz'")
    # Bad CLI values.
    ssd = write_bad(tmp_path / "ok", c_fmus, [("a", "y", "b", "u")])
    assert_one_line_error(run_cosim("run", ssd, "--step", "0.1", "--record", "a.nope", "-o", out, check=False),
                          "--record", "no variable 'nope'")
    assert_one_line_error(run_cosim("run", ssd, "--step", "0.1", "--param", "a.k=abc", "-o", out, check=False),
                          "--param a.k=abc", "not a Real number")
    assert_one_line_error(run_cosim("run", ssd, "--step", "0.1", "--param", "a.y=1", "-o", out, check=False),
                          "causality output")
    # A stop time off the step grid: these FMUs handle a variable step, so the last one is shorter.
    off_grid = tmp_path / "off_grid.csv"
    run_cosim("run", ssd, "--step", "0.3", "-o", off_grid)
    assert [float(line.split(",")[0]) for line in off_grid.read_text().splitlines()[-2:]] == [3 * 0.3, 1.0]
    assert_one_line_error(run_cosim("run", tmp_path / "nothing.ssp", "--step", "0.1", check=False),
                          "nothing.ssp", "not found")
    assert not out.exists()


def test_param_override_equals_binding(tmp_path, c_fmus, cosim_bin):
    bound = write_bad(tmp_path / "bound", c_fmus, [("a", "y", "b", "u")],
                      [Component("a", "resources/c.fmu", IO, parameters={"k": 3.0, "x0": 0.25}),
                       Component("b", "resources/c.fmu", IO)])
    plain = write_bad(tmp_path / "plain", c_fmus, [("a", "y", "b", "u")])
    run_cosim("run", bound, "--step", "0.1", "-o", tmp_path / "bound.csv")
    run_cosim("run", plain, "--step", "0.1", "-o", tmp_path / "plain.csv",
              "--param", "a.k=3", "--param", "a.x0=0.25")
    a, b = read_results(tmp_path / "bound.csv"), read_results(tmp_path / "plain.csv")
    assert_close(a, b, ["a.y", "b.y"], rtol=0, atol=0)
    assert a["b.y"][-1] != 0.0


def test_parallel_jacobi_equals_sequential(tmp_path, c_fmus, cosim_bin):
    ssd = chain_system(tmp_path / "sys", c_fmus)
    run_cosim("run", ssd, "--step", "0.001", "--threads", "1", "-o", tmp_path / "seq.csv")
    r = run_cosim("run", ssd, "--step", "0.001", "--threads", "2", "-o", tmp_path / "par.csv")
    assert "2 threads" in r.stdout
    assert (tmp_path / "seq.csv").read_text() == (tmp_path / "par.csv").read_text()


def test_summary_reports_steps_wall_time_and_components(tmp_path, c_fmus, cosim_bin):
    ssd = chain_system(tmp_path / "sys", c_fmus)
    r = run_cosim("run", ssd, "--step", "0.01")
    assert re.search(r"^200 steps of 0.01 s from 0 to 2 s \(jacobi, 1 thread\) in [0-9.]+ s wall", r.stdout, re.M)
    for name in "abc":
        assert re.search(rf"^  {name} +doStep +[0-9.]+ ms", r.stdout, re.M)
    assert "final values at t=2" in r.stdout


def test_inspect_shows_fmu_variables_and_system_structure(tmp_path, c_fmus, cosim_bin):
    r = run_cosim("inspect", c_fmus["plain"])
    assert re.search(r"^  u +input +Real +m +0 0.0$", r.stdout, re.M), r.stdout
    assert re.search(r"^  k +parameter +Real +1/s +2 1$", r.stdout, re.M)
    assert re.search(r"^  positive +output +Boolean", r.stdout, re.M)
    ssd = chain_system(tmp_path / "sys", c_fmus)
    r = run_cosim("inspect", pack_ssp(ssd.parent, tmp_path / "chain.ssp"))
    assert "c.y -> a.u  (x 1.5 + 1)" in r.stdout
    assert "b.k = -1" in r.stdout and "resources/b.ssv" in r.stdout
    assert re.search(r"^  a +resources/c.fmu$", r.stdout, re.M)


def test_check_reports_algebraic_loops_and_conversions(tmp_path, c_fmus, cosim_bin):
    components = [Component("p", "resources/f.fmu", IO), Component("q", "resources/f.fmu", IO)]
    ssd = write_system(tmp_path / "loop", components, [("p", "y", "q", "u"), ("q", "y", "p", "u")],
                       {"resources/f.fmu": c_fmus["feedthrough"]})
    r = run_cosim("check", ssd)
    assert "algebraic loop" in r.stdout and "p.y -> q.u -> q.y -> p.u -> p.y" in r.stdout
    # Without direct feedthrough the same ring is no algebraic loop.
    ssd = chain_system(tmp_path / "ring", c_fmus)
    r = run_cosim("check", ssd)
    assert "algebraic loop" not in r.stdout
    assert "c.y -> a.u converts: target = 1.5 * source + 1" in r.stdout
    assert r.stdout.strip().splitlines()[-1].startswith("ok: 3 components, 3 connections")


def test_plot_writes_a_png(tmp_path, c_fmus, cosim_bin):
    ssd = chain_system(tmp_path / "sys", c_fmus)
    png = tmp_path / "plot.png"
    run_cosim("run", ssd, "--step", "0.01", "--plot", png, "--record", "a.y", "b.y", "c.y")
    data = png.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_every_subcommand_has_help(cosim_bin):
    for sub in ["run", "inspect", "check"]:
        r = run_cosim(sub, "--help")
        assert "Usage: cosim " + sub in r.stdout
    r = run_cosim("run", "--help")
    for option in ["--stop-time", "--step", "--algorithm", "--output", "--plot", "--record", "--param"]:
        assert option in r.stdout
