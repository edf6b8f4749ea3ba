"""The `cosim` Python package: `cosim.run` in-process against `cosim run`'s CSV, and `cosim.sweep`
on a 2-worker LocalCluster, an Executor and the command line's `cosim sweep`, with failing
points and a worker killed mid-sweep."""
import concurrent.futures
import os

import cosim  # installed by `make test` (make python-package)
import distributed
import numpy as np
import pandas as pd
import pytest

from cosim_fixtures import c_fmus, cosim_bin  # noqa: F401 (pytest fixtures)
from cosim_helpers import FMU_DIR, ROOT, read_results, run_cosim
from ssp_builder import Component, write_system


ELBOW = FMU_DIR / "ElbowPlant.fmu"
GRID = {"u_f": [0.1, 0.25, 0.4, 0.55], "u_e": [0.0, 0.05, 0.2]}


def elbow():
    if not ELBOW.exists():
        pytest.fail(f"{ELBOW} is missing: run `make fmus` first")
    return ELBOW


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       dashboard_address=":0")
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def test_run_equals_the_command_lines_csv(tmp_path, cosim_bin):
    out = tmp_path / "r.csv"
    run_cosim("run", elbow(), "--stop-time", 0.5, "--step", 1e-3, "--start-value", "u_f=0.3",
              "-o", out)
    expected = read_results(out)
    ours = cosim.run(elbow(), 0.5, step=1e-3, params={"u_f": 0.3})
    assert list(ours) == list(expected.dtype.names)
    for name in expected.dtype.names:
        assert np.array_equal(ours[name].astype(float), expected[name]), name
    # A system, its variables named Component.variable.
    ssd = ROOT / "examples" / "elbow" / "tracking_piecewise_linear.ssd"
    out = tmp_path / "s.csv"
    run_cosim("run", ssd, "--algorithm", "gauss-seidel", "--step", 1e-3, "-o", out,
              "--record", "plant.alpha", "controller.u_f", "--param", "plant.m=1.7")
    expected = read_results(out)
    ours = cosim.run(ssd, algorithm="gauss-seidel", step=1e-3, params={"plant.m": 1.7},
                     record=["plant.alpha", "controller.u_f"])
    for name in expected.dtype.names:
        assert np.array_equal(ours[name], expected[name]), name


def test_run_returns_every_type_and_raises_with_the_component_variable_and_time(tmp_path, c_fmus):
    r = cosim.run(elbow(), 0.01, step=1e-3, params={"integrator": 0, "alpha_start": 1.0})
    assert r["alpha"].dtype == np.float64 and len(r["time"]) == 11
    # Every column is its own writable array: changing one leaves the others as they were.
    omega = r["omega"].copy()
    r["alpha"][:] = -1.0
    assert r["time"].flags.writeable and np.array_equal(r["omega"], omega)
    assert r["time"][-1] == pytest.approx(0.01)
    with pytest.raises(cosim.CosimError, match="'u_f' = 2 is outside its range"):
        cosim.run(elbow(), 0.01, step=1e-3, params={"u_f": 2.0})
    with pytest.raises(cosim.CosimError, match="has no variable 'nope'"):
        cosim.run(elbow(), 0.01, step=1e-3, record=["nope"])
    ssd = failing_system(tmp_path, c_fmus)
    with pytest.raises(cosim.CosimError, match=r"component 'b'.*t=0\.5.*fmi2DoStep"):
        cosim.run(ssd, 1.0, step=0.1, params={"b.fail_time": 0.5})


def failing_system(tmp_path, c_fmus):
    io = [("u", "input", "Real", "m"), ("y", "output", "Real", "m")]
    components = [Component("driver", "resources/driver.fmu", [("y", "output", "Real", "m")]),
                  Component("b", "resources/c.fmu", io)]
    return write_system(tmp_path / "sys", components, [("driver", "y", "b", "u")],
                        {"resources/driver.fmu": c_fmus["driver"],
                         "resources/c.fmu": c_fmus["plain"]}, stop_time=1.0)


def serial(system, points, stop_time, **kwargs):
    rows = []
    for p in points:
        r = cosim.run(system, stop_time, params=p, threads=1, **kwargs)
        rows.append({name: values[-1] for name, values in r.items() if name != "time"})
    return rows


def test_a_two_worker_sweep_equals_the_points_run_serially(client):
    df = cosim.sweep(elbow(), GRID, 0.5, step=1e-3, record=["alpha", "F_f"], client=client,
                     progress=False)
    assert list(df.columns) == ["u_f", "u_e", "alpha", "F_f", "status", "wall_time"]
    assert len(df) == 12 and (df["status"] == "ok").all()
    points = df[["u_f", "u_e"]].to_dict(orient="records")
    assert points[1] == {"u_f": 0.1, "u_e": 0.05}  # the grid's order, u_e fastest
    for row, expected in zip(df.to_dict(orient="records"), serial(elbow(), points, 0.5,
                                                                  step=1e-3, record=["alpha", "F_f"])):
        assert row["alpha"] == expected["alpha"] and row["F_f"] == expected["F_f"]
    assert len(set(df["alpha"])) == 12
    # The same points as a list of dicts and as a DataFrame give the same rows.
    again = cosim.sweep(elbow(), pd.DataFrame(points), 0.5, step=1e-3, record=["alpha", "F_f"],
                        client=client, batch_size=5, progress=False)
    assert again.drop(columns="wall_time").equals(df.drop(columns="wall_time"))


