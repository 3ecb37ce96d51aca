"""The one XML parser set-up of cosim, for every document it reads (modelDescription.xml,
SSD, SSV, SSM): no entities resolved, no DTD loaded, no network, no XInclude, lxml's limits
against blow-ups kept (huge_tree off), and a size bound read before parsing.

A document with a DOCTYPE is refused: FMI and SSP documents have none, and an internal DTD
is where entity tricks (external, parameter, billion laughs) live.
"""
from lxml import etree

from cosim import infiles
from cosim.errors import CosimError

MAX_XML_BYTES = 64 * 2**20          # 64 MiB: one document
XINCLUDE = "http://www.w3.org/2001/XInclude"


class XMLError(CosimError):
    """An XML document cosim does not read (one line naming it)."""


def parser():
    """A fresh lxml parser with the safe settings (lxml parsers are not thread-safe)."""
    return etree.XMLParser(resolve_entities=False, no_network=True, load_dtd=False,
                           dtd_validation=False, huge_tree=False, remove_pis=True)


def parse(data, where, error=XMLError):
    """The root element of the XML bytes `data`; `where` names the document in messages."""
    if len(data) > MAX_XML_BYTES:
        raise error(f"{where}: the document is larger than {MAX_XML_BYTES // 2**20} MiB")
    try:
        root = etree.fromstring(data, parser())
    except etree.XMLSyntaxError as exc:
        raise error(f"{where}: not valid XML ({exc})") from None
    if root is None:
        raise error(f"{where}: not valid XML (no root element)")
    docinfo = root.getroottree().docinfo
    if docinfo.doctype or docinfo.internalDTD is not None:
        raise error(f"{where}: a DOCTYPE (a DTD with entities) is not allowed in this document")
    if next(root.iter(f"{{{XINCLUDE}}}*"), None) is not None:
        raise error(f"{where}: XInclude is not allowed in this document")
    return root


def read(path, where, error=XMLError):
    """The root element of the XML file at `path` (a regular file of at most MAX_XML_BYTES)."""
    return parse(infiles.read_bytes(path, MAX_XML_BYTES, "document", error, where), where, error)
