"""cosim: FMI 2.0 Co-Simulation FMUs and SSP 1.0 systems run in-process by the project's Rust
master, and parameter sweeps on Dask.

    import cosim
    r = cosim.run("ElbowPlant.fmu", 2.0, step=1e-3, params={"u_f": 0.3})
    r["time"], r["alpha"]                      # numpy arrays

    df = cosim.sweep("ElbowPlant.fmu", {"u_f": [0.1, 0.2], "u_e": [0.0, 0.1]}, 2.0, step=1e-3,
                     record=["alpha"])          # a pandas DataFrame, one row per point
"""
import numbers

import numpy as np

from ._native import CosimError, __version__, clear_cache
from ._native import run as _run

__all__ = ["run", "sweep", "CosimError", "clear_cache", "__version__"]

_DTYPES = {"Real": np.float64, "Integer": np.int32, "Boolean": np.bool_}


def _text(name, value):
    """A parameter value as cosim parses it (floats exactly, through repr)."""
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return repr(float(value))
    if isinstance(value, str):
        return value
    raise TypeError(f"params[{name!r}] = {value!r}: expected a number, a bool or a str")


def run(system, stop_time=None, step=None, algorithm="jacobi", params=None, record=None,
        start_time=None, input_file=None, threads=0, timings=None):
    """Runs a system in this process and returns its results.

    system      an .ssp archive, an .ssd file next to its FMUs, or a single .fmu
    stop_time   end time in s [default: the SSD's or the FMUs' DefaultExperiment]
    step        communication step in s [default: the FMUs' DefaultExperiment stepSize]
    algorithm   "jacobi" or "gauss-seidel"
    params      {name: value} set before initialization: parameters, inputs (start values) and
                variables whose start is exact or approx; names as `Component.variable` for a
                system, the variable's own name for a single FMU
    record      names to record [default: every output]
    start_time  start time in s [default: the DefaultExperiment's, else 0]
    input_file  a CSV of time-varying inputs in fmpy's layout (see the README)
    threads     Jacobi threads: 0 decides from the measured step costs, 1 is sequential
    timings     a dict to fill with seconds: each component's fmi2DoStep (timed around the
                call, from outside the FMU), "loop" (the step loop), "wall" (the whole run)

    Returns a dict of numpy arrays: "time" and one per recorded variable (float64 for Real,
    int32 for Integer and Enumeration, bool for Boolean, object (str) for String). The Real
    columns are writable rows of one block, so one kept column keeps the block's memory (copy
    it to keep it alone). Errors raise CosimError with the component, variable and time in the
    message.
    """
    params = [(name, _text(name, value)) for name, value in (params or {}).items()]
    columns, raw, _notes, spent = _run(
        str(system), None if stop_time is None else float(stop_time),
        None if step is None else float(step), algorithm,
        None if start_time is None else float(start_time), params,
        [str(r) for r in (record or [])], None if input_file is None else str(input_file),
        int(threads))
    if timings is not None:
        timings.update(spent)
    # The numeric columns arrive as one writable block (a bytearray): each Real column is a row.
    numeric = sum(1 for _, kind, _ in columns if kind != "String")
    block = np.frombuffer(raw, dtype=np.float64).reshape(numeric, -1)
    out = {}
    row = 0
    for name, kind, strings in columns:
        if kind == "String":
            out[name] = np.array(strings, dtype=object)
            continue
        values = block[row]
        row += 1
        out[name] = values if kind == "Real" else values.astype(_DTYPES[kind])
    return out


def sweep(system, grid, stop_time=None, **kwargs):
    """Runs `system` once per point of `grid` on Dask; see `cosim._sweep.sweep` for the arguments."""
    from ._sweep import sweep as _sweep
    return _sweep(system, grid, stop_time, **kwargs)
