"""SSP 1.0 (System Structure and Parameterization, Modelica Association): archives of FMUs
with a SystemStructure.ssd and .ssv parameter sets.  `model` holds the elements, `read` and
`write` the XML and the archive, `importer` turns an archive into a Diagram, `exporter` a
Diagram into an archive."""
