"""Read an SSP 1.0 archive (.ssp) or a SystemStructure.ssd beside its resources into
cosim.ssp.model objects.  Every file is validated against the SSP schemas first; features
cosim does not simulate (signal dictionaries, parameter mappings that transform values,
connection transformations, components that are not FMUs, ...) are refused by name."""
import os
import posixpath
import zipfile
from urllib.parse import unquote, urlparse

from lxml import etree

from cosim import safexml
from cosim.archive import Archive

from .model import (FMU_TYPE, NESTED_TYPES, NS, OSP_ANNOTATION, PARAMETER_SET_TYPE, TYPES, Binding, Component,
                    Connection, Connector, Parameter, Ssd, SSPError, System, validate)

TRANSFORMATIONS = ("LinearTransformation", "BooleanMappingTransformation",
                   "IntegerMappingTransformation", "EnumerationMappingTransformation")


def open_ssp(path):
    """(Ssd, keeper) of an .ssp archive, an .ssd file beside its resources, or a Member (an
    .ssd inside an archive).  Of an archive only the files the SSD uses are unpacked, into a
    private temporary folder that lives as long as `keeper` (the Archive: close it once the
    diagram is built); every source must lie inside the archive (or the .ssd's folder)."""
    if isinstance(path, Member):
        return _read_top(path.place, path.name, str(path)), None
    path = os.fspath(path)
    if not os.path.exists(path):
        raise SSPError(f"{path}: SSP file not found")
    if not os.path.isfile(path):
        raise SSPError(f"{path}: not a regular file")
    if path.lower().endswith(".ssd"):
        place = _Folder(os.path.dirname(os.path.abspath(path)))
        return _read_top(place, os.path.basename(path), path), None
    if not zipfile.is_zipfile(path):
        raise SSPError(f"{path}: not an SSP archive (not a zip file)")
    archive = Archive(path, path, SSPError)
    try:
        if not archive.has("SystemStructure.ssd"):
            raise SSPError(f"{path}: not an SSP archive (no SystemStructure.ssd in it)")
        return _read_top(_InArchive(archive), "SystemStructure.ssd",
                         f"{path}: SystemStructure.ssd"), archive
    except BaseException:
        archive.cleanup()
        raise


def _read_top(place, name, where):
    root = place.parse(name, where)
    validate(root, "SystemStructureDescription.xsd", where)
    reader = _Reader(place, place.folder_of(name), where)
    ssd = Ssd(root.get("name"), reader.system(root.find("ssd:System", NS), None))
    experiment = root.find("ssd:DefaultExperiment", NS)
    if experiment is not None:
        ssd.start_time = _float(experiment.get("startTime"))
        ssd.stop_time = _float(experiment.get("stopTime"))
        for algorithm in experiment.iterfind(
                f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']/osp:Algorithm/"
                "osp:FixedStepAlgorithm", NS):
            ssd.step = _float(algorithm.get("baseStepSize"))
    return ssd


class Member:
    """An .ssd inside an archive, as a component's source: its own sources resolve inside the
    same archive, from its folder."""

    def __init__(self, place, name):
        self.place, self.name = place, name

    def __fspath__(self):
        return f"{self.place.archive.path}!/{self.name}"

    def __str__(self):
        return self.__fspath__()


class _InArchive:
    """Sources inside an archive: resolved to members, unpacked only when used."""

    def __init__(self, archive):
        self.archive = archive

    def folder_of(self, name):
        return posixpath.dirname(name)

    def resolve(self, reference, base, what):
        return self.archive.member(reference, base, f"{what}: source")

    def parse(self, name, where):
        return safexml.parse(self.archive.read(name, safexml.MAX_XML_BYTES), where, SSPError)

    def file(self, name):
        return self.archive.extract(name)

    def relative(self, name, base):
        return posixpath.relpath(name, base or ".")


