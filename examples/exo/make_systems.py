"""Writes the SSP 1.0 systems of the exoskeleton paper's elbow flexion/extension (Ueda et al.,
Figs. 7 and 8, Tables I and II):

    motion -> allocator (Steps 1-3) -> pneumatics (Step 4) <-> exoskeleton -> delivered

    python examples/exo/make_systems.py       # rewrites the .ssd files beside this script

Components (FMUs from `make fmus`, target/fmu, relative paths):
  motion      Motion.fmu: elbow 0 -> 90 deg -> 0 in `period` s (raised cosine), other
              coordinates at 0; outputs q_, qd_, qdd_ of every coordinate.
  allocator   MuscleAllocator.fmu with inverse_dynamics = true (tau0 = M qdd + C qd + G from
              the motion; its tau_ inputs stay 0) and the requested ratios alpha_BRA = alpha_BRD
              = x, every other alpha_ 1 (its start value): f0_ (Step 1), fd_ (Step 2), f_ (Step 3),
              p_ (Step 2 driving forces).
  pneumatics  PneumaticActuators.fmu: pd_ <- allocator.p_, l_ <- exoskeleton.l_; outputs P_, F_;
              start_settled = true (the pressures start at their commands: the motion starts
              from rest with the assist already on).
  exoskeleton Exoskeleton.fmu: q_ <- motion.q_, F_ <- pneumatics.F_; outputs tau_assist_, l_.
  delivered   a second MuscleAllocator.fmu (inverse_dynamics = true) whose tau_ inputs are
              -exoskeleton.tau_assist_ (LinearTransformation factor -1): its Step 1 forces f0_
              are the muscle forces that balance tau0 with the torque the actuators actually
              deliver (pressure lag, saturation), next to Step 3's f_, which assumes p_d exactly.

The alpha_ ratios are inputs of the allocator; they are set by ParameterBindings (cosim sets a
bound input's start value before initialization, and an unconnected input keeps it).

Settings: x = 0.5 (Fig. 8: brachialis and brachioradialis x 0.5, others x 1) over Fig. 8's 4 s,
x = 0 (Experiment 1, motion support, Table I) and x = 2 (Experiment 2, training, Table II) over
the experiments' 2 s. (x = 2 over 4 s asks the extensor actuator for more than p_max = 60 N
near 90 deg, where the slower motion's deceleration helps less against gravity: Step 2 is
infeasible there.)
"""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from ssd_writer import component, exoskeleton_components, system_document  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
COORDINATES = ["elbow_flexion", "pronation", "wrist_flexion", "wrist_deviation"]
ACTUATORS = ["exo_elbow_flexor", "exo_elbow_extensor", "exo_supinator", "exo_pronator",
             "exo_wrist_flexor", "exo_wrist_extensor", "exo_radial_deviator", "exo_ulnar_deviator"]
CONTROLLED = ["BRA", "BRD"]
AMPLITUDE = 1.5707963267948966  # 90 deg (Fig. 7 shows no numbers)
# system name -> (ratio x of BRA and BRD, period of the one flexion and extension [s]):
# Fig. 8's time axis spans 4 s; in section V.B the subject flexed and extended in 2 s.
SETTINGS = {
    "elbow_x0.5": (0.5, 4.0),  # Fig. 8
    "elbow_x0": (0.0, 2.0),    # Experiment 1 (Table I)
    "elbow_x2": (2.0, 2.0),    # Experiment 2 (Table II)
}


def system(name, ratio, period):
    kinematics = [f"{k}_{c}" for c in COORDINATES for k in ("q", "qd", "qdd")]
    connections = [("motion", v, "allocator", v, None) for v in kinematics]
    connections += [("motion", v, "delivered", v, None) for v in kinematics]
    connections += [("motion", f"q_{c}", "exoskeleton", f"q_{c}", None) for c in COORDINATES]
    connections += [("allocator", f"p_{a}", "pneumatics", f"pd_{a}", None) for a in ACTUATORS]
    connections += [("exoskeleton", f"l_{a}", "pneumatics", f"l_{a}", None) for a in ACTUATORS]
    connections += [("pneumatics", f"F_{a}", "exoskeleton", f"F_{a}", None) for a in ACTUATORS]
    connections += [("exoskeleton", f"tau_assist_{c}", "delivered", f"tau_{c}", -1.0)
                    for c in COORDINATES]
    lines = component("motion", "Motion", [(v, "output") for v in kinematics],
                       {"period": period, "amplitude_elbow_flexion": AMPLITUDE})
    alphas = {f"alpha_{m}": ratio for m in CONTROLLED}
    lines += component("allocator", "MuscleAllocator",
                       [(v, "input") for v in kinematics] + [(f"p_{a}", "output") for a in ACTUATORS],
                       {"inverse_dynamics": True, **alphas})
    lines += exoskeleton_components("pneumatics", COORDINATES, ACTUATORS)
    lines += component("delivered", "MuscleAllocator",
                       [(v, "input") for v in kinematics] + [(f"tau_{c}", "input") for c in COORDINATES],
                       {"inverse_dynamics": True})
    return system_document(name, lines, connections, period)


if __name__ == "__main__":
    for name, (ratio, period) in SETTINGS.items():
        (HERE / f"{name}.ssd").write_text(system(name, ratio, period))
        print(HERE / f"{name}.ssd")
