"""Export a model given in C (a `CModel`) as a native FMU, FMI 2.0 or 3.0, Model Exchange,
Co-Simulation or both.

The FMU holds modelDescription.xml, the shared library compiled with gcc against the FMI
headers that fmpy ships (binaries/linux64 for FMI 2, binaries/x86_64-linux for FMI 3) and
all C sources (sources/, with buildDescription.xml for FMI 3) so that other platforms
can build it.  The C wrappers are in fmus/templates/.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from xml.sax.saxutils import quoteattr

import cosim_fmus
from cosim import __version__, units
from cosim.errors import UnitError
from cosim.fmi.cmodel import C_FUNCTIONS, CModel, scalar_names
from cosim.fmi.cnames import c_comment, c_string
from cosim.fmi.errors import ExportError
from cosim.outfiles import check_target, written

TEMPLATES = Path(cosim_fmus.__file__).resolve().parent / "templates"
TEMPLATE_SOURCES = ("instance.c", "solver.c", "directional.c")
TEMPLATE_HEADERS = ("instance.h", "solver.h")
INTERFACES = ("me", "cs", "both")
GENERATION_TOOL = f"cosim {__version__} export-fmu"


# ---------------------------------------------------------------- units

# FMI BaseUnit attributes in the order of cosim.units.DIMENSIONS
_DIMENSIONS = ("m", "kg", "s", "A", "K", "rad", "mol", "cd")
_FMI_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def base_unit(unit: str) -> tuple[float, dict[str, int]]:
    """SI factor and base-unit exponents of a Modelica unit string,
    e.g. "N.m/rad" -> (1.0, {"kg": 1, "m": 2, "s": -2, "rad": -1}); a parenthesised
    denominator "N.m/(rad.s)" is read as in Modelica."""
    try:
        scale, dims = units.parse(unit)
    except UnitError as exc:
        raise ExportError(f"cannot export unit: {exc}") from None
    return scale, {name: e for name, e in zip(_DIMENSIONS, dims) if e}


def _unit_definitions(unit_names: list[str]) -> str:
    lines = ["  <UnitDefinitions>"]
    for unit in unit_names:
        factor, dims = base_unit(unit)
        attributes = " ".join(f'{name}="{dims[name]}"' for name in _FMI_ORDER if name in dims)
        if factor != 1.0:
            attributes += f' factor="{factor!r}"'
        lines.append(f"    <Unit name={quoteattr(unit)}><BaseUnit {attributes}/></Unit>")
    lines.append("  </UnitDefinitions>")
    return "\n".join(lines)


# ---------------------------------------------------------------- variables

@dataclass
class Variable:
    """One scalar FMU variable; vr doubles as the index into the C instance's arrays."""
    name: str
    vr: int
    kind: str   # time, input, output, parameter, state, derivative, indicator, integer, mode
    causality: str
    variability: str
    initial: str | None
    description: str = ""
    unit: str | None = None
    start: float | int | None = None
    derivative_of: int | None = None   # vr of the state
    minimum: int | None = None
    maximum: int | None = None


def _unit(unit: str) -> str | None:
    return None if unit in ("", "1") else unit


@dataclass(frozen=True)
class Layout:
    """First value reference of each block of the C instance's real array; integers follow."""
    nu: int
    ny: int
    nrp: int
    nx: int
    nz: int
    nip: int
    nmodes: int = 0
    nd: int = 0

    @property
    def u(self): return 1
    @property
    def y(self): return self.u + self.nu
    @property
    def rp(self): return self.y + self.ny
    @property
    def d(self): return self.rp + self.nrp
    @property
    def x(self): return self.d + self.nd
    @property
    def dx(self): return self.x + self.nx
    @property
    def z(self): return self.dx + self.nx
    @property
    def ip(self): return self.z + self.nz


