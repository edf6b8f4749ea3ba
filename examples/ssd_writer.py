"""What the example systems' writers share: a parameter value as an SSP literal and an
`<ssd:Component>` with Real connectors and inline parameter bindings."""
from xml.sax.saxutils import quoteattr


def literal(value):
    """(SSV type, text) of a Python value."""
    if isinstance(value, bool):
        return "Boolean", "true" if value else "false"
    if isinstance(value, int):
        return "Integer", str(value)
    return "Real", repr(float(value))


# The FMUs `make fmus` writes, relative to examples/<folder>/.
FMUS = "../../target/fmu"


def component(name, fmu, connectors, parameters):
    """The lines of a component of `FMUS/<fmu>.fmu`: `connectors` as (name, kind) pairs,
    `parameters` bound inline."""
    lines = [f'      <ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" '
             f'source="{FMUS}/{fmu}.fmu">', '        <ssd:Connectors>']
    for cname, kind in connectors:
        lines.append(f'          <ssd:Connector name="{cname}" kind="{kind}"><ssc:Real/></ssd:Connector>')
    lines.append('        </ssd:Connectors>')
    if parameters:
        lines += ['        <ssd:ParameterBindings>',
                  '          <ssd:ParameterBinding type="application/x-ssp-parameter-set">',
                  '            <ssd:ParameterValues>',
                  f'              <ssv:ParameterSet version="1.0" name="{name}_parameters">',
                  '                <ssv:Parameters>']
        for pname, value in parameters.items():
            kind, text = literal(value)
            lines.append(f'                  <ssv:Parameter name={quoteattr(pname)}>'
                         f'<ssv:{kind} value={quoteattr(text)}/></ssv:Parameter>')
        lines += ['                </ssv:Parameters>', '              </ssv:ParameterSet>',
                  '            </ssd:ParameterValues>', '          </ssd:ParameterBinding>',
                  '        </ssd:ParameterBindings>']
    lines.append('      </ssd:Component>')
    return lines


NAMESPACES = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
              'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
              'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"')


def system_document(name, elements, connections, stop_time):
    """An SSD of the component lines `elements` and `connections` as (start element, start
    connector, end element, end connector, factor or None) tuples, a factor becoming a
    LinearTransformation."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription {NAMESPACES} version="1.0" name="{name}">',
             f'  <ssd:System name="{name}">', '    <ssd:Elements>']
    lines += elements
    lines += ['    </ssd:Elements>', '    <ssd:Connections>']
    for a, ac, b, bc, factor in connections:
        head = (f'      <ssd:Connection startElement="{a}" startConnector="{ac}" '
                f'endElement="{b}" endConnector="{bc}"')
        if factor is None:
            lines.append(head + '/>')
        else:
            lines += [head + '>', f'        <ssc:LinearTransformation factor="{factor!r}" offset="0.0"/>',
                      '      </ssd:Connection>']
    lines += ['    </ssd:Connections>', '  </ssd:System>',
              f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop_time!r}"/>',
              '</ssd:SystemStructureDescription>']
    return "\n".join(lines) + "\n"


def exoskeleton_components(pneumatics, coordinates, actuators):
    """The lines of the exoskeleton's two components: PneumaticActuators.fmu named `pneumatics`
    (inputs pd_, l_; outputs F_; start_settled, the pressures starting at their commands) and
    Exoskeleton.fmu named "exoskeleton" (inputs q_, F_; outputs tau_assist_, l_)."""
    lines = component(pneumatics, "PneumaticActuators",
                      [(f"pd_{a}", "input") for a in actuators]
                      + [(f"l_{a}", "input") for a in actuators]
                      + [(f"F_{a}", "output") for a in actuators], {"start_settled": True})
    lines += component("exoskeleton", "Exoskeleton",
                       [(f"q_{c}", "input") for c in coordinates]
                       + [(f"F_{a}", "input") for a in actuators]
                       + [(f"tau_assist_{c}", "output") for c in coordinates]
                       + [(f"l_{a}", "output") for a in actuators], {})
    return lines
