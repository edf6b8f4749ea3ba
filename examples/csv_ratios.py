"""What the exoskeleton examples share: reading cosim's CSV and the time-averaged force ratio of
Tables I and II ("the ratios between the time average of the nominal and obtained muscle
forces")."""
import numpy as np

NEGLIGIBLE_FRACTION = 0.05  # of the muscle's largest nominal force in the run
UNLOADED = 1.0  # N: a largest nominal force below this gets no ratio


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