def layout(model: CModel) -> Layout:
    return Layout(sum(s.size for s in model.inputs), sum(s.size for s in model.outputs),
                  sum(p.size for p in model.real_parameters), len(model.states), model.n_event_indicators,
                  len(model.integer_parameters), len(model.modes), len(model.discrete_states))


def variables(model: CModel) -> list[Variable]:
    """All FMU variables of the model, each with its value reference in the C layout.

    An output scalar named like a state is that state variable with causality "output"
    (its slot in y is computed but not exposed)."""
    lay = layout(model)
    out = [Variable("time", 0, "time", "independent", "continuous", None, "simulation time", "s")]
    states = set(model.states)
    output_units = {}

    vr = lay.u
    for sig in model.inputs:
        for name in scalar_names(sig):
            out.append(Variable(name, vr, "input", "input", "continuous", None, sig.description,
                                _unit(sig.unit), float(sig.start)))
            vr += 1
    state_descriptions = {}
    for sig in model.outputs:
        for name in scalar_names(sig):
            output_units[name] = _unit(sig.unit)
            if name in states:
                state_descriptions[name] = sig.description
            else:
                out.append(Variable(name, vr, "output", "output", "continuous", "calculated", sig.description,
                                    _unit(sig.unit)))
            vr += 1
    for par in model.real_parameters:
        for name, value in zip(scalar_names(par), par.values):
            if not math.isfinite(value):
                raise ExportError(f"{model.name}: parameter {name} = {value} is not finite")
            out.append(Variable(name, vr, "parameter", "parameter", "tunable" if par.tunable else "fixed", "exact",
                                par.description,
                                _unit(par.unit), value))
            vr += 1
    for i, name in enumerate(model.discrete_states):
        out.append(Variable(name, lay.d + i, "discrete", "local", "discrete", "calculated",
                            f"discrete state {name} (set at time events)"))
    for i, name in enumerate(model.states):
        causality = "output" if name in state_descriptions else "local"
        out.append(Variable(name, lay.x + i, "state", causality, "continuous", "calculated",
                            state_descriptions.get(name, f"state {name}"), output_units.get(name)))
    for i, name in enumerate(model.states):
        out.append(Variable(f"der({name})", lay.dx + i, "derivative", "local", "continuous", "calculated",
                            f"derivative of {name}", _derivative_unit(output_units.get(name)),
                            derivative_of=lay.x + i))
    for i in range(model.n_event_indicators):
        out.append(Variable(f"z[{i + 1}]", lay.z + i, "indicator", "local", "continuous", "calculated",
                            f"event indicator {i + 1}"))
    for i, par in enumerate(model.integer_parameters):
        meaning = ", ".join(f"{v}: {m}" for v, m in sorted(par.allowed.items()))
        description = f"{par.description} ({meaning})" if meaning else par.description
        out.append(Variable(par.name, lay.ip + i, "integer", "parameter", "fixed", "exact", description,
                            start=int(par.value), minimum=min(par.allowed) if par.allowed else None,
                            maximum=max(par.allowed) if par.allowed else None))
    for i, name in enumerate(model.modes):
        out.append(Variable(name, lay.ip + lay.nip + i, "mode", "local", "discrete", "calculated",
                            f"mode {name} (set at events)"))
    names = [v.name for v in out]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ExportError(f"{model.name}: variable names used twice: {', '.join(duplicates)}")
    return out


def _derivative_unit(unit: str | None) -> str | None:
    """Unit of the time derivative of a quantity in `unit` (None: unknown)."""
    if unit is None:
        return None
    numerator, _, denominator = unit.partition("/")
    if not denominator:
        return f"{unit}/s"
    if re.fullmatch(r"s\d*", denominator):
        return f"{numerator}/s{int(denominator[1:] or 1) + 1}"
    return f"{numerator}/({denominator.strip('()')}.s)"


