"""OpenSim 4.6's Computed Muscle Control (CMC) on arm26: the reference for our muscle-level
tracking controller.

Importable from the tests and examples (``sys.path.insert(0, <this folder>)``, then
``import cmc_reference``); OpenSim is imported only inside the functions that run it, so
``desired_motion`` and ``desired_trajectory`` (numpy and scipy alone) work without it.

The functions:

- ``run_cmc(shared_dir=SHARED, cache=None, isolate=False) -> dict``: runs CMC on
  ``<shared>/models/opensim/reference/arm26_cmc_setup.xml`` (with ``arm26_cmc_tasks.xml``: kp 100,
  kv 20 on r_shoulder_elev and r_elbow_flex, no reserve actuators) and returns its results (keys
  below). ``cache``: a .npz path; a cache made from the same input files (their SHA-256 is stored
  in it) is loaded instead of rerunning, otherwise CMC runs and the cache is (re)written.
  ``isolate=True`` runs CMC in a child Python process (this file's CLI) and loads its .npz, so a
  crash of the OpenSim bindings cannot take the caller (a pytest process) down.
- ``desired_motion(shared_dir=SHARED) -> dict``: the IK motion CMC tracks,
  ``arm26_InverseKinematics.mot`` (121 rows, 0..1 s at 1/120 s, in degrees), as ``time`` and
  ``q`` {coordinate: rad}.
- ``desired_splines(shared_dir=SHARED, bc_type="not-a-knot")`` -> {coordinate: CubicSpline} and
  ``desired_trajectory(times, shared_dir=SHARED, bc_type="not-a-knot") -> dict`` with ``time``,
  ``q``, ``qd``, ``qdd`` ({coordinate: array} in rad, rad/s, rad/s^2): smooth reference inputs for
  our own controller.
- ``read_sto(path) -> (labels, data, header)``: an OpenSim .sto/.mot table.

How CMC makes its desired kinematics, and how this module's differ. With
``lowpass_cutoff_frequency`` -1 CMCTool does not filter the .mot; it converts it to radians and
fits a ``GCVSplineSet(5, ...)``: quintic generalized-cross-validation smoothing splines (Woltring's
GCVSPL) whose first and second derivatives give the desired speeds and accelerations. Here the
desired motion is ``scipy.interpolate.CubicSpline`` through the 121 samples (an interpolating
cubic, by default with not-a-knot ends; "natural" sets qdd = 0 at both ends), which needs no
OpenSim. The two agree to far below the tracking errors on the positions (``run_cmc`` returns
``desired_vs_cmc``, the largest |q_desired - (q + pErr)| over CMC's own position-error samples, as
the measure), but qdd of an interpolating cubic is only piecewise linear.

What CMC writes (checked on 4.6, in ``<results_directory>``): ``arm26_states.sto`` (the simulated
states in rad, with full state paths as column labels, ``/jointset/r_shoulder/r_shoulder_elev/value``,
``.../speed``, ``/forceset/BIClong/activation``, ``.../fiber_length``; its header is malformed:
``nRows=0``, ``nColumns=1`` and the label line broken after ``time``), ``arm26_controls.sto`` (the
muscles' excitations), ``arm26_Actuation_force.sto`` (tendon forces, N), ``_power`` and ``_speed``,
``arm26_Kinematics_q.sto`` / ``_u`` / ``_dudt`` (in degrees), ``arm26_pErr.sto`` (position errors
in rad, one row per 0.01 s CMC window) and ``arm26_controls.xml``. All the state tables share one
time column, 546 rows over 0.03..0.99 s: CMC starts 0.03 s after initial_time (it needs the
splines' derivatives there) and stops one window (0.01 s) before final_time.

``run_cmc``'s dict (numpy arrays; {name: array} dicts on CMC's time grid):
``time`` (s); ``q``, ``qd`` {coordinate: rad, rad/s} (CMC's simulated states);
``q_desired``, ``qd_desired``, ``qdd_desired`` (``desired_trajectory`` at ``time``);
``tracking_error`` {coordinate: q - q_desired}; ``forces`` {muscle: N}; ``excitations``
{muscle: CMC's control}; ``activations`` {muscle}; ``fiber_lengths`` {muscle: m};
``position_error_time`` and ``position_error`` {coordinate: rad} (CMC's own ``pErr.sto``);
``max_tracking_error`` {coordinate: max |q - q_desired| over t >= ERROR_FROM (0.2 s), rad},
``max_tracking_error_overall`` (the largest of them); ``desired_vs_cmc`` {coordinate: rad};
``wall_time`` (s, ``CMCTool.run()`` alone); ``total_time`` (s, set-up, run and reading);
``coordinates``, ``muscles`` (name lists); ``cached`` (True when loaded from ``cache``).
A cached result keeps the times of the run that made it. CMC is deterministic: two runs (one
in a child process) gave identical tables.

Measured here (4.6, this machine, ``python tests/opensim/cmc_reference.py``): CMCTool.run() 20 s
on a quiet machine, 27-28 s under load; max |q - q_desired| for t >= 0.2 s 1.007e-3 rad
(r_shoulder_elev, whose desired motion spans only -0.0008..0.0020 rad) and 2.950e-3 rad
(r_elbow_flex, 0..1.57 rad), both near t = 0.70 s; the cubic spline is 3.7e-7 and 1.6e-6 rad from
CMC's own desired motion. TRIlong and BRA stay at or near the 0.02 minimum excitation.

Quiet: OpenSim's log is set to errors only (and left so, as forward_reference does), but CMC
prints the model and its states through OpenSim's ``cout`` logger, which ignores the level, so
the process's stdout and stderr file descriptors are redirected to ``opensim_output.txt`` in the
run's temporary directory around the run (the last lines are quoted if CMC fails). OpenSim's
``opensim.log`` file sink, if it is already open, keeps whatever it gets.

The run happens in a ``tempfile.TemporaryDirectory``: the setup is rewritten there with absolute
paths (model, desired kinematics, task set, resolved against the setup file's folder) and an
absolute ``results_directory``; ``../shared`` is only read. ``CMCTool(<setup file>).run()`` is
how it is run: constructing ``CMCTool()`` and calling ``setModel`` crashed the interpreter
(../shared/NOTES.md).
"""
import argparse
import contextlib
import hashlib
import os
import pathlib
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from forward_reference import _opensim, have_opensim  # noqa: E402,F401  (shared with it)

