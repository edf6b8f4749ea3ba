"""`cosim export allocator --path-surrogate` on the MoBL forearm (MOBL_ARMS_41_forearm.osim,
../shared; skipped where absent): the allocator whose moment arms come from the path surrogate
fitted at export against the allocator on the exact paths, at postures along
reference/mobl_forearm_motion.mot (elbow 0.3..2.0 rad and pro_sup 0.15..1.05 rad together, off
pro_sup's knot at 0; wrist at 0), its rows and the points between them (off the fitting grid).

The surrogate's fit samples 27 046 postures of the pieces of the exact paths (about 5-7 s on 2
cores): the two FMUs are exported once for the module, which takes about 7-9 s.

The export's own check (resources/path_surrogate_check.txt) holds the interpolated moment arms
within 0.05 mm of the exact paths where the geometry is smooth. ECRL, ECRB, FCU and EDCM, whose
wraps may engage any segment of their paths (so each is one function of all four coordinates,
on a grid the fitting budget would make about 0.15 rad apart), are on their exact paths: an
interpolant missed them along this motion by up to 1.81 mm (EDCM, whose exact path jumps at
the wrist's neutral posture that the motion holds: its length 0.531 m at deviation 0, 0.445 m
at deviation 0.02 rad), and by up to 124 mm at random postures near their wrap transitions.
Along the motion every moment arm is then within issue 15's 0.05 mm (measured 0.019 mm, FDSL;
PT and BRA, at a wrap's kink on grids over one coordinate, within 0.015 mm at 0.0025 rad), and
the forces within 0.01 N (measured 0.0065 N).
"""
import subprocess
import zipfile

import numpy as np
import pytest

from conftest import ROOT, SHARED
from fmi_helpers import LoggedSlave

REFERENCE = SHARED / "models" / "opensim" / "reference"
COSIM = ROOT / "target" / "release" / "cosim"
COORDS = ["elbow_flexion", "pro_sup", "deviation", "flexion"]
GOAL = 0.05e-3  # m, issue 15


def read_motion():
    lines = (REFERENCE / "mobl_forearm_motion.mot").read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.strip() == "endheader") + 1
    header = lines[start].split()
    rows = np.array([[float(x) for x in line.split()] for line in lines[start + 1:] if line.strip()])
    q = np.radians(rows[:, [header.index(c) for c in COORDS]])
    # The rows and points at 0.37 and 0.5 of the way to the next one.
    between = [q[:-1] + f * (q[1:] - q[:-1]) for f in (0.37, 0.5)]
    return np.concatenate([q] + between)


def export(tmp, name, *flags):
    out = tmp / f"{name}.fmu"
    subprocess.run([str(COSIM), "export", "allocator", "--model",
                    str(REFERENCE / "MOBL_ARMS_41_forearm.osim"), "--output", str(out), *flags],
                   check=True, capture_output=True, text=True)
    return out


@pytest.fixture(scope="module")
def mobl(tmp_path_factory):
    missing = [f for f in ("MOBL_ARMS_41_forearm.osim", "mobl_forearm_motion.mot",
                           "mobl_muscles.csv") if not (REFERENCE / f).exists()]
    if missing:
        pytest.skip(f"{REFERENCE} lacks {', '.join(missing)} (../shared is not in this checkout)")
    tmp = tmp_path_factory.mktemp("mobl_surrogate")
    return export(tmp, "MoBL_Allocator"), export(tmp, "MoBLs_Allocator", "--path-surrogate")


