"""Reference co-simulation loop over fmpy's FMU2Slave that reads the same .ssd as cosim and
follows the same fixed-step semantics, so cosim's results can be compared with it exactly.

Semantics (the same as cosim's, see fmu/cosim/src/master.rs):
- instantiate, setupExperiment(start, stop), parameter bindings (inline and .ssv) set, then
  enterInitializationMode; inputs and outputs are propagated once per component through the
  connections in Gauss-Seidel order; exitInitializationMode; outputs read; row at t0.
- Communication points t_k = start + k h as fmpy computes them; each doStep goes from t_k to
  t_(k+1) (its size t_(k+1) - t_k).
- Jacobi: every component's inputs are set from the outputs at t, then all step to t+h.
- Gauss-Seidel: components in topological order of the connection graph (SSD order among
  equals), each setting its inputs from the newest outputs, stepping, and reading its outputs.
- Connections apply ssc:LinearTransformation (target = factor * source + offset); no unit
  conversion (the systems compared here use equal units).
"""
import heapq
import pathlib
import shutil
import xml.etree.ElementTree as ET

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def _local(tag):
    return tag.rsplit("}", 1)[-1]


def _children(element, name):
    return [c for c in element if _local(c.tag) == name]


def _child(element, name):
    found = _children(element, name)
    return found[0] if found else None


def _parameter_set(element):
    values = {}
    parameters = _child(element, "Parameters")
    for p in _children(parameters, "Parameter") if parameters is not None else []:
        typed = list(p)[0]
        kind, text = _local(typed.tag), typed.get("value")
        values[p.get("name")] = {"Real": float, "Integer": int, "String": str,
                                 "Boolean": lambda t: t in ("true", "1")}[kind](text)
    return values


def read_ssd(ssd_path):
    """Returns (components, connections, start, stop): components are dicts with name, fmu path
    and parameters; connections are (a, a_var, b, b_var, factor, offset)."""
    ssd_path = pathlib.Path(ssd_path)
    root = ET.parse(ssd_path).getroot()
    system = _child(root, "System")
    components = []
    for e in _children(_child(system, "Elements"), "Component"):
        parameters = {}
        bindings = _child(e, "ParameterBindings")
        for b in _children(bindings, "ParameterBinding") if bindings is not None else []:
            if b.get("source"):
                parameters.update(_parameter_set(ET.parse(ssd_path.parent / b.get("source")).getroot()))
            else:
                parameters.update(_parameter_set(_child(_child(b, "ParameterValues"), "ParameterSet")))
        components.append({"name": e.get("name"), "fmu": ssd_path.parent / e.get("source"),
                           "parameters": parameters})
    connections = []
    for c in _children(_child(system, "Connections"), "Connection"):
        t = _child(c, "LinearTransformation")
        factor = float(t.get("factor", 1.0)) if t is not None else 1.0
        offset = float(t.get("offset", 0.0)) if t is not None else 0.0
        connections.append((c.get("startElement"), c.get("startConnector"), c.get("endElement"),
                            c.get("endConnector"), factor, offset))
    experiment = _child(root, "DefaultExperiment")
    start = float(experiment.get("startTime", 0.0)) if experiment is not None else 0.0
    stop = float(experiment.get("stopTime")) if experiment is not None and experiment.get("stopTime") else None
    return components, connections, start, stop


def gauss_seidel_order(names, connections):
    """Topological order, smallest SSD index first among ready components (cycles: SSD order)."""
    index = {n: i for i, n in enumerate(names)}
    successors = {i: set() for i in range(len(names))}
    for a, _, b, _, _, _ in connections:
        if a != b:
            successors[index[a]].add(index[b])
    indegree = [0] * len(names)
    for i in successors:
        for j in successors[i]:
            indegree[j] += 1
    ready = [i for i in range(len(names)) if indegree[i] == 0]
    heapq.heapify(ready)
    order = []
    while ready:
        i = heapq.heappop(ready)
        order.append(i)
        for j in sorted(successors[i]):
            indegree[j] -= 1
            if indegree[j] == 0:
                heapq.heappush(ready, j)
    if len(order) != len(names):
        raise ValueError("the reference loop supports acyclic systems for Gauss-Seidel only")
    return order


