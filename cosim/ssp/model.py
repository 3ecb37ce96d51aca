"""The parts of an SSP 1.0 system structure that cosim reads and writes, and schema validation
against the standard's XML schemas (the copies that fmpy ships in fmpy/ssp/schema)."""
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from cosim.errors import CosimError

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
FMU_TYPE = "application/x-fmu-sharedlibrary"
NESTED_TYPES = ("application/x-ssp-package", "application/x-ssp-definition")   # .ssp, .ssd
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
OSP_ANNOTATION = "com.opensimulationplatform"     # libcosim's step size (osp:FixedStepAlgorithm)
TYPES = ("Real", "Integer", "Boolean", "String")  # connector and parameter types cosim handles


def ssp_type(fmi_type):
    """The SSP type (Real, Integer, Boolean, String) of an FMI 2/3 variable type, else None."""
    if fmi_type in ("Real", "Float64", "Float32"):
        return "Real"
    if fmi_type == "Enumeration" or fmi_type.startswith(("Int", "UInt")):
        return "Integer"
    return fmi_type if fmi_type in ("Boolean", "String") else None


class SSPError(CosimError):
    """An SSP archive cosim cannot read or write (one line naming the file and element)."""


@dataclass
class Connector:
    """A connector: kind input, output, parameter or calculatedParameter; type Real, Integer,
    Boolean or String (None when the SSD leaves it to the FMU); unit of a Real."""
    name: str
    kind: str
    type: str | None = "Real"
    unit: str | None = None


@dataclass
class Parameter:
    """One value of a parameter set: type Real/Integer/Boolean/String, a Python value."""
    name: str
    type: str
    value: float | int | bool | str
    unit: str | None = None


@dataclass
class Binding:
    """A parameter binding: its values, the prefix put before every name, and the renames of
    an identity parameter mapping (name in the set -> name of the variable); source: the .ssv
    file in the archive (None: the values are inline)."""
    parameters: list[Parameter]
    prefix: str = ""
    renames: dict[str, str] = field(default_factory=dict)
    source: str | None = None

    def values(self):
        """{full name: Parameter} with the renames and the prefix applied."""
        return {self.prefix + self.renames.get(p.name, p.name): p for p in self.parameters}


@dataclass
class Component:
    """A component: an FMU (implementation any, ModelExchange or CoSimulation), or another
    SSP (.ssp) or SSD (.ssd) whose root system it instantiates (type one of NESTED_TYPES)."""
    name: str
    source: str
    implementation: str = "any"
    connectors: list[Connector] = field(default_factory=list)
    bindings: list[Binding] = field(default_factory=list)
    type: str = FMU_TYPE


@dataclass
class Connection:
    """A connection; an element None is the enclosing system itself."""
    start_element: str | None
    start_connector: str
    end_element: str | None
    end_connector: str

    def __str__(self):
        start = f"{self.start_element}.{self.start_connector}" if self.start_element else self.start_connector
        end = f"{self.end_element}.{self.end_connector}" if self.end_element else self.end_connector
        return f"{start} -> {end}"


@dataclass
class System:
    name: str
    connectors: list[Connector] = field(default_factory=list)
    elements: list = field(default_factory=list)            # Component and System
    connections: list[Connection] = field(default_factory=list)
    bindings: list[Binding] = field(default_factory=list)


@dataclass
class Ssd:
    """A SystemStructureDescription: the root system and the default experiment (s); step is
    libcosim's fixed master step from the OSP annotation, None if absent."""
    name: str
    system: System
    start_time: float | None = None
    stop_time: float | None = None
    step: float | None = None


@lru_cache(maxsize=None)
def schema(name):
    """The lxml XMLSchema of one SSP 1.0 schema file, e.g. 'SystemStructureDescription.xsd'."""
    import fmpy.ssp
    from lxml import etree
    return etree.XMLSchema(file=str(Path(fmpy.ssp.__file__).parent / "schema" / name))


def validate(root, schema_name, where):
    """Raise SSPError with the first schema violation of an lxml element tree."""
    checker = schema(schema_name)
    if not checker.validate(root):
        entry = checker.error_log[0]
        line = f":{entry.line}" if entry.line else ""
        raise SSPError(f"{where}{line}: does not follow the SSP 1.0 schema ({schema_name}): "
                       f"{entry.message}")