def frames(exact_path, surrogate_path):
    """Per posture along the motion: (exact R, surrogate R, exact f0, surrogate f0, exact f,
    surrogate f, both feasible), the torques those of f = 0.2 F0 per muscle through the exact
    moment arms."""
    exact, surrogate = LoggedSlave(exact_path, "exact"), LoggedSlave(surrogate_path, "surrogate")
    try:
        muscles = [v.name[3:] for v in exact.md.modelVariables if v.name.startswith("f0_")]
        f0_max = {}
        for line in (REFERENCE / "mobl_muscles.csv").read_text().splitlines()[1:]:
            name, force = line.split(",")[:2]
            f0_max[name] = float(force)
        f_request = np.array([0.2 * f0_max[m] for m in muscles])
        r_names = [f"r_{c}_{m}" for c in COORDS for m in muscles]
        for s in (exact, surrogate):
            s.initialize(f_min_ratio=0.01)
        out = []
        for k, q in enumerate(read_motion()):
            posture = {f"q_{c}": float(v) for c, v in zip(COORDS, q)}
            exact.set(**posture)
            r_exact = np.array(exact.get(*r_names)).reshape(len(COORDS), len(muscles))
            tau = {f"tau_{c}": float(t) for c, t in zip(COORDS, r_exact @ f_request)}
            row = []
            for s in (exact, surrogate):
                s.set(**posture, **tau)
                s.slave.doStep(k * 1e-3, 1e-3)
                r = np.array(s.get(*r_names)).reshape(len(COORDS), len(muscles))
                f0 = np.array(s.get(*[f"f0_{m}" for m in muscles]))
                f = np.array(s.get(*[f"f_{m}" for m in muscles]))
                row.append((r, f0, f, s.slave.getBoolean([s.vr["feasible"]])[0]))
            out.append(row)
        return muscles, out
    finally:
        exact.close()
        surrogate.close()


@pytest.fixture(scope="module")
def along_motion(mobl):
    return frames(*mobl)


def test_the_export_checks_the_surrogate_against_the_exact_paths(mobl):
    _, surrogate = mobl
    with zipfile.ZipFile(surrogate) as z:
        names = z.namelist()
        assert "resources/path_surrogate.bin" in names
        report = z.read("resources/path_surrogate_check.txt").decode()
    print(report)
    # "... where the geometry is smooth (N muscle postures) the largest error X mm ..."
    smooth = report.split("where the geometry is smooth", 1)[1]
    largest_mm = float(smooth.split("the largest error", 1)[1].split("mm", 1)[0])
    assert largest_mm <= GOAL * 1e3
    assert report.rstrip().endswith("on their exact paths (their grid would be more than 2 times "
                                    "the spacing aimed at): ECRL, ECRB, FCU, EDCM"), report


def test_the_surrogate_allocator_follows_the_exact_one_along_the_motion(along_motion):
    muscles, out = along_motion
    r_err = np.max([np.abs(s[0] - e[0]).max(axis=0) for e, s in out], axis=0)
    f0_err = np.max([np.abs(s[1] - e[1]) for e, s in out], axis=0)
    f_err = np.max([np.abs(s[2] - e[2]) for e, s in out], axis=0)
    worst = np.argsort(r_err)[::-1][:6]
    print(f"{len(out)} postures; largest moment-arm differences (mm): "
          + ", ".join(f"{muscles[j]} {r_err[j] * 1e3:.3f}" for j in worst))
    print(f"largest Step 1 force difference {f0_err.max():.3g} N ({muscles[int(np.argmax(f0_err))]}),"
          f" Step 3 {f_err.max():.3g} N")
    assert all(e[3] and s[3] for e, s in out), "every frame feasible in both"
    # Along the motion (see the module docs): every moment arm within the goal, the forces of a
    # request of 0.2 F0 per muscle within 0.01 N (measured 0.0065 N, TRIlong, in Steps 1 and 3).
    within = np.mean(r_err <= GOAL)
    print(f"{within:.0%} of the muscles within {GOAL * 1e3} mm at every posture")
    on_exact_paths = [muscles.index(m) for m in ("ECRL", "ECRB", "FCU", "EDCM")]
    assert (r_err[on_exact_paths] == 0).all(), "the muscles on their exact paths are exact"
    assert f0_err.max() < 0.01
    assert f_err.max() < 0.01


def test_every_moment_arm_is_within_the_goal_along_the_motion(along_motion):
    _, out = along_motion
    assert max(np.abs(s[0] - e[0]).max() for e, s in out) <= GOAL