class _Slave:
    def __init__(self, component):
        self.name = component["name"]
        self.md = read_model_description(str(component["fmu"]), validate=False)
        self.dir = extract(str(component["fmu"]))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=self.name)
        self.parameters = component["parameters"]

    def set(self, name, value):
        v = self.vars[name]
        if v.type == "Real":
            self.fmu.setReal([v.valueReference], [float(value)])
        elif v.type in ("Integer", "Enumeration"):
            self.fmu.setInteger([v.valueReference], [int(value)])
        elif v.type == "Boolean":
            self.fmu.setBoolean([v.valueReference], [bool(value)])
        else:
            self.fmu.setString([v.valueReference], [str(value)])

    def get(self, name):
        v = self.vars[name]
        if v.type == "Real":
            return self.fmu.getReal([v.valueReference])[0]
        if v.type in ("Integer", "Enumeration"):
            return self.fmu.getInteger([v.valueReference])[0]
        return float(self.fmu.getBoolean([v.valueReference])[0])


def simulate(ssd_path, step, stop_time=None, algorithm="jacobi", record=()):
    """Runs the system; returns a structured array with `time` and the `record` columns."""
    components, connections, start, stop = read_ssd(ssd_path)
    stop = stop_time if stop_time is not None else stop
    slaves = [_Slave(c) for c in components]
    by_name = {s.name: s for s in slaves}
    order = (gauss_seidel_order([s.name for s in slaves], connections)
             if algorithm == "gauss-seidel" else None)
    incoming = {s.name: [c for c in connections if c[2] == s.name] for s in slaves}
    values = {}  # (component, output) -> value

    def read_outputs(s):
        for a, av, b, bv, f, o in connections:
            if a == s.name:
                values[(a, av)] = s.get(av)

    def set_inputs(s):
        for a, av, b, bv, f, o in incoming[s.name]:
            s.set(bv, f * values.get((a, av), 0.0) + o)

    def row(t):
        out = [t]
        for path in record:
            c, v = path.split(".", 1)
            out.append(by_name[c].get(v))
        return tuple(out)

    try:
        for s in slaves:
            s.fmu.instantiate()
            s.fmu.setupExperiment(startTime=start, stopTime=stop)
            for name, value in s.parameters.items():
                s.set(name, value)
            s.fmu.enterInitializationMode()
        init_order = order if order is not None else gauss_seidel_order_or_ssd(slaves, connections)
        for _ in slaves:
            for i in init_order:
                set_inputs(slaves[i])
                read_outputs(slaves[i])
        for s in slaves:
            s.fmu.exitInitializationMode()
        for i in init_order:
            if algorithm == "gauss-seidel":
                set_inputs(slaves[i])
            read_outputs(slaves[i])
        rows = [row(start)]
        steps = int(round((stop - start) / step))
        for k in range(steps):
            # fmpy's grid: t_k = start + k h, each step from t_k to t_(k+1).
            t = start + k * step
            h = start + (k + 1) * step - t
            if algorithm == "jacobi":
                for s in slaves:
                    set_inputs(s)
                for s in slaves:
                    s.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
                    read_outputs(s)
            else:
                for i in order:
                    set_inputs(slaves[i])
                    slaves[i].fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
                    read_outputs(slaves[i])
            rows.append(row(start + (k + 1) * step))
    finally:
        for s in slaves:
            try:
                s.fmu.terminate()
                s.fmu.freeInstance()
            except Exception:
                pass
            shutil.rmtree(s.dir, ignore_errors=True)
    dtype = [("time", np.float64)] + [(p, np.float64) for p in record]
    return np.array(rows, dtype=dtype)


def gauss_seidel_order_or_ssd(slaves, connections):
    """cosim initializes in its Gauss-Seidel order; for cyclic systems that is SSD order within
    the cycle, which for the systems tested here is plain SSD order."""
    try:
        return gauss_seidel_order([s.name for s in slaves], connections)
    except ValueError:
        return list(range(len(slaves)))