def test_the_points_are_dealt_over_the_batches_in_turn():
    """Batch k of n takes points k, k + n, k + 2n, ..., every point once: a grid whose cost grows
    along it gives each task a like share; never more batches than points."""
    from cosim import _sweep
    indexed = list(enumerate("abcdefghij"))
    batches = _sweep._interleaved(indexed, 3)
    assert [[i for i, _ in b] for b in batches] == [[0, 3, 6, 9], [1, 4, 7], [2, 5, 8]]
    assert [len(b) for b in _sweep._interleaved(indexed, 1)] == [10]
    assert [len(b) for b in _sweep._interleaved(indexed, 40)] == [1] * 10
    assert _sweep._interleaved([], 3) == []


def test_a_sweep_refuses_a_batch_size_below_one():
    for bad in (0, -2, 1.5, True):
        with pytest.raises(ValueError, match="batch_size"):
            cosim.sweep(elbow(), {"u_f": [0.1]}, 0.01, step=1e-3, batch_size=bad, progress=False)


def test_by_default_there_is_one_task_per_worker():
    """Six points on four workers are four tasks (not three of two); batch_size 4 makes two, and
    a numpy integer is a whole number."""
    class Counting(concurrent.futures.ThreadPoolExecutor):
        submitted = 0

        def submit(self, *args, **kwargs):
            Counting.submitted += 1
            return super().submit(*args, **kwargs)

    grid = {"u_f": [0.1, 0.15, 0.2, 0.25, 0.3, 0.35]}
    for batch_size, tasks in ((None, 4), (np.int64(4), 2)):
        Counting.submitted = 0
        with Counting(4) as pool:
            rows = cosim.sweep(elbow(), grid, 0.01, step=1e-3, record=["alpha"], client=pool,
                               batch_size=batch_size, progress=False)
        assert Counting.submitted == tasks and list(rows["status"]) == ["ok"] * 6


def test_rows_survive_a_gather_that_fails(client, monkeypatch):
    """Where fetching the finished tasks together raises, each is fetched alone: the same rows."""
    grid = {"u_f": [0.1, 0.2, 0.3, 0.4]}
    expected = cosim.sweep(elbow(), grid, 0.05, step=1e-3, record=["alpha"], client=client,
                           progress=False)

    calls = []

    def broken_gather(*args, **kwargs):
        calls.append(args)
        raise OSError("the fetch broke")
    monkeypatch.setattr(client, "gather", broken_gather)
    rows = cosim.sweep(elbow(), grid, 0.05, step=1e-3, record=["alpha"], client=client,
                       progress=False)
    assert calls, "the finished tasks were fetched together"
    assert list(rows["status"]) == ["ok"] * 4
    assert list(rows["alpha"]) == list(expected["alpha"])


def test_a_repeated_sweep_broadcasts_the_system_once_per_client(client, monkeypatch):
    """A sweep repeated on one client sends the FMU's bytes to the workers at most once; after
    the cluster lost them (a restart) the next sweep sends them again; the rows stay the same."""
    scatters = []
    scatter = client.scatter
    monkeypatch.setattr(client, "scatter",
                        lambda *args, **kwargs: scatters.append(1) or scatter(*args, **kwargs))

    def sweep():
        return cosim.sweep(elbow(), GRID, 0.2, step=1e-3, record=["alpha"], client=client,
                           progress=False)
    first = sweep()
    second = sweep()
    assert len(scatters) <= 1
    client.restart()
    before = len(scatters)
    third = sweep()
    assert len(scatters) == before + 1
    for rows in (second, third):
        assert (rows["status"] == "ok").all()
        assert np.array_equal(rows["alpha"].to_numpy(), first["alpha"].to_numpy())


def test_a_packed_system_is_kept_until_one_of_its_files_changes(tmp_path):
    """The client packs and hashes a system once while its files' bytes stay the same: a
    repeated sweep reuses the package, a rewritten FMU (or a file an .ssd names) is packed
    again."""
    from cosim import _sweep

    fmu = tmp_path / "Plant.fmu"
    fmu.write_bytes(elbow().read_bytes())
    first = _sweep._package(fmu, None, True)[0]
    assert _sweep._package(fmu, None, True)[0] is first
    fmu.write_bytes(elbow().read_bytes() + b"\0")
    changed = _sweep._package(fmu, None, True)[0]
    assert changed[3] != first[3] and changed[2] == fmu.read_bytes()
    # A rewrite of the same size at once (within one tick of the file system's clock) too.
    fmu.write_bytes(elbow().read_bytes() + b"\1")
    assert _sweep._package(fmu, None, True)[0][2] == fmu.read_bytes()
    ssd = write_system(tmp_path / "system", [Component("plant", "Plant.fmu", [])], [],
                       {"Plant.fmu": fmu})
    packed = _sweep._package(ssd, None, True)[0]
    assert _sweep._package(ssd, None, True)[0] is packed
    (ssd.parent / "Plant.fmu").write_bytes(elbow().read_bytes())
    assert _sweep._package(ssd, None, True)[0][3] != packed[3]


