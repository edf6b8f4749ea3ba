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