ROOT = pathlib.Path(__file__).resolve().parents[2]
SHARED = ROOT.parent / "shared"
SETUP = pathlib.Path("models/opensim/reference/arm26_cmc_setup.xml")  # under the shared folder
DESIRED = pathlib.Path("models/opensim/arm26_InverseKinematics.mot")

ERROR_FROM = 0.2  # s: max_tracking_error is taken over t >= this (after CMC's start transient)

# Setup properties that name files, resolved against the setup file's folder.
_FILE_PROPERTIES = ("model_file", "desired_kinematics_file", "task_set_file",
                    "constraints_file", "external_loads_file", "desired_points_file",
                    "rra_controls_file", "force_set_files")


# ---------------------------------------------------------------------------------------------
# .sto / .mot tables


def read_sto(path):
    """An OpenSim .sto or .mot table: (labels, data, header).

    The header runs to the line ``endheader``; its ``key=value`` lines go into ``header`` (str
    values). After it, every line that does not parse as numbers contributes its tokens to the
    labels (so a label line broken over several lines, as CMC's states.sto has it, still gives
    all labels); numeric lines are the rows. ``data`` has one column per label (``time``
    first)."""
    header, labels, rows = {}, [], []
    lines = pathlib.Path(path).read_text().splitlines()
    try:
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == "endheader")
    except StopIteration:
        raise ValueError(f"{path}: no endheader line") from None
    for line in lines[:end]:
        if "=" in line:
            key, value = line.split("=", 1)
            header[key.strip()] = value.strip()
    for line in lines[end + 1:]:
        tokens = line.split()
        if not tokens:
            continue
        try:
            rows.append([float(x) for x in tokens])
        except ValueError:
            if rows:
                raise ValueError(f"{path}: text after the data: {line[:80]!r}") from None
            labels.extend(tokens)
    data = np.array(rows, dtype=float).reshape(len(rows), -1)
    if not labels or data.shape[1] != len(labels):
        raise ValueError(f"{path}: {len(labels)} labels for {data.shape[1]} columns")
    return labels, data, header


def _in_degrees(header):
    return header.get("inDegrees", "no").strip().lower() == "yes"


def _split_label(label):
    """(name, quantity) of a column label: ``/jointset/r_shoulder/r_shoulder_elev/value`` ->
    (r_shoulder_elev, value), ``/forceset/BIClong/activation`` -> (BIClong, activation); a plain
    ``BIClong`` -> (BIClong, None)."""
    if "/" not in label:
        return label, None
    parts = [p for p in label.split("/") if p]
    if len(parts) >= 2:
        return parts[-2], parts[-1]
    return parts[-1], None


# ---------------------------------------------------------------------------------------------
# The desired motion