@dataclass
class Structure:
    """ModelStructure: (unknown vr, dependency vrs) for outputs, derivatives, initial unknowns, indicators."""
    outputs: list[tuple[int, list[int]]]
    derivatives: list[tuple[int, list[int]]]
    initial_unknowns: list[tuple[int, list[int]]]
    event_indicators: list[tuple[int, list[int]]]


def structure(model: CModel, variables_: list[Variable]) -> Structure:
    """Dependencies: outputs as the CModel declares (default all states and inputs), derivatives
    and event indicators on all states and inputs; at initialization every unknown depends on
    all parameters (the initial state is computed from them) and on the inputs it depends on."""
    by_name = {v.name: v for v in variables_}
    of = lambda kind: [v.vr for v in variables_ if v.kind == kind]
    states, inputs = of("state"), of("input")
    params = of("parameter") + of("integer")
    outputs = []
    for sig in model.outputs:
        if sig.depends_on is not None:
            unknown = [n for n in sig.depends_on if n not in by_name or by_name[n].kind not in ("state", "input")]
            if unknown:
                raise ExportError(f"{model.name}: output {sig.name} depends on {unknown[0]!r}, "
                                  "which is neither a state nor an input")
        for name in scalar_names(sig):
            v = by_name[name]
            if v.kind == "state":
                deps = [v.vr]
            elif sig.depends_on is None:
                deps = states + inputs
            else:
                deps = sorted(by_name[n].vr for n in sig.depends_on)
            outputs.append((v.vr, deps))
    derivatives = [(vr, states + inputs) for vr in of("derivative")]
    indicators = [(vr, states + inputs) for vr in of("indicator")]
    initial = {vr: sorted(params + [d for d in deps if d in inputs]) for vr, deps in outputs}
    initial.update({vr: params for vr in states})
    initial.update({vr: sorted(params + inputs) for vr in of("derivative")})
    ordered = lambda unknowns: sorted((vr, sorted(deps)) for vr, deps in unknowns)
    return Structure(ordered(outputs), ordered(derivatives), ordered(initial.items()), ordered(indicators))


# ---------------------------------------------------------------- modelDescription.xml

def _attrs(**kw) -> str:
    return "".join(f" {k}={quoteattr(str(v))}" for k, v in kw.items() if v is not None and v != "")


def _number(value) -> str:
    return repr(float(value)) if isinstance(value, float) else str(value)


def _units_used(variables_: list[Variable]) -> list[str]:
    return sorted({v.unit for v in variables_ if v.unit})


LOG_CATEGORIES = {"logEvents": "events: mode changes", "logInfo": "at instantiation: where the directional "
                  "derivatives come from (exact partials or differences)", "logStatusWarning": "warnings",
                  "logStatusError": "errors (always reported)"}


def _log_categories() -> str:
    items = "".join(f"\n    <Category name={quoteattr(n)} description={quoteattr(d)}/>" for n, d in LOG_CATEGORIES.items())
    return f"  <LogCategories>{items}\n  </LogCategories>"


def _default_experiment(model: CModel) -> str:
    e = model.default_experiment
    attributes = _attrs(startTime=repr(float(e.start)), stopTime=repr(float(e.stop)),
                        tolerance=repr(float(e.tolerance)), stepSize=repr(float(e.step)))
    return f"  <DefaultExperiment{attributes}/>"


def _description(model: CModel) -> str:
    """The model's description and where its directional derivatives come from."""
    how = "exact partials" if model.jacobian else "central differences of the model's C functions"
    return f"{model.description}; directional derivatives: {how}"


