"""Writes the SSP 1.0 systems of the exoskeleton paper's elbow flexion/extension (Ueda et al.,
Figs. 7 and 8, Tables I and II) in closed loop, on the forward-dynamic forearm:

    motion -> controller -> plant (muscles) <- exoskeleton <- actuators <- controller (p_d)
                 ^-------------- q, qd, a, l_m ---------------'

    python examples/exo_closed_loop/make_systems.py   # rewrites the .ssd files beside this script

Components (FMUs from `make fmus`, target/fmu, relative paths), listed in the order Gauss-Seidel
steps them (they form one cycle, stepped in SSD order):
  motion      Motion.fmu: elbow 0 -> 90 deg -> 0 in `period` s (raised cosine), other
              coordinates at 0; outputs q_, qd_, qdd_.
  controller  MuscleController.fmu: q_ref_, qd_ref_, qdd_ref_ <- motion; q_, qd_, a_, l_m_ <-
              plant; F_ <- actuators (assist_measured = true: its Step 3 balances the torque
              against what the actuators deliver, lagging behind their commands);
              alpha_BRA = alpha_BRD = x (others 1); outputs u_ (excitations) and pd_ (Step 2
              driving forces).
  actuators   PneumaticActuators.fmu: pd_ <- controller.pd_, l_ <- exoskeleton.l_; outputs F_;
              start_settled = true (the pressures start at their commands).
  exoskeleton Exoskeleton.fmu: q_ <- plant.q_, F_ <- actuators.F_; outputs tau_assist_, l_.
  plant       ArmPlant.fmu: u_ <- controller.u_, tau_ext_ <- exoskeleton.tau_assist_; a0_from_u
              = true (its muscles start at the excitations with which the controller holds the
              start posture at rest).

Settings: x = 1 (no assist) and x = 0.5 (Fig. 8) over Fig. 8's 4 s; x = 0 (Experiment 1,
Table I) and x = 2 (Experiment 2, Table II) over the experiments' 2 s.
"""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from ssd_writer import component, exoskeleton_components, system_document  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
COORDINATES = ["elbow_flexion", "pronation", "wrist_flexion", "wrist_deviation"]
ACTUATORS = ["exo_elbow_flexor", "exo_elbow_extensor", "exo_supinator", "exo_pronator",
             "exo_wrist_flexor", "exo_wrist_extensor", "exo_radial_deviator", "exo_ulnar_deviator"]
MUSCLES = ["BIClong", "BICshort", "BRA", "BRD", "TRIlong", "TRIlat", "TRImed", "ANC", "PT", "SUP", "PQ",
           "FCR", "FCU", "PL", "FDS", "ECRL", "ECRB", "ECU"]
CONTROLLED = ["BRA", "BRD"]
AMPLITUDE = 1.5707963267948966  # 90 deg (Fig. 7 shows no numbers)
# system name -> (ratio x of BRA and BRD, period of the one flexion and extension [s])
SETTINGS = {
    "elbow_x1": (1.0, 4.0),    # no assist: the reference for Fig. 8's ratios
    "elbow_x0.5": (0.5, 4.0),  # Fig. 8
    "elbow_x0": (0.0, 2.0),    # Experiment 1 (Table I)
    "elbow_x2": (2.0, 2.0),    # Experiment 2 (Table II)
}


def system(name, ratio, period):
    kinematics = [f"{k}_{c}" for c in COORDINATES for k in ("q", "qd", "qdd")]
    states = [f"{k}_{c}" for c in COORDINATES for k in ("q", "qd")]
    states += [f"{k}_{m}" for m in MUSCLES for k in ("a", "l_m")]
    connections = [("motion", f"{k}_{c}", "controller", f"{k}_ref_{c}", None)
                   for c in COORDINATES for k in ("q", "qd", "qdd")]
    connections += [("plant", v, "controller", v, None) for v in states]
    connections += [("controller", f"u_{m}", "plant", f"u_{m}", None) for m in MUSCLES]
    connections += [("controller", f"pd_{a}", "actuators", f"pd_{a}", None) for a in ACTUATORS]
    connections += [("exoskeleton", f"l_{a}", "actuators", f"l_{a}", None) for a in ACTUATORS]
    connections += [("actuators", f"F_{a}", "exoskeleton", f"F_{a}", None) for a in ACTUATORS]
    connections += [("actuators", f"F_{a}", "controller", f"F_{a}", None) for a in ACTUATORS]
    connections += [("plant", f"q_{c}", "exoskeleton", f"q_{c}", None) for c in COORDINATES]
    connections += [("exoskeleton", f"tau_assist_{c}", "plant", f"tau_ext_{c}", None)
                    for c in COORDINATES]
    references = [f"{k}_ref_{c}" for c in COORDINATES for k in ("q", "qd", "qdd")]
    alphas = {f"alpha_{m}": ratio for m in CONTROLLED}
    lines = component("motion", "Motion", [(v, "output") for v in kinematics],
                      {"period": period, "amplitude_elbow_flexion": AMPLITUDE})
    lines += component("controller", "MuscleController",
                       [(v, "input") for v in references + states]
                       + [(f"F_{a}", "input") for a in ACTUATORS]
                       + [(f"u_{m}", "output") for m in MUSCLES]
                       + [(f"pd_{a}", "output") for a in ACTUATORS],
                       {"assist_measured": True, **alphas})
    lines += exoskeleton_components("actuators", COORDINATES, ACTUATORS)
    lines += component("plant", "ArmPlant",
                       [(f"u_{m}", "input") for m in MUSCLES]
                       + [(f"tau_ext_{c}", "input") for c in COORDINATES]
                       + [(v, "output") for v in states], {"a0_from_u": True})
    return system_document(name, lines, connections, period)


if __name__ == "__main__":
    for name, (ratio, period) in SETTINGS.items():
        (HERE / f"{name}.ssd").write_text(system(name, ratio, period))
        print(HERE / f"{name}.ssd")
