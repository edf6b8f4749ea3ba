"""Parameter sweeps with `cosim.sweep` (the project's Python package, on Dask):

1. The exoskeleton assist study on the open-loop elbow flexion of examples/exo (Fig. 8's 4 s
   motion, examples/exo/elbow_x0.5.ssd): the requested ratio alpha of the brachialis (BRA) and
   brachioradialis (BRD) from 0 to 1 by 0.1, against the pressure limit P_max of the two elbow
   actuators (0.05 to 0.4 MPa, Ueda et al.'s 0.4 MPa the last). Per point: the mean BRA force
   under the torque the actuators really deliver (`delivered.f0_BRA`, examples/exo's panel (d)),
   and the RMS BRA force-tracking error, that force against the desired alpha f0
   (`allocator.fd_BRA`): where the limit saturates the actuators, the muscle carries more than
   asked. (The closed loop with a simulated arm and a joint-angle tracking error is issue 14's.)
2. The elbow output tracking controller's gains (examples/elbow/tracking_piecewise_linear.ssd,
   Gauss-Seidel at 1 ms): c0 and c2 of law (16) over a grid, c1 = 1e5, against the 2-norm of the
   tracking error alpha - alpha_ref over the 2.5 s (the paper's Table 1 measure).

    python examples/sweeps/run.py [--output results] [--scheduler tcp://host:8786]

Without --scheduler a LocalCluster with one worker process per core runs the sweeps; with it,
the sweeps run on that Dask cluster (the FMUs are uploaded to its workers). Writes
<output>/sweep_exo_assist.csv and .png, sweep_elbow_gains.csv and .png (heat maps).
"""
import argparse
import pathlib

import numpy as np

import cosim

ROOT = pathlib.Path(__file__).resolve().parents[2]
EXO = ROOT / "examples" / "exo" / "elbow_x0.5.ssd"
TRACKING = ROOT / "examples" / "elbow" / "tracking_piecewise_linear.ssd"
ELBOW_ACTUATORS = ["exo_elbow_flexor", "exo_elbow_extensor"]
ALPHAS = [round(0.1 * k, 1) for k in range(11)]
PRESSURE_LIMITS = [0.5e5, 1e5, 1.5e5, 2e5, 4e5]  # Pa
C0 = [1e5, 2e5, 5e5, 1e6, 2e6]
C2 = [2e3, 5e3, 1e4, 2e4]


def assist_metrics(r):
    """Mean BRA force under the delivered torque, and its RMS error against fd = alpha f0."""
    delivered, desired = r["delivered.f0_BRA"], r["allocator.fd_BRA"]
    saturated = sum(r[f"pneumatics.saturated_{a}"].astype(float) for a in ELBOW_ACTUATORS)
    return {"mean_BRA_force": float(np.mean(delivered)),
            "BRA_force_error_rms": float(np.sqrt(np.mean((delivered - desired) ** 2))),
            "saturated_fraction": float(np.mean(saturated > 0))}


def tracking_metrics(r):
    """The 2-norm of the tracking error over the run, and its largest value."""
    e = r["plant.alpha"] - r["reference.alpha_ref"]
    h = float(r["time"][1] - r["time"][0])
    return {"error_2norm": float(np.sqrt(np.sum(e ** 2) * h)), "error_max": float(np.max(np.abs(e)))}


def assist_study(client):
    grid = [{"allocator.alpha_BRA": a, "allocator.alpha_BRD": a,
             **{f"pneumatics.P_max_{act}": p for act in ELBOW_ACTUATORS}}
            for a in ALPHAS for p in PRESSURE_LIMITS]
    record = ["delivered.f0_BRA", "allocator.fd_BRA"] + [f"pneumatics.saturated_{a}" for a in ELBOW_ACTUATORS]
    return cosim.sweep(EXO, grid, 4.0, step=0.01, algorithm="gauss-seidel", record=record,
                       metrics=assist_metrics, client=client)