def model_description_fmi2(model: CModel, guid: str, interface: str, sources: list[str]) -> str:
    """modelDescription.xml of an FMI 2.0 FMU.  The independent variable is left out (FMI 2
    makes it optional: time, in s): the standard allows it no start value, and the FMI
    Library (libcosim's, OMSimulator's) refuses it without one."""
    vs = [v for v in variables(model) if v.kind != "time"]
    st = structure(model, vs)
    idx = {v.vr: i + 1 for i, v in enumerate(vs)}
    files = "".join(f'<File name={quoteattr(s)}/>' for s in sources)
    state_fmu = 'canGetAndSetFMUstate="true" canSerializeFMUstate="true"'
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0"{_attrs(modelName=model.name, guid=guid, description=_description(model), generationTool=GENERATION_TOOL, generationDateAndTime=_now())}'
             f' variableNamingConvention="structured" numberOfEventIndicators="{model.n_event_indicators}">']
    if interface in ("me", "both"):
        lines.append(f'  <ModelExchange modelIdentifier="{model.name}" {state_fmu} '
                     'completedIntegratorStepNotNeeded="true" providesDirectionalDerivative="true">'
                     f'<SourceFiles>{files}</SourceFiles></ModelExchange>')
    if interface in ("cs", "both"):
        lines.append(f'  <CoSimulation modelIdentifier="{model.name}" {state_fmu} '
                     'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="true" '
                     'maxOutputDerivativeOrder="1" providesDirectionalDerivative="true">'
                     f'<SourceFiles>{files}</SourceFiles></CoSimulation>')
    if _units_used(vs):
        lines.append(_unit_definitions(_units_used(vs)))
    lines.append(_log_categories())
    lines.append(_default_experiment(model))
    lines.append("  <ModelVariables>")
    for v in vs:
        lines.append(f"    <!-- {idx[v.vr]} -->")
        head = _attrs(name=v.name, valueReference=v.vr, description=v.description, causality=v.causality,
                      variability=v.variability, initial=v.initial)
        if v.kind in ("integer", "mode"):
            body = f"<Integer{_attrs(start=v.start, min=v.minimum, max=v.maximum)}/>"
        else:
            start = None if v.start is None else _number(float(v.start))
            derivative = None if v.derivative_of is None else idx[v.derivative_of]
            body = f"<Real{_attrs(start=start, unit=v.unit, derivative=derivative)}/>"
        lines.append(f"    <ScalarVariable{head}>{body}</ScalarVariable>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    for tag, unknowns in (("Outputs", st.outputs), ("Derivatives", st.derivatives),
                          ("InitialUnknowns", st.initial_unknowns)):
        if unknowns:
            lines.append(f"    <{tag}>")
            lines += [f'      <Unknown index="{idx[vr]}" dependencies="{" ".join(str(idx[d]) for d in deps)}"/>'
                      for vr, deps in unknowns]
            lines.append(f"    </{tag}>")
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def model_description_fmi3(model: CModel, token: str, interface: str) -> str:
    """modelDescription.xml of an FMI 3.0 FMU."""
    vs = variables(model)
    st = structure(model, vs)
    state_fmu = 'canGetAndSetFMUState="true" canSerializeFMUState="true"'
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="3.0"{_attrs(modelName=model.name, instantiationToken=token, description=_description(model), generationTool=GENERATION_TOOL, generationDateAndTime=_now())}'
             ' variableNamingConvention="structured">']
    if interface in ("me", "both"):
        lines.append(f'  <ModelExchange modelIdentifier="{model.name}" {state_fmu} '
                     'needsCompletedIntegratorStep="false" providesDirectionalDerivatives="true"/>')
    if interface in ("cs", "both"):
        lines.append(f'  <CoSimulation modelIdentifier="{model.name}" {state_fmu} '
                     'canHandleVariableCommunicationStepSize="true" hasEventMode="false" '
                     'providesIntermediateUpdate="true" providesDirectionalDerivatives="true"/>')
    if _units_used(vs):
        lines.append(_unit_definitions(_units_used(vs)))
    lines.append(_log_categories())
    lines.append(_default_experiment(model))
    lines.append("  <ModelVariables>")
    for v in vs:
        common = _attrs(name=v.name, valueReference=v.vr, description=v.description, causality=v.causality,
                        variability=v.variability, initial=v.initial)
        if v.kind in ("integer", "mode"):
            lines.append(f"    <Int32{common}{_attrs(min=v.minimum, max=v.maximum, start=v.start)}/>")
        else:
            start = None if v.start is None else _number(float(v.start))
            intermediate = "true" if v.kind == "input" and interface in ("cs", "both") else None
            lines.append(f"    <Float64{common}{_attrs(unit=v.unit, start=start, derivative=v.derivative_of, intermediateUpdate=intermediate)}/>")
    lines.append("  </ModelVariables>")
    lines.append("  <ModelStructure>")
    for tag, unknowns in (("Output", st.outputs), ("ContinuousStateDerivative", st.derivatives),
                          ("InitialUnknown", st.initial_unknowns), ("EventIndicator", st.event_indicators)):
        lines += [f'    <{tag} valueReference="{vr}" dependencies="{" ".join(map(str, deps))}"/>'
                  for vr, deps in unknowns]
    lines.append("  </ModelStructure>")
    lines.append("</fmiModelDescription>")
    return "\n".join(lines) + "\n"