def desired_motion(shared_dir=SHARED):
    """The IK motion CMC tracks: {time (s), q {coordinate: rad}, coordinates} from
    ``arm26_InverseKinematics.mot`` (in degrees, converted to rad)."""
    labels, data, header = read_sto(pathlib.Path(shared_dir) / DESIRED)
    scale = np.pi / 180 if _in_degrees(header) else 1.0
    coordinates = labels[1:]
    return {"time": data[:, 0].copy(),
            "q": {c: data[:, i + 1] * scale for i, c in enumerate(coordinates)},
            "coordinates": coordinates}


def desired_splines(shared_dir=SHARED, bc_type="not-a-knot"):
    """{coordinate: scipy CubicSpline in rad} through the IK samples (``bc_type`` as scipy's:
    "not-a-knot", the default, or "natural", qdd = 0 at the ends). Derivatives:
    ``spline(t, 1)``, ``spline(t, 2)``. Beyond the samples the end pieces are extrapolated."""
    from scipy.interpolate import CubicSpline

    motion = desired_motion(shared_dir)
    return {c: CubicSpline(motion["time"], q, bc_type=bc_type) for c, q in motion["q"].items()}


def desired_trajectory(times, shared_dir=SHARED, bc_type="not-a-knot", splines=None):
    """The desired motion at ``times`` (s): {time, q, qd, qdd} ({coordinate: array} in rad,
    rad/s, rad/s^2) from ``desired_splines`` (or the given ``splines``)."""
    splines = splines or desired_splines(shared_dir, bc_type)
    t = np.asarray(times, dtype=float)
    return {"time": t,
            "q": {c: s(t) for c, s in splines.items()},
            "qd": {c: s(t, 1) for c, s in splines.items()},
            "qdd": {c: s(t, 2) for c, s in splines.items()}}


# ---------------------------------------------------------------------------------------------
# Running CMC


def _input_files(shared_dir):
    """The setup and every file it names (resolved), for the cache key."""
    setup = (pathlib.Path(shared_dir) / SETUP).resolve()
    files = [setup]
    tool = ET.parse(setup).getroot().find("CMCTool")
    for name in _FILE_PROPERTIES:
        element = tool.find(name)
        if element is not None and element.text and element.text.strip():
            for entry in element.text.split():
                files.append((setup.parent / entry).resolve())
    return setup, files


def _inputs_digest(shared_dir):
    _, files = _input_files(shared_dir)
    digest = hashlib.sha256()
    for path in files:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _write_setup(shared_dir, folder):
    """The setup rewritten into ``folder`` with absolute file paths and results directory."""
    setup, _ = _input_files(shared_dir)
    tree = ET.parse(setup)
    tool = tree.getroot().find("CMCTool")
    for name in _FILE_PROPERTIES:
        element = tool.find(name)
        if element is not None and element.text and element.text.strip():
            element.text = " ".join(str((setup.parent / entry).resolve())
                                    for entry in element.text.split())
    results = tool.find("results_directory")
    if results is None:
        results = ET.SubElement(tool, "results_directory")
    results.text = str(folder / "cmc_out")
    path = folder / "setup.xml"
    tree.write(path, encoding="UTF-8", xml_declaration=True)
    return path, folder / "cmc_out", tool.get("name")


