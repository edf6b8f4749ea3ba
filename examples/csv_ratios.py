"""What the exoskeleton examples share: their command-line options, reading cosim's CSV and the
time-averaged force ratio of Tables I and II ("the ratios between the time average of the nominal
and obtained muscle forces")."""
import argparse
import pathlib

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]

NEGLIGIBLE_FRACTION = 0.05  # of the muscle's largest nominal force in the run
UNLOADED = 1.0  # N: a largest nominal force below this gets no ratio


def example_arguments(description, step, argv=None):
    """The options of an exoskeleton example: --output (results/), --step (its communication step
    `step` by default), --cosim (the release build's) and --no-plot."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--output", type=pathlib.Path, default=ROOT / "results")
    parser.add_argument("--step", type=float, default=step, help="communication step [s]")
    parser.add_argument("--cosim", type=pathlib.Path, default=ROOT / "target/release/cosim")
    parser.add_argument("--no-plot", action="store_true")
    return parser.parse_args(argv)


def load(csv):
    """The columns of a cosim CSV by name."""
    data = np.genfromtxt(csv, delimiter=",", names=True, deletechars="")
    return {n: data[n] for n in data.dtype.names}


def time_averaged_ratio(nominal, obtained):
    """sum obtained / sum nominal over the samples where the nominal force is at least 5 % of its
    largest value; None if the muscle is unloaded (largest nominal force below 1 N)."""
    largest = float(np.max(nominal))
    if largest < UNLOADED:
        return None
    loaded = nominal >= NEGLIGIBLE_FRACTION * largest
    return float(np.sum(obtained[loaded]) / np.sum(nominal[loaded]))