def test_a_task_that_raises_gives_its_points_rows_with_the_error(monkeypatch):
    """A task that fails as a whole (not one of its points) gives each of its points a row whose
    status is the error, on a Dask client and on an executor; the sweep is not lost."""
    from cosim import _sweep

    def broken(*args, **kwargs):
        raise RuntimeError("the task broke")
    monkeypatch.setattr(_sweep, "run_batch", broken)
    grid = {"u_f": [0.1, 0.2, 0.3]}
    with distributed.Client(processes=False, n_workers=1, threads_per_worker=1,
                            dashboard_address=":0") as dask_client:
        on_dask = cosim.sweep(elbow(), grid, 0.01, step=1e-3, record=["alpha"],
                              client=dask_client, progress=False)
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        on_pool = cosim.sweep(elbow(), grid, 0.01, step=1e-3, record=["alpha"], client=pool,
                              progress=False)
    for rows in (on_dask, on_pool):
        assert list(rows["u_f"]) == grid["u_f"]
        assert list(rows["status"]) == ["RuntimeError: the task broke"] * 3


def test_a_failing_point_is_a_row_with_its_error_and_the_others_complete(tmp_path, c_fmus, client):
    ssd = failing_system(tmp_path, c_fmus)
    grid = [{"b.fail_time": 10.0}, {"b.fail_time": 0.5}, {"b.fail_time": 20.0}, {"b.k": "abc"}]
    df = cosim.sweep(ssd, grid, 1.0, step=0.1, record=["b.y"], client=client, progress=False)
    assert list(df["status"][[0, 2]]) == ["ok", "ok"]
    assert "component 'b'" in df["status"][1] and "t=0.5" in df["status"][1]
    assert "not a Real number" in df["status"][3]
    assert df["b.y"][0] == df["b.y"][2] != 0 and np.isnan(df["b.y"][1])


def test_a_killed_worker_still_gives_every_row(tmp_path, client):
    marker = str(tmp_path / "killed-once")

    def kill_the_first_worker(result):
        if not os.path.exists(marker):
            open(marker, "w").close()
            os._exit(1)  # the worker process dies mid-task; its nanny restarts it
        return {"alpha_min": float(np.min(result["alpha"]))}

    df = cosim.sweep(elbow(), GRID, 0.2, step=1e-3, record=["alpha"], client=client,
                     metrics=kill_the_first_worker, batch_size=3, progress=False)
    assert os.path.exists(marker)
    assert len(df) == 12 and (df["status"] == "ok").all(), df["status"].tolist()
    assert (df["alpha_min"] <= df["alpha"]).all()


def test_an_executor_and_the_command_line_give_the_same_rows(tmp_path, cosim_bin):
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        df = cosim.sweep(elbow(), GRID, 0.3, step=1e-3, record=["alpha"], client=pool,
                         metrics=lambda r: {"alpha_max": float(np.max(r["alpha"]))},
                         progress=False)
    assert (df["status"] == "ok").all() and (df["alpha_max"] >= df["alpha"]).all()
    grid = tmp_path / "grid.csv"
    df[["u_f", "u_e"]].to_csv(grid, index=False)
    out = tmp_path / "rows.csv"
    run_cosim("sweep", elbow(), "--grid", grid, "-o", out, "--stop-time", 0.3, "--step", 1e-3,
              "--record", "alpha")
    cli = pd.read_csv(out)
    assert list(cli.columns) == ["u_f", "u_e", "alpha", "status", "wall_time"]
    assert cli.drop(columns="wall_time").equals(df.drop(columns=["wall_time", "alpha_max"]))


def test_without_a_client_a_local_cluster_runs_an_uploaded_ssd(tmp_path):
    ssd = ROOT / "examples" / "elbow" / "tracking_piecewise_linear.ssd"
    grid = {"controller.c0": [3e5, 5e5]}
    df = cosim.sweep(ssd, grid, 0.5, step=1e-3, algorithm="gauss-seidel",
                     record=["plant.alpha"], progress=False)
    assert (df["status"] == "ok").all(), df["status"].tolist()
    assert df["plant.alpha"].tolist() == [row["plant.alpha"] for row in serial(
        ssd, [{"controller.c0": v} for v in grid["controller.c0"]], 0.5, step=1e-3,
        algorithm="gauss-seidel", record=["plant.alpha"])]
