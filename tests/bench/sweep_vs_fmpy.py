"""Benchmark (not a test): 64 runs of ElbowPlant for 2 s at 1 ms with constant excitations on an
8 x 8 grid of (u_f, u_e), each run's final alpha as the result, on this machine's cores:

- cosim.sweep on a 2-worker LocalCluster (one single-threaded worker process per core);
- fmpy's documented pattern: fmpy.simulate_fmu per point over dask.bag with 2 processes;
- cosim.sweep on a 1-worker LocalCluster, for the scaling from 1 to 2 workers;
- the FMUs' own doStep time: the sum over the 64 runs of ElbowPlant's fmi2DoStep as cosim times
  it around each call (from outside the FMU), divided by the 2 cores.

The clusters are started before the timed sweeps (their start-up, about a second, is printed
apart); each figure is the median of --repeats sweeps, all in this one run. Issue 16's goals:
cosim.sweep at least 8x faster than fmpy's pattern; moonshot, its wall time within 1.3x of the
doStep time per core; scaling from 1 to 2 workers at least 1.8x.

Usage: python tests/bench/sweep_vs_fmpy.py [--repeats N]
"""
import argparse
import logging
import pathlib
import statistics
import time

import cosim
import dask
import numpy as np
from dask import bag
from distributed import Client, LocalCluster

ROOT = pathlib.Path(__file__).resolve().parents[2]
FMU = ROOT / "target" / "fmu" / "ElbowPlant.fmu"
GRID = {"u_f": list(np.linspace(0.05, 0.6, 8)), "u_e": list(np.linspace(0.0, 0.35, 8))}
STOP, STEP = 2.0, 1e-3


def fmpy_point(point):
    from fmpy import simulate_fmu
    r = simulate_fmu(str(FMU), fmi_type="CoSimulation", stop_time=STOP, output_interval=STEP,
                     start_values=point, output=["alpha"])
    return float(r["alpha"][-1])


def fmpy_sweep(points, processes):
    b = bag.from_sequence(points, npartitions=processes)
    with dask.config.set(scheduler="processes", num_workers=processes):
        return b.map(fmpy_point).compute()


def timed(function, repeats):
    walls, result = [], None
    for _ in range(repeats):
        begin = time.perf_counter()
        result = function()
        walls.append(time.perf_counter() - begin)
    return statistics.median(walls), min(walls), result


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    points = [{"u_f": float(a), "u_e": float(b)} for a in GRID["u_f"] for b in GRID["u_e"]]

    # The FMUs' own work: ElbowPlant's fmi2DoStep summed over the 64 runs, timed by cosim.
    do_step = 0.0
    for p in points:
        t = {}
        cosim.run(FMU, STOP, step=STEP, params=p, record=["alpha"], threads=1, timings=t)
        do_step += t["ElbowPlant"]

    results = {}
    for workers in (2, 1):
        begin = time.perf_counter()
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)
        client = Client(cluster)
        startup = time.perf_counter() - begin
        median, best, df = timed(lambda: cosim.sweep(FMU, GRID, STOP, step=STEP, record=["alpha"],
                                                     client=client, progress=False), args.repeats)
        assert (df["status"] == "ok").all(), df["status"].tolist()
        results[workers] = (median, best, startup, df)
        client.close()
        cluster.close()

    fmpy_median, fmpy_best, fmpy_alpha = timed(lambda: fmpy_sweep(points, 2), max(1, args.repeats // 2))
    ours = results[2][3]["alpha"].to_numpy()
    agreement = float(np.max(np.abs(ours - np.array(fmpy_alpha))))

    per_core = do_step / 2
    print(f"64 runs of ElbowPlant, 2 s at 1 ms each, 2 cores; median (best) of the repeats")
    print(f"  FMUs' own doStep time: {do_step * 1e3:.1f} ms in all, {per_core * 1e3:.1f} ms per core")
    for workers in (2, 1):
        median, best, startup, _ = results[workers]
        print(f"  cosim.sweep, {workers}-worker LocalCluster: {median * 1e3:.1f} ms ({best * 1e3:.1f}); "
              f"cluster start-up {startup:.2f} s, not counted")
    print(f"  fmpy simulate_fmu over dask.bag, 2 processes: {fmpy_median * 1e3:.1f} ms ({fmpy_best * 1e3:.1f})")
    print(f"  largest difference of the final alpha, cosim vs fmpy: {agreement:.3g} rad")
    print(f"  fmpy / cosim.sweep = {fmpy_median / results[2][0]:.1f} (goal 8)")
    print(f"  cosim.sweep / (doStep per core) = {results[2][0] / per_core:.2f} (moonshot 1.3)")
    print(f"  scaling 1 -> 2 workers = {results[1][0] / results[2][0]:.2f} (goal 1.8)")


if __name__ == "__main__":
    main()