def build_description_fmi3(model: CModel, sources: list[str]) -> str:
    """sources/buildDescription.xml of an FMI 3.0 FMU."""
    files = "\n".join(f'      <SourceFile name={quoteattr(s)}/>' for s in sources)
    return ('<?xml version="1.0" encoding="UTF-8"?>\n<fmiBuildDescription fmiVersion="3.0">\n'
            f'  <BuildConfiguration modelIdentifier="{model.name}">\n'
            f'    <SourceFileSet language="C99">\n{files}\n    </SourceFileSet>\n'
            '    <Library name="m"/>\n'
            '  </BuildConfiguration>\n</fmiBuildDescription>\n')


def _now() -> str:
    return datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


# ---------------------------------------------------------------- C side

def _c_array(ctype: str, name: str, values: list, fmt) -> str:
    items = ", ".join(fmt(v) for v in values) if values else "0"
    return f"static const {ctype} {name}[{max(len(values), 1)}] = {{{items}}};"


def model_config_h(model: CModel, guid: str, interface: str) -> str:
    """The generated C header with sizes, value-reference layout and start values."""
    vs = variables(model)
    lay = layout(model)
    allowed = []
    for i, par in enumerate(model.integer_parameters):
        if par.allowed:
            allowed.append(f"    case {i}: return " + " || ".join(f"value == {v}" for v in sorted(par.allowed)) + ";")
    fmt = lambda v: repr(float(v))
    return "\n".join([
        "/* Generated by cosim.fmi.export: do not edit. */",
        "#ifndef MODEL_CONFIG_H", "#define MODEL_CONFIG_H", "",
        f"#define MODEL_NAME {c_string(model.name)}",
        f"#define MODEL_GUID {c_string(guid)}",
        f"#define PROVIDES_ME {int(interface in ('me', 'both'))}",
        f"#define PROVIDES_CS {int(interface in ('cs', 'both'))}",
        f"#define DEFAULT_TOLERANCE {model.default_experiment.tolerance!r}",
        f"#define NU {lay.nu}", f"#define NY {lay.ny}", f"#define NRP {lay.nrp}", f"#define NX {lay.nx}",
        f"#define NZ {lay.nz}", f"#define NIP {lay.nip}", f"#define NMODES {lay.nmodes}",
        f"#define ND {lay.nd}", f"#define TIME_EVENTS {int(model.time_events)}",
        f"#define HAS_JACOBIAN {int(model.jacobian)}",
        "#define VR_TIME 0", f"#define VR_U {lay.u}", f"#define VR_Y {lay.y}", f"#define VR_RP {lay.rp}",
        f"#define VR_X {lay.x}", f"#define VR_DX {lay.dx}", f"#define VR_Z {lay.z}",
        f"#define N_REAL_VR {lay.ip}", f"#define VR_IP {lay.ip}", "",
        _c_array("double", "U_START", [v.start for v in vs if v.kind == "input"], fmt),
        _c_array("double", "RP_START", [v.start for v in vs if v.kind == "parameter"], fmt),
        _c_array("int", "RP_TUNABLE", [int(v.variability == "tunable") for v in vs if v.kind == "parameter"], str),
        _c_array("int", "IP_START", [v.start for v in vs if v.kind == "integer"], str),
        _c_array("char *const", "IP_NAMES", [v.name for v in vs if v.kind == "integer"], c_string),
        _c_array("char *const", "STATE_NAMES", list(model.states), c_string),
        "",
        "static int integer_parameter_allowed(int index, int value) {",
        "    (void)value;",
        "    switch (index) {", *allowed, "    default: return 1;", "    }", "}",
        "", "#endif", ""])


