"""`make demo`: runs the project's example systems with cosim and writes CSV and PNG results.

- Fig. 2 / Fig. 3 of the elbow paper: the pole-placement servo and the asymptotic output tracking
  controller following a piecewise-constant reference (reference -> controller -> ElbowPlant);
- Fig. 4: output tracking of a piecewise-linear reference (slopes 0, 1, 0, -1, 0 rad/s);
- the activation dynamics of one muscle under a pulse train (Activation.fmu, through fmpy);
- the exoskeleton paper's elbow flexion/extension (examples/exo/run.py): the three-step muscle force
  control with brachialis and brachioradialis x 0.5 (Fig. 8), x 0 and x 2 (Tables I and II);
- the forward-dynamic forearm (ArmPlant.fmu, examples/arm_plant/run.py) moving under an excitation
  pattern: its angles and muscle forces;
- the same elbow flexion/extension in closed loop (examples/exo_closed_loop/run.py): the forearm
  moved by its muscles under MuscleController, the exoskeleton taking alpha's share (x 1, 0.5, 0,
  2), with the closed-loop force ratios beside the open-loop ones;
- arm26 tracking its IK motion with exported plant and controller against OpenSim's CMC
  (examples/arm26_cmc/run.py; needs ../shared, CMC needs the opensim package);
- parameter sweeps on Dask with the cosim Python package (examples/sweeps/run.py): the exoskeleton
  assist ratio against the actuators' pressure limit, and the output tracking gains against the
  tracking error, as heat maps.

Every system is an SSP file under examples/; cosim writes the CSV (fmpy's layout) and this script
draws the figures and prints the 2-norms of tracking error and input (the paper's Table 1).
"""
import argparse
import csv
import pathlib
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from fmpy import simulate_fmu, write_csv  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[1]
FMU_DIR = ROOT / "target" / "fmu"
COSIM = ROOT / "target" / "release" / "cosim"

ELBOW_SYSTEMS = {
    "servo_piecewise_constant": "Fig. 2: pole-placement servo, piecewise-constant reference",
    "tracking_piecewise_constant": "Fig. 3: asymptotic output tracking, piecewise-constant reference",
    "tracking_piecewise_linear": "Fig. 4: asymptotic output tracking, piecewise-linear reference",
}
RECORDED = ["reference.alpha_ref", "plant.alpha", "controller.u_f", "controller.u_e"]


def read_columns(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header, data = rows[0], np.array(rows[1:], dtype=float)
    return {name: data[:, i] for i, name in enumerate(header)}


def elbow_system(name, title, out):
    csv_path = out / f"elbow_{name}.csv"
    subprocess.run(
        [str(COSIM), "run", str(ROOT / "examples" / "elbow" / f"{name}.ssd"),
         "--algorithm", "gauss-seidel", "--step", "1e-3", "--record", *RECORDED,
         "--output", str(csv_path), "--quiet"],
        cwd=ROOT, check=True,
    )
    r = read_columns(csv_path)
    t = r["time"]
    error = r["reference.alpha_ref"] - r["plant.alpha"]
    inputs = r["controller.u_f"] + r["controller.u_e"]
    dt = np.diff(t, prepend=t[0])
    error_norm = float(np.sqrt(np.sum(error**2 * dt)))
    input_norm = float(np.sqrt(np.sum(inputs**2 * dt)))

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    ax1.plot(t, r["reference.alpha_ref"], "k--", label="reference alpha_ref")
    ax1.plot(t, r["plant.alpha"], label="joint angle alpha")
    ax1.set_ylabel("angle [rad]")
    ax1.set_title(title)
    ax1.legend()
    ax2.plot(t, r["controller.u_f"], label="flexor excitation u_f")
    ax2.plot(t, r["controller.u_e"], label="extensor excitation u_e")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("excitation [1]")
    ax2.set_ylim(-0.05, 1.05)
    ax2.legend()
    fig.tight_layout()
    png = out / f"elbow_{name}.png"
    fig.savefig(png, dpi=120)
    plt.close(fig)
    print(f"{name}: ||e||_2 = {error_norm:.4f} rad s^0.5, ||u||_2 = {input_norm:.4f} s^0.5")
    return csv_path, png


def activation_step_response(out):
    """Activation.fmu under a train of excitation pulses (eq. 4 of the elbow paper)."""
    t = np.arange(0.0, 0.4 + 1e-12, 1e-3)
    u = np.where((t % 0.2) < 0.08, 1.0, 0.0) * np.where(t < 0.2, 1.0, 0.5)
    signal = np.array(list(zip(t, u)), dtype=[("time", np.float64), ("u", np.float64)])
    result = simulate_fmu(
        str(FMU_DIR / "Activation.fmu"), fmi_type="CoSimulation", stop_time=0.4,
        output_interval=1e-3, input=signal, output=["u", "q"],
    )
    write_csv(str(out / "activation.csv"), result)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(result["time"], result["u"], label="excitation u", drawstyle="steps-post")
    ax.plot(result["time"], result["q"], label="activation q")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("[1]")
    ax.set_title("Activation.fmu: activation dynamics, eq. (4)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "activation.png", dpi=120)
    plt.close(fig)
    return out / "activation.csv", out / "activation.png"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output", default="results", type=pathlib.Path)
    args = parser.parse_args()
    out = args.output.resolve()
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, title in ELBOW_SYSTEMS.items():
        written += elbow_system(name, title, out)
    written += activation_step_response(out)
    # The exoskeleton paper's elbow flexion (Figs. 7 and 8, Tables I and II).
    subprocess.run([sys.executable, str(ROOT / "examples" / "exo" / "run.py"), "--output", str(out)],
                   cwd=ROOT, check=True)
    # The forward-dynamic forearm (ArmPlant.fmu) moving under an excitation pattern.
    subprocess.run([sys.executable, str(ROOT / "examples" / "arm_plant" / "run.py"), "--output",
                    str(out)], cwd=ROOT, check=True)
    # The elbow flexion in closed loop on the forward-dynamic forearm, with the exoskeleton.
    subprocess.run([sys.executable, str(ROOT / "examples" / "exo_closed_loop" / "run.py"), "--output",
                    str(out)], cwd=ROOT, check=True)
    # arm26 with exported plant and controller against OpenSim's CMC (skips without ../shared).
    subprocess.run([sys.executable, str(ROOT / "examples" / "arm26_cmc" / "run.py"), "--output",
                    str(out)], cwd=ROOT, check=True)
    # Sweeps over the exoskeleton's assist and the tracking controller's gains.
    subprocess.run([sys.executable, str(ROOT / "examples" / "sweeps" / "run.py"), "--output", str(out)],
                   cwd=ROOT, check=True)
    for path in written:
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
