"""`cosim export allocator --path-surrogate` on the MoBL forearm (MOBL_ARMS_41_forearm.osim,
../shared; skipped where absent): the allocator whose moment arms come from the path surrogate
fitted at export against the allocator on the exact paths, at postures along
reference/mobl_forearm_motion.mot (elbow 0.3..2.0 rad and pro_sup 0.15..1.05 rad together, off
pro_sup's knot at 0; wrist at 0), its rows and the points between them (off the fitting grid).

The surrogate's fit samples 56 966 postures of the pieces of the exact paths (about 8-11 s on 2
cores): the two FMUs are exported once for the module, which takes about 10-13 s.

The export's own check (resources/path_surrogate_check.txt) holds the moment arms within
0.05 mm of the exact paths where the geometry is smooth; along this motion some muscles pass
wrap transitions, where the surrogate misses the exact moment arm (measured over 361 postures,
94 % of the muscles within 0.05 mm at every posture): EDCM by 1.81 mm, whose exact path jumps
at the wrist's neutral posture that the motion holds (its length 0.531 m at deviation 0,
0.445 m at deviation 0.02 rad); FCU 0.43 mm and ECRL 0.24 mm, whose wraps may engage any
segment of their paths and keep them whole on a 4-D grid of about 0.15 rad (as EDCM's). PT and
BRA, at a wrap's kink on grids over one coordinate, are within 0.015 mm there at 0.0025 rad
(0.31 and 0.09 mm at 0.02 rad). Issue 15's goal of 0.05 mm along
it is not met by this surrogate, which the strict xfail below states and which turns into a
failure once a surrogate meets it. The forces differ by at most 0.32 N.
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
    # What this surrogate achieves along the motion, as measured (see the module docs): 94 % of
    # the muscles within the goal at every posture, the others through wrap transitions within
    # 0.6 mm (measured 0.43 mm), but for EDCM on its path's jump at the wrist's neutral posture
    # (measured 1.81 mm); the forces of a request of 0.2 F0 per muscle within the 1 N of the
    # MoBL Step 1 force goal (measured 0.32 N, TRIlong, in Steps 1 and 3).
    within = np.mean(r_err <= GOAL)
    print(f"{within:.0%} of the muscles within {GOAL * 1e3} mm at every posture")
    assert within >= 0.9
    jump = muscles.index("EDCM")
    assert np.delete(r_err, jump).max() < 0.6e-3
    assert r_err[jump] < 2.5e-3
    assert f0_err.max() < 1.0
    assert f_err.max() < 1.0


@pytest.mark.xfail(strict=True, reason="near wrap transitions along this motion the surrogate's "
                   "moment arms are up to 0.43 mm off the exact paths (FCU, ECRL), and EDCM's "
                   "1.8 mm at its path's jump at the wrist's neutral posture")
def test_every_moment_arm_is_within_the_goal_along_the_motion(along_motion):
    _, out = along_motion
    assert max(np.abs(s[0] - e[0]).max() for e, s in out) <= GOAL