def gains_study(client):
    grid = {"controller.c0": C0, "controller.c2": C2}
    return cosim.sweep(TRACKING, grid, 2.5, step=1e-3, algorithm="gauss-seidel",
                       record=["plant.alpha", "reference.alpha_ref"], metrics=tracking_metrics,
                       client=client)


def heat_map(ax, df, x, y, value, title, fmt_x, fmt_y):
    xs, ys = sorted(df[x].unique()), sorted(df[y].unique())
    table = np.full((len(ys), len(xs)), np.nan)
    for _, row in df.iterrows():
        if row["status"] == "ok":
            table[ys.index(row[y]), xs.index(row[x])] = row[value]
    image = ax.imshow(table, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(xs)), [fmt_x(v) for v in xs], fontsize=8)
    ax.set_yticks(range(len(ys)), [fmt_y(v) for v in ys], fontsize=8)
    for i in range(len(ys)):
        for j in range(len(xs)):
            if np.isfinite(table[i, j]):
                ax.text(j, i, f"{table[i, j]:.3g}", ha="center", va="center", fontsize=6, color="w")
    ax.set_title(title, fontsize=10)
    return image


def plot(df, png, x, y, panels, xlabel, ylabel, suptitle, fmt_x, fmt_y):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.6))
    for ax, (value, title) in zip(np.atleast_1d(axes), panels):
        image = heat_map(ax, df, x, y, value, title, fmt_x, fmt_y)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        fig.colorbar(image, ax=ax)
    fig.suptitle(suptitle)
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--output", type=pathlib.Path, default=ROOT / "results")
    parser.add_argument("--scheduler", help="address of a Dask scheduler, e.g. tcp://host:8786")
    args = parser.parse_args(argv)
    args.output.mkdir(parents=True, exist_ok=True)
    client = None
    if args.scheduler:
        from distributed import Client
        client = Client(args.scheduler)

    assist = assist_study(client)
    assist = assist.rename(columns={"allocator.alpha_BRA": "alpha", f"pneumatics.P_max_{ELBOW_ACTUATORS[0]}": "P_max"})
    assist.to_csv(args.output / "sweep_exo_assist.csv", index=False)
    plot(assist, args.output / "sweep_exo_assist.png", "alpha", "P_max",
         [("mean_BRA_force", "mean BRA force under the delivered torque [N]"),
          ("BRA_force_error_rms", "RMS BRA force error against alpha f0 [N]")],
         "alpha of BRA and BRD", "elbow actuators' pressure limit [MPa]",
         "Exoskeleton assist study (open loop, examples/exo, 4 s flexion/extension)",
         lambda v: f"{v:g}", lambda v: f"{v / 1e6:g}")
    failed = int((assist["status"] != "ok").sum())
    print(f"assist study: {len(assist)} points ({failed} failed) -> {args.output / 'sweep_exo_assist.csv'}")

    gains = gains_study(client)
    gains = gains.rename(columns={"controller.c0": "c0", "controller.c2": "c2"})
    gains.to_csv(args.output / "sweep_elbow_gains.csv", index=False)
    plot(gains, args.output / "sweep_elbow_gains.png", "c0", "c2",
         [("error_2norm", "tracking error 2-norm [rad s^0.5]"), ("error_max", "largest tracking error [rad]")],
         "c0", "c2", "Output tracking gains (c1 = 1e5), piecewise-linear reference, 2.5 s",
         lambda v: f"{v:.0e}", lambda v: f"{v:.0e}")
    best = gains.loc[gains["error_2norm"].idxmin()]
    print(f"gains study: {len(gains)} points; smallest error 2-norm {best['error_2norm']:.3g} at "
          f"c0 = {best['c0']:g}, c2 = {best['c2']:g} -> {args.output / 'sweep_elbow_gains.csv'}")
    if client is not None:
        client.close()


if __name__ == "__main__":
    main()
