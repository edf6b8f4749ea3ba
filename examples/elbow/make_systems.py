"""Writes the SSP 1.0 systems reference -> controller -> plant of the elbow paper's section 3.

    python examples/elbow/make_systems.py        # rewrites the .ssd files beside this script

The systems refer to the FMUs that `make fmus` writes to target/fmu (relative paths), so run
them with `cosim run examples/elbow/<system>.ssd --algorithm gauss-seidel ...`.
"""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from ssd_writer import component  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
NS = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
      'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
      'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"')
STATES = ["q_f", "q_e", "alpha", "omega", "l_T_f", "l_T_e", "v_T_f", "v_T_e"]
REFERENCE = ["alpha_ref", "alpha_ref_d1", "alpha_ref_d2", "alpha_ref_d3"]
FIGURE_2 = {"shape": 0, "segments": 3, "t_0": 0.0, "t_1": 0.25, "t_2": 2.25,
            "level_0": 0.5, "level_1": 1.5, "level_2": 1.0}
FIGURE_4 = {"shape": 1, "segments": 5, "alpha_start": 0.5,
            "t_0": 0.0, "t_1": 0.25, "t_2": 1.25, "t_3": 1.5, "t_4": 2.25,
            "slope_0": 0.0, "slope_1": 1.0, "slope_2": 0.0, "slope_3": -1.0, "slope_4": 0.0}
PLANT = {"alpha_start": 0.5}


def system(name, controller, reference_parameters, stop_time):
    tracking = controller == "OutputTracking"
    reference_outputs = REFERENCE if tracking else REFERENCE[:1]
    connections = [("reference", r, "controller", r) for r in reference_outputs]
    connections += [("plant", s, "controller", s) for s in STATES]
    connections += [("controller", u, "plant", u) for u in ("u_f", "u_e")]
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription {NS} version="1.0" name="{name}">',
             f'  <ssd:System name="{name}">', '    <ssd:Elements>']
    lines += component("reference", "ReferenceSignal", [(r, "output") for r in reference_outputs],
                       reference_parameters)
    lines += component("controller", controller,
                       [(r, "input") for r in reference_outputs] + [(s, "input") for s in STATES]
                       + [("u_f", "output"), ("u_e", "output")], {})
    lines += component("plant", "ElbowPlant",
                       [("u_f", "input"), ("u_e", "input")] + [(s, "output") for s in STATES], PLANT)
    lines += ['    </ssd:Elements>', '    <ssd:Connections>']
    for a, ac, b, bc in connections:
        lines.append(f'      <ssd:Connection startElement="{a}" startConnector="{ac}" '
                     f'endElement="{b}" endConnector="{bc}"/>')
    lines += ['    </ssd:Connections>', '  </ssd:System>',
              f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop_time!r}"/>',
              '</ssd:SystemStructureDescription>']
    return "\n".join(lines) + "\n"


SYSTEMS = {
    "servo_piecewise_constant": ("PolePlacementServo", FIGURE_2, 4.0),
    "tracking_piecewise_constant": ("OutputTracking", FIGURE_2, 4.0),
    "tracking_piecewise_linear": ("OutputTracking", FIGURE_4, 2.5),
}

if __name__ == "__main__":
    for name, (controller, reference, stop) in SYSTEMS.items():
        (HERE / f"{name}.ssd").write_text(system(name, controller, reference, stop))
        print(HERE / f"{name}.ssd")
