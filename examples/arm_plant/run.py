"""The shipped forearm (ArmPlant.fmu: 4 coordinates, 18 Thelen muscles) moving under an
excitation pattern for 2 s, run by cosim with the pattern as an input file (fmpy's CSV layout):
the elbow flexors, then the extensors, the pronators, then the supinator, the wrist flexors, then
the wrist extensors, each group at 0.3 for 0.25 s over a background of 0.05. Writes the input
file, the result CSV and a PNG of the angles and the muscle forces.

    python examples/arm_plant/run.py --output results
"""
import argparse
import csv
import pathlib
import subprocess

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from fmpy import read_model_description  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
FMU = ROOT / "target" / "fmu" / "ArmPlant.fmu"
COSIM = ROOT / "target" / "release" / "cosim"

BACKGROUND = 0.05
BURST = 0.3
# (first burst start [s], muscles): each group is excited for 0.25 s.
GROUPS = [
    (0.10, ["BIClong", "BICshort", "BRA", "BRD"]),
    (0.45, ["TRIlong", "TRIlat", "TRImed", "ANC"]),
    (0.80, ["PT", "PQ"]),
    (1.10, ["SUP"]),
    (1.40, ["FCR", "FCU", "PL", "FDS"]),
    (1.70, ["ECRL", "ECRB", "ECU"]),
]
DURATION = 0.25
T_END = 2.0


def excitation_pattern(muscles, step=1e-3):
    t = np.arange(int(round(T_END / step)) + 1) * step
    u = {m: np.full_like(t, BACKGROUND) for m in muscles}
    for start, group in GROUPS:
        on = (t >= start) & (t < start + DURATION)
        for m in group:
            u[m][on] = BURST
    return t, u


def write_input_file(path, t, u):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["time"] + [f"u_{m}" for m in u])
        for k in range(len(t)):
            w.writerow([repr(float(t[k]))] + [repr(float(u[m][k])) for m in u])


def read_columns(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=float)
    return {name: data[:, i] for i, name in enumerate(rows[0])}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", type=pathlib.Path, default=ROOT / "results")
    args = parser.parse_args()
    out = args.output
    out.mkdir(parents=True, exist_ok=True)
    md = read_model_description(str(FMU))
    names = [v.name for v in md.modelVariables]
    muscles = [n[2:] for n in names if n.startswith("u_")]
    coordinates = [n[2:] for n in names if n.startswith("q_")]
    t, u = excitation_pattern(muscles)
    inputs = out / "arm_plant_excitations.csv"
    write_input_file(inputs, t, u)
    result = out / "arm_plant_forearm.csv"
    record = [f"q_{c}" for c in coordinates] + [f"f_{m}" for m in muscles]
    subprocess.run([str(COSIM), "run", str(FMU), "--stop-time", str(T_END), "--step", "1e-3",
                    "--input-file", str(inputs), "--record", *record, "--output", str(result),
                    "--quiet"], check=True)
    r = read_columns(result)
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    for start, group in GROUPS:
        for ax in (ax1, ax2, ax3):
            ax.axvspan(start, start + DURATION, color="0.92")
        ax1.text(start + 0.01, 0.0, "/".join(group[:2]), fontsize=7, transform=ax1.get_xaxis_transform())
    for c in coordinates:
        ax1.plot(r["time"], r[f"q_{c}"], label=c)
    ax1.set_ylabel("angle [rad]")
    ax1.set_title("ArmPlant.fmu: the shipped forearm under an excitation pattern (cosim)")
    ax1.legend(fontsize=8, ncol=2)
    for m in muscles:
        ax2.plot(r["time"], u[m], lw=0.8)
        ax3.plot(r["time"], r[f"f_{m}"], lw=0.9, label=m)
    ax2.set_ylabel("excitation [1]")
    ax3.set_ylabel("tendon force [N]")
    ax3.set_xlabel("time [s]")
    ax3.legend(fontsize=6, ncol=6)
    fig.tight_layout()
    png = out / "arm_plant_forearm.png"
    fig.savefig(png, dpi=120)
    plt.close(fig)
    ranges = ", ".join(f"{c} {r[f'q_{c}'].min():.2f}..{r[f'q_{c}'].max():.2f}" for c in coordinates)
    print(f"arm plant: forearm moved over {ranges} rad; wrote {result.name} and {png.name}")


if __name__ == "__main__":
    main()