class _Folder:
    """Sources beside an .ssd on disk: inside its folder (after resolving links)."""

    def __init__(self, folder):
        self.top = os.path.realpath(folder)

    def folder_of(self, name):
        return os.path.dirname(os.path.join(self.top, name))

    def resolve(self, reference, base, what):
        path = os.path.normpath(os.path.join(base, reference))
        real = os.path.realpath(path)
        if os.path.commonpath([real, self.top]) != self.top:
            raise SSPError(f"{what}: source '{reference}' points outside the folder of the SSD "
                           f"({self.top})")
        return path

    def parse(self, path, where):
        return safexml.read(os.path.join(self.top, path), where, SSPError)

    def file(self, path):
        return path

    def relative(self, path, base):
        return os.path.relpath(path, base)


def _float(text):
    return None if text is None else float(text)


def _local(element):
    return etree.QName(element).localname


def _parameter_set(root, where):
    out = []
    for p in root.iterfind("ssv:Parameters/ssv:Parameter", NS):
        name = p.get("name")
        value = next(iter(p.iterchildren("{%s}*" % NS["ssv"])), None)
        kind = _local(value)
        if kind not in TYPES:
            raise SSPError(f"{where}: parameter '{name}': type {kind} is not supported "
                           f"(Real, Integer, Boolean and String are)")
        text = value.get("value")
        typed = {"Real": float, "Integer": int, "Boolean": lambda s: s in ("true", "1"),
                 "String": str}[kind](text)
        out.append(Parameter(name, kind, typed, value.get("unit")))
    return out


