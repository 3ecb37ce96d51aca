"""`cosim run MODEL.fmu`: one FMU as a whole diagram, with the options of `fmpy simulate`.

The FMU is block `fmu`; its inputs come from columns of --input-file (a FromCSV block:
the cross-check convention, columns named as the FMU's variables) or, where the file
has none, stay at their start values (a Constant each), as fmpy leaves them.  Start and
stop time, step size and tolerance default to the FMU's DefaultExperiment, as in fmpy:
the step size is the Co-Simulation communication step and the output interval.  The
result's columns are the FMU's output names, without the block's name."""
import logging
import math

from fmpy.util import auto_interval

from cosim import registry
from cosim.diagram import Diagram, quote
from cosim.errors import CosimError
from cosim.infiles import read_text
from cosim.result import Result

from . import variables as fmivars
from .block import FMU
from .description import read as read_description

log = logging.getLogger("cosim")
NAME = "fmu"
FMPY_RTOL = 1e-5        # fmpy's relative tolerance when the FMU's experiment gives none
INPUT_BYTES = 256 * 2**20   # an --input-file's size limit (FromCSV's)


def bare_diagram(path, fmi_type=None, input_file=None, output_variables=None, step_size=None):
    """The diagram of the FMU at path alone, its [simulation] settings from the FMU's
    DefaultExperiment (fmi_type: None, "ModelExchange" or "CoSimulation"; step_size: s)."""
    kind = {None: "auto", "ModelExchange": "me", "CoSimulation": "cs"}[fmi_type]
    md = read_description(path, f"{path}")
    experiment = md.defaultExperiment
    t_start = _attr(experiment, "startTime", 0.0)
    t_end = _attr(experiment, "stopTime", t_start + 1.0)
    cs = kind == "cs" or (kind == "auto" and md.coSimulation is not None)
    step = step_size or _default_step(md, experiment, cs, t_end - t_start)
    diagram = Diagram(NAME, path)
    fmu = diagram.add(FMU(NAME, path=path, interface=kind, step=step))
    _connect_inputs(diagram, fmu, input_file)
    ports = {v.name: spec.name for spec in fmu.output_specs for v in spec.variables}
    ports.update({spec.name: spec.name for spec in fmu.output_specs})
    seen = set()
    for name in output_variables or ():
        if name not in ports:
            raise CosimError(f"--output-variables: '{name}' is no output of {path} "
                             f"(outputs: {', '.join(ports) or 'none'})")
        if name in seen:        # was recorded once, silently
            raise CosimError(f"--output-variables: '{name}' is given twice")
        seen.add(name)
    logged = [ports[n] for n in output_variables] if output_variables else \
        [spec.name for spec in fmu.output_specs]
    for port in dict.fromkeys(logged):
        diagram.log(f"{NAME}.{quote(port)}")
    settings = diagram.settings
    settings.t_start, settings.t_end, settings.output_interval = t_start, t_end, step
    settings.rtol = _attr(experiment, "tolerance", None) or FMPY_RTOL
    return diagram


def _default_step(md, experiment, cs, span):
    """fmpy's communication step (CS) and output interval: the FMU's fixed internal step or
    its experiment's step size (ME: 10^(round(log10 span) - 3)), doubled up to at most 1000
    steps over the span; without one (CS) fmpy's auto_interval."""
    step = (_attr(md.coSimulation, "fixedInternalStepSize", None)
            or _attr(experiment, "stepSize", None)) if cs else 10 ** (round(math.log10(span)) - 3)
    if step is None:
        return auto_interval(span)
    while span / step > 1000:
        step *= 2
    return step


def _connect_inputs(diagram, fmu, input_file):
    """Wire each input to its columns of the file, else to a Constant at its start value."""
    from_file = {}
    if input_file:
        header = _header(input_file)
        inputs = {v.name for spec in fmu.input_specs for v in spec.variables} | \
            {spec.name for spec in fmu.input_specs}
        unused = [c for c in header[1:] if c not in inputs]
        if unused:          # fmpy ignores them too; most likely a misspelt input
            log.warning("--input-file %s: column '%s' names no input of the FMU (inputs: %s): "
                        "not used", input_file, unused[0][:60], ", ".join(sorted(inputs)) or "none")
        for spec in fmu.input_specs:
            names = [v.name for v in spec.variables]
            if all(n in header for n in names):
                from_file[spec.name] = (names, spec)
            elif spec.name in header and len(names) == 1:
                from_file[spec.name] = ([spec.name], spec)
    if from_file:
        specs = [spec for _, spec in from_file.values()]
        source = registry.resolve("FromCSV")(
            "input_file", file=input_file,
            ports={f"u{k}": cols for k, (cols, _) in enumerate(from_file.values())},
            dtypes={f"u{k}": spec.dtype for k, spec in enumerate(specs)},
            hold=[f"u{k}" for k, spec in enumerate(specs)           # discrete Reals: held
                  if any(fmivars.is_discrete(v) for v in spec.variables)])
        diagram.add(source)
        for k, port in enumerate(from_file):
            diagram.connect(f"input_file.u{k}", f"{NAME}.{port}")
    constant = registry.resolve("Constant")
    for k, spec in enumerate(s for s in fmu.input_specs if s.name not in from_file):
        values = [_start(v) for v in spec.variables]
        diagram.add(constant(f"start{k}", value=values if len(values) > 1 else values[0],
                             dtype=spec.dtype))
        diagram.connect(f"start{k}.y", f"{NAME}.{spec.name}")


def _header(path):
    """The column names of the input file (a regular UTF-8 file of at most INPUT_BYTES: a FIFO
    or /dev/zero was read for ever)."""
    import csv
    text = read_text(path, INPUT_BYTES, "input file", where=f"--input-file {path}")
    return [c.strip() for c in next(csv.reader(text.splitlines()[:1]), [])]


def _start(variable):
    """A variable's start value as a number (0 when it has none; false is 0)."""
    value = variable.start
    if value is None:
        return 0
    if isinstance(value, str):
        text = value.strip().lower()
        if text in ("true", "false"):
            return int(text == "true")
        return float(text.split()[0]) if variable.type in ("Real", "Float64", "Float32") \
            else int(float(text.split()[0]))
    return value


def _attr(experiment, name, default):
    value = getattr(experiment, name, None) if experiment is not None else None
    return float(value) if value not in (None, "") else default


def bare_result(result):
    """The result with the FMU's names as columns (`fmu.x` -> `x`), as fmpy writes them."""
    prefix = NAME + "."
    columns = [c[len(prefix):] if c.startswith(prefix) else c for c in result.columns]
    units = {k[len(prefix):] if k.startswith(prefix) else k: u for k, u in result.units.items()}
    return Result(result.time, columns, result.data, units, result.info)