def model_h(model: CModel) -> str:
    """model.h: the four functions a CModel's sources implement, and the model's include text."""
    args = {
        "model_initial_state": "const double *rp, const int *ip, double *x0",
        "model_derivatives": "double t, const double *x, const double *u, const double *rp, const int *ip, double *dx",
        "model_outputs": "double t, const double *x, const double *u, const double *rp, const int *ip, double *y",
        "model_event_indicators": "double t, const double *x, const double *u, const double *rp, const int *ip, double *z",
        "model_event": "double t, double *x, const double *u, const double *rp, int *ip",
        "model_time_event": "double t, int initial, double *x, const double *u, double *rp, int *ip",
        "model_jacobian": "double t, const double *x, const double *u, const double *rp, const int *ip, double *J",
    }
    result = {"model_event": "int", "model_time_event": "double"}
    names = [n for n in C_FUNCTIONS if (n != "model_time_event" or model.time_events)
             and (n != "model_jacobian" or model.jacobian)]
    decls = "\n".join(f"{result.get(name, 'void')} {name}({args[name]});" for name in names)
    return (f"/* Generated by cosim.fmi.export: the model functions of {c_comment(model.name)}. */\n"
            "#ifndef MODEL_H\n#define MODEL_H\n\n"
            f"{model.include}\n\n{decls}\n\n#endif\n")


def _source_files(model: CModel, fmi_version: int, guid: str, interface: str) -> dict[str, str]:
    """Every file of sources/: templates, FMI headers, generated headers, the model's sources."""
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    prefix = f"fmi{fmi_version}"
    files = {name: (TEMPLATES / name).read_text() for name in (f"{prefix}.c", *TEMPLATE_SOURCES, *TEMPLATE_HEADERS)}
    for header in sorted(headers.glob(f"{prefix}*.h")):
        files[header.name] = header.read_text()
    files["model_config.h"] = model_config_h(model, guid, interface)
    files["model.h"] = model_h(model)
    for name, text in model.c_sources:
        if name in files or "/" in name or "\\" in name:
            raise ExportError(f"{model.name}: source file name {name!r} clashes with the exporter's or has a path")
        files[name] = text
    return files


def _compile(model: CModel, source_dir: Path, sources: list[str], library: Path) -> None:
    gcc = shutil.which("gcc")
    if gcc is None:
        raise ExportError(f"cannot build FMU {model.name}: gcc not found on PATH")
    command = [gcc, "-shared", "-fPIC", "-O2", "-std=c99", "-fvisibility=hidden", "-I", str(source_dir),
               *[str(source_dir / s) for s in sources], "-o", str(library), "-lm", "-Wl,--no-undefined"]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        raise ExportError(f"gcc failed to build FMU {model.name}: {_first_error(result.stderr, source_dir)}")


def _first_error(stderr: str, source_dir: Path) -> str:
    """gcc's first error line, with the build directory taken out of file names."""
    lines = [line.replace(str(source_dir) + os.sep, "") for line in stderr.splitlines()]
    for line in lines:
        if "undefined reference" in line:
            return "link error: " + line[line.index("undefined reference"):]
        if "error:" in line and not line.startswith("collect2"):
            return line
    return lines[0] if lines else "no message"