class _Reader:
    def __init__(self, place, base, where):
        self.place, self.base, self.where = place, base, where

    def _at(self, element, what):
        return f"{self.where}:{element.sourceline}: {what}"

    def source(self, element, attribute, what):
        """The file a relative source URI names, inside the archive (or the SSD's folder)."""
        uri = element.get(attribute)
        if "?" in uri or "#" in uri:            # urlparse drops an empty one: 'x.fmu?' is x.fmu
            raise SSPError(self._at(element, f"{what}: source '{uri}': a query or fragment is not "
                                             f"supported (a source names a file; a ? or # in its "
                                             f"name is written %3F, %23)"))
        parsed = urlparse(uri)
        if parsed.scheme or parsed.netloc or parsed.fragment or uri.startswith("/"):
            raise SSPError(self._at(element, f"{what}: source '{uri}' is not supported "
                                             f"(only relative paths inside the SSP are)"))
        return self.place.resolve(unquote(parsed.path), self.base, self._at(element, what))

    def document(self, element, attribute, what, schema_name):
        """(root, label) of the XML document (.ssv, .ssm) a source names, validated."""
        name = self.source(element, attribute, what)
        label = f"{self.where} -> {self.place.relative(name, self.base)}"
        root = self.place.parse(name, label)
        validate(root, schema_name, label)
        return root, label

    def system(self, element, path):
        """path: the dotted names of the enclosing systems, None for the root system."""
        name = element.get("name")
        full = name if path is None else path + name
        inner = "" if path is None else full + "."
        what = f"system '{full}'"
        for kind in ("SignalDictionaries", "Elements/ssd:SignalDictionaryReference"):
            found = element.find(f"ssd:{kind}", NS)
            if found is not None:
                raise SSPError(self._at(found, f"{what}: signal dictionaries are not supported "
                                               f"(found {_local(found)})"))
        system = System(name, self.connectors(element, what), bindings=self.bindings(element, what))
        elements = element.find("ssd:Elements", NS)
        for child in (elements if elements is not None else ()):
            if not isinstance(child.tag, str):
                continue
            if _local(child) == "System":
                system.elements.append(self.system(child, inner))
            else:
                system.elements.append(self.component(child, inner))
        for c in element.iterfind("ssd:Connections/ssd:Connection", NS):
            connection = Connection(c.get("startElement"), c.get("startConnector"),
                                    c.get("endElement"), c.get("endConnector"))
            for t in c:
                if isinstance(t.tag, str) and _local(t) in TRANSFORMATIONS:
                    raise SSPError(self._at(c, f"{what}: connection {connection}: "
                                               f"{_local(t)} is not supported"))
            system.connections.append(connection)
        return system

    def component(self, element, path):
        name = element.get("name")
        what = f"component '{path}{name}'"
        kind = element.get("type", FMU_TYPE)
        if kind != FMU_TYPE and kind not in NESTED_TYPES:
            raise SSPError(self._at(element, f"{what}: type '{kind}' is not supported (FMUs, "
                                             f"{FMU_TYPE}, and {', '.join(NESTED_TYPES)} are)"))
        source = self.source(element, "source", what)
        if isinstance(self.place, _InArchive) and kind == NESTED_TYPES[1]:
            source = Member(self.place, source)            # its sources resolve in this archive
        else:
            source = self.place.file(source)
        return Component(name, source, element.get("implementation", "any"),
                         self.connectors(element, what), self.bindings(element, what), kind)

    def connectors(self, element, what):
        out = []
        for c in element.iterfind("ssd:Connectors/ssd:Connector", NS):
            name, kind = c.get("name"), c.get("kind")
            if kind == "inout":
                raise SSPError(self._at(c, f"{what}: connector '{name}': kind inout is not "
                                           f"supported"))
            type_element = next((t for t in c if isinstance(t.tag, str)
                                 and etree.QName(t).namespace == NS["ssc"]), None)
            kind_of_type = None if type_element is None else _local(type_element)
            if kind_of_type is not None and kind_of_type not in TYPES:
                raise SSPError(self._at(c, f"{what}: connector '{name}': type {kind_of_type} is "
                                           f"not supported (Real, Integer, Boolean, String are)"))
            unit = type_element.get("unit") if kind_of_type == "Real" else None
            out.append(Connector(name, kind, kind_of_type, unit))
        return out

    def bindings(self, element, what):
        out = []
        for b in element.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            kind = b.get("type", PARAMETER_SET_TYPE)
            if kind != PARAMETER_SET_TYPE:
                raise SSPError(self._at(b, f"{what}: parameter binding of type '{kind}' is not "
                                           f"supported ({PARAMETER_SET_TYPE} is)"))
            if b.get("sourceBase", "SSD") != "SSD":
                raise SSPError(self._at(b, f"{what}: parameter binding with sourceBase="
                                           f"'{b.get('sourceBase')}' is not supported"))
            if b.get("source") is not None:
                root, label = self.document(b, "source", what, "SystemStructureParameterValues.xsd")
                parameters = _parameter_set(root, label)
            else:
                inline = b.find("ssd:ParameterValues/ssv:ParameterSet", NS)
                if inline is None:
                    raise SSPError(self._at(b, f"{what}: parameter binding without a source or "
                                               f"an inline ssv:ParameterSet"))
                validate(etree.ElementTree(_copy(inline)).getroot(),
                         "SystemStructureParameterValues.xsd", self.where)
                parameters = _parameter_set(inline, self.where)
            out.append(Binding(parameters, b.get("prefix", ""), self.renames(b, what)))
        return out

    def renames(self, binding, what):
        mapping = binding.find("ssd:ParameterMapping", NS)
        if mapping is None:
            return {}
        if mapping.get("source") is not None:
            root, label = self.document(mapping, "source", what, "SystemStructureParameterMapping.xsd")
        else:
            root = mapping.find("ssm:ParameterMapping", NS)
            label = self.where
            if root is None:
                return {}
        renames = {}
        for entry in root.iterfind("ssm:MappingEntry", NS):
            for t in entry:
                if isinstance(t.tag, str) and _local(t) in TRANSFORMATIONS:
                    raise SSPError(f"{label}:{entry.sourceline}: {what}: parameter mapping "
                                   f"'{entry.get('source')}' -> '{entry.get('target')}': "
                                   f"{_local(t)} is not supported (only renaming entries are)")
            renames[entry.get("source")] = entry.get("target")
        return renames


def _copy(element):
    """A standalone copy of an inline element (validated as the root of its own file)."""
    return etree.fromstring(etree.tostring(element), safexml.parser())