@contextlib.contextmanager
def _redirected_output(path):
    """The process's stdout and stderr file descriptors into ``path`` (C++ writes too)."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with open(path, "wb") as sink:
        os.dup2(sink.fileno(), 1)
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


@contextlib.contextmanager
def _working_directory(path):
    previous = os.getcwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(previous)


def _tail(path, n=30):
    try:
        return "\n".join(pathlib.Path(path).read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return ""


def _run_cmc_here(shared_dir):
    osim = _opensim()
    started = time.perf_counter()
    if osim.Logger.getLevelString() != "Error":
        osim.Logger.setLevelString("error")
    with tempfile.TemporaryDirectory(prefix="cmc_reference_") as tmp:
        folder = pathlib.Path(tmp)
        setup, results, name = _write_setup(shared_dir, folder)
        output = folder / "opensim_output.txt"
        with _working_directory(folder), _redirected_output(output):
            tool = osim.CMCTool(str(setup))
            t0 = time.perf_counter()
            ok = tool.run()
            wall = time.perf_counter() - t0
        if not ok:
            raise RuntimeError(f"CMCTool.run() returned false; OpenSim's output ends:\n"
                               f"{_tail(output)}")
        prefix = results / (name or "arm26")
        try:
            out = _read_results(prefix)
        except (OSError, ValueError) as error:
            raise RuntimeError(f"reading CMC's results failed ({error}); OpenSim's output "
                               f"ends:\n{_tail(output)}") from error
        del tool
    out["wall_time"] = wall
    out["total_time"] = time.perf_counter() - started
    return out


def _read_results(prefix):
    def table(suffix):
        return read_sto(f"{prefix}_{suffix}.sto")

    labels, data, header = table("states")
    t = data[:, 0].copy()
    scale = np.pi / 180 if _in_degrees(header) else 1.0
    q, qd, activations, fiber_lengths = {}, {}, {}, {}
    for i, label in enumerate(labels[1:], start=1):
        owner, quantity = _split_label(label)
        if quantity == "value":
            q[owner] = data[:, i] * scale
        elif quantity == "speed":
            qd[owner] = data[:, i] * scale
        elif quantity == "activation":
            activations[owner] = data[:, i].copy()
        elif quantity == "fiber_length":
            fiber_lengths[owner] = data[:, i].copy()

    def on_grid(suffix):
        names, values, _ = table(suffix)
        columns = {}
        for i, label in enumerate(names[1:], start=1):
            owner, _ = _split_label(label)
            same = values.shape[0] == t.size and np.allclose(values[:, 0], t, rtol=0, atol=1e-9)
            columns[owner] = (values[:, i].copy() if same
                              else np.interp(t, values[:, 0], values[:, i]))
        return columns

    forces = on_grid("Actuation_force")
    excitations = on_grid("controls")
    names, perr, header = table("pErr")
    scale = np.pi / 180 if _in_degrees(header) else 1.0
    position_error = {_split_label(label)[0]: perr[:, i] * scale
                      for i, label in enumerate(names[1:], start=1)}
    return {"time": t, "q": q, "qd": qd, "activations": activations,
            "fiber_lengths": fiber_lengths, "forces": forces, "excitations": excitations,
            "position_error_time": perr[:, 0].copy(), "position_error": position_error,
            "coordinates": list(q), "muscles": list(forces)}


def _add_comparison(out, shared_dir):
    """The desired motion on CMC's grid, the tracking errors and the spline check."""
    splines = desired_splines(shared_dir)
    desired = desired_trajectory(out["time"], splines=splines)
    out["q_desired"] = {c: desired["q"][c] for c in out["coordinates"]}
    out["qd_desired"] = {c: desired["qd"][c] for c in out["coordinates"]}
    out["qdd_desired"] = {c: desired["qdd"][c] for c in out["coordinates"]}
    out["tracking_error"] = {c: out["q"][c] - out["q_desired"][c] for c in out["coordinates"]}
    late = out["time"] >= ERROR_FROM
    out["max_tracking_error"] = {c: float(np.max(np.abs(e[late])))
                                 for c, e in out["tracking_error"].items()}
    out["max_tracking_error_overall"] = max(out["max_tracking_error"].values())
    # CMC's pErr is its spline's q_desired - q at the window starts: q + pErr is CMC's own desired
    # motion there, to compare with ours (pErr is 0 at CMC's first rows, before it starts).
    tp = out["position_error_time"]
    inside = (tp > out["time"][0]) & (tp <= out["time"][-1])
    out["desired_vs_cmc"] = {}
    for c in out["coordinates"]:
        cmc_desired = np.interp(tp[inside], out["time"], out["q"][c]) + out["position_error"][c][inside]
        out["desired_vs_cmc"][c] = float(np.max(np.abs(splines[c](tp[inside]) - cmc_desired)))
    return out


# .npz cache: nested dicts flattened to "group/name" keys.
_GROUPS = ("q", "qd", "q_desired", "qd_desired", "qdd_desired", "tracking_error", "forces",
           "excitations", "activations", "fiber_lengths", "position_error")


def _save(out, path, digest):
    arrays = {"digest": np.array(digest), "time": out["time"],
              "position_error_time": out["position_error_time"],
              "wall_time": np.array(out["wall_time"]), "total_time": np.array(out["total_time"]),
              "coordinates": np.array(out["coordinates"]), "muscles": np.array(out["muscles"])}
    for group in _GROUPS:
        for name, values in out.get(group, {}).items():
            arrays[f"{group}/{name}"] = values
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".part.npz")
    np.savez(partial, **arrays)
    os.replace(partial, path)