def export_fmu(model: CModel, out: str | os.PathLike, fmi_version: int = 2, interface: str = "both") -> Path:
    """Build the FMU of `model` at `out` (FMI 2 or 3; interface "me", "cs" or "both"); returns its path."""
    if fmi_version not in (2, 3):
        raise ExportError(f"FMI version {fmi_version} not supported (use 2 or 3)")
    if interface not in INTERFACES:
        raise ExportError(f"interface {interface!r} not supported (use me, cs or both)")
    if not (sys.platform.startswith("linux") and os.uname().machine == "x86_64"):
        raise ExportError("FMU export builds binaries for x86_64 Linux only")
    digest = hashlib.sha256(repr((model, fmi_version, interface)).encode()).digest()
    guid = "{" + str(uuid.UUID(bytes=digest[:16])) + "}"
    files = _source_files(model, fmi_version, guid, interface)
    sources = [f"fmi{fmi_version}.c", *TEMPLATE_SOURCES, *[n for n, _ in model.c_sources if n.endswith(".c")]]
    if fmi_version == 2:
        description = model_description_fmi2(model, guid, interface, sources)
        platform = "linux64"
    else:
        description = model_description_fmi3(model, guid, interface)
        files["buildDescription.xml"] = build_description_fmi3(model, sources)
        platform = "x86_64-linux"
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    check_target(out, "FMU file")                 # before gcc runs: refused at once
    with tempfile.TemporaryDirectory(prefix=f"fmu_{model.name}_") as tmp:
        source_dir = Path(tmp) / "sources"
        source_dir.mkdir()
        for name, text in files.items():
            (source_dir / name).write_text(text)
        library = Path(tmp) / f"{model.name}.so"
        _compile(model, source_dir, sources, library)
        with written(out, "FMU file") as partial, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as fmu:
            fmu.writestr("modelDescription.xml", description)
            fmu.write(library, f"binaries/{platform}/{model.name}.so")
            for name in sorted(files):
                fmu.writestr(f"sources/{name}", files[name])
    return out


def find_block(diagram, name: str):
    """The block `name` of a diagram ("sub/inner" inside subsystems), or None."""
    *path, leaf = name.split("/")
    for part in path:
        sub = diagram.blocks.get(part)
        diagram = getattr(sub, "diagram", None)
        if diagram is None:
            return None
    return diagram.blocks.get(leaf)


def block_c_model(block, block_name: str, where: str = "") -> CModel:
    """The CModel of a block, or a clear error when the block cannot give C code of itself;
    `where` (e.g. the diagram file) prefixes the messages."""
    prefix = f"{where}: " if where else ""
    if block is None:
        raise ExportError(f"{prefix}no block named {block_name!r} in the diagram")
    c_model = getattr(block, "c_model", None)
    if c_model is None:
        raise ExportError(f"{prefix}block {block_name!r} ({type(block).__name__}) cannot be exported: "
                          "it gives no C code (no c_model method)")
    model = c_model()
    if not isinstance(model, CModel):
        raise ExportError(f"{prefix}block {block_name!r}: c_model() returned {type(model).__name__}, not a CModel")
    return model


def export_blocks(diagram, blocks, out, fmi="2", interface="both") -> Path:
    """Export blocks of a loaded diagram as one FMU at `out` (cosim.fmi.compose): `blocks` is a
    list of block names ("sub/inner" inside subsystems; one subsystem's name: that subsystem
    with its declared interface) or None for the whole diagram; fmi "2" or "3"; interface
    "me", "cs" or "both". The model is named after the file. Returns the FMU's path."""
    from cosim.fmi.compose import compose

    name = re.sub(r"\W", "_", Path(out).stem, flags=re.ASCII)
    name = name if name[:1].isalpha() else "m_" + name
    return export_fmu(compose(diagram, blocks, name), out, int(fmi), interface)