def _load(path, digest=None):
    with np.load(path, allow_pickle=False) as z:
        if digest is not None and str(z["digest"]) != digest:
            return None
        out = {"time": z["time"], "position_error_time": z["position_error_time"],
               "wall_time": float(z["wall_time"]), "total_time": float(z["total_time"]),
               "coordinates": [str(c) for c in z["coordinates"]],
               "muscles": [str(m) for m in z["muscles"]]}
        for group in _GROUPS:
            out[group] = {}
        for key in z.files:
            if "/" in key:
                group, name = key.split("/", 1)
                out[group][name] = z[key]
    return out


def run_cmc(shared_dir=SHARED, cache=None, isolate=False):
    """OpenSim 4.6's CMC on arm26 (the module's docstring lists the returned dict).

    ``shared_dir``: the shared folder (with models/opensim/...). ``cache``: a .npz path, reused if
    it was made from the same input files, else (re)written. ``isolate``: run CMC in a child
    process (this file's CLI), so a crash of the bindings cannot take the caller down."""
    shared_dir = pathlib.Path(shared_dir).resolve()
    digest = _inputs_digest(shared_dir)
    if cache is not None and pathlib.Path(cache).exists():
        try:
            out = _load(cache, digest)
        except (OSError, ValueError, KeyError):
            out = None
        if out is not None:
            out = _add_comparison(out, shared_dir)
            out["cached"] = True
            return out
    if isolate:
        with tempfile.TemporaryDirectory(prefix="cmc_reference_child_") as tmp:
            target = pathlib.Path(cache) if cache is not None else pathlib.Path(tmp) / "cmc.npz"
            child = subprocess.run(
                [sys.executable, str(pathlib.Path(__file__).resolve()), "--shared",
                 str(shared_dir), "--npz", str(target)],
                capture_output=True, text=True)
            if child.returncode != 0:
                raise RuntimeError(f"the CMC child process failed ({child.returncode}):\n"
                                   f"{child.stdout[-3000:]}\n{child.stderr[-3000:]}")
            out = _load(target)
    else:
        out = _run_cmc_here(shared_dir)
        if cache is not None:
            _save(out, cache, digest)
    out = _add_comparison(out, shared_dir)
    out["cached"] = False
    return out


def write_csv(out, path):
    """time, q_<c>, q_desired_<c>, f_<m> (and u_<m>, a_<m>) columns on CMC's time grid."""
    columns = [("time", out["time"])]
    columns += [(f"q_{c}", out["q"][c]) for c in out["coordinates"]]
    columns += [(f"q_desired_{c}", out["q_desired"][c]) for c in out["coordinates"]]
    columns += [(f"f_{m}", out["forces"][m]) for m in out["muscles"]]
    columns += [(f"u_{m}", out["excitations"][m]) for m in out["muscles"] if m in out["excitations"]]
    columns += [(f"a_{m}", out["activations"][m]) for m in out["muscles"] if m in out["activations"]]
    data = np.column_stack([values for _, values in columns])
    np.savetxt(path, data, delimiter=",", header=",".join(name for name, _ in columns),
               comments="", fmt="%.10g")


def _main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--shared", type=pathlib.Path, default=SHARED,
                        help="the shared folder (default %(default)s)")
    parser.add_argument("--csv", type=pathlib.Path, help="write time, q_*, q_desired_*, f_* here")
    parser.add_argument("--cache", type=pathlib.Path, help="a .npz cache to reuse or write")
    parser.add_argument("--npz", type=pathlib.Path, help=argparse.SUPPRESS)  # isolate's child
    args = parser.parse_args(argv)
    if args.npz is not None:  # the child of run_cmc(isolate=True): run and store, nothing else
        out = _run_cmc_here(args.shared.resolve())
        _save(out, args.npz, _inputs_digest(args.shared.resolve()))
        return 0
    out = run_cmc(args.shared, cache=args.cache)
    source = "cached" if out["cached"] else "run"
    print(f"CMC on arm26 ({source}): CMCTool.run() {out['wall_time']:.2f} s wall "
          f"(total {out['total_time']:.2f} s), {out['time'].size} rows over "
          f"{out['time'][0]:.3f}..{out['time'][-1]:.3f} s")
    for c in out["coordinates"]:
        print(f"  {c}: max |q - q_desired| for t >= {ERROR_FROM:g} s {out['max_tracking_error'][c]:.3e}"
              f" rad (over all t {np.max(np.abs(out['tracking_error'][c])):.3e}; CMC's pErr max "
              f"{np.max(np.abs(out['position_error'][c])):.3e}; our spline vs CMC's desired "
              f"{out['desired_vs_cmc'][c]:.1e})")
    print(f"  overall: {out['max_tracking_error_overall']:.3e} rad")
    if args.csv is not None:
        write_csv(out, args.csv)
        print(f"wrote {args.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(_main())
