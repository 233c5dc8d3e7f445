"""SSP 1.0 (System Structure and Parameterization): a scenario out as an ``.ssp`` archive, and
an ``.ssp`` archive back in as a scenario (docs/ssp.md).

The archive (SSP 1.0, chapter 3) holds ``SystemStructure.ssd`` at its root and the FMUs and
parameter sets in ``resources/``:

- one ``ssd:Component`` per unit instance, in the scenario's order, its ``source`` the FMU in
  ``resources/``; its ``ssd:Connectors`` are the FMU's inputs, outputs and the parameters the
  scenario gives values, each with its type (``ssc:Real unit=...``, ``ssc:Integer``, ...);
- the values of the scenario's parameters and constant inputs as a parameter set per
  component, ``resources/<instance>.ssv`` (``ssv:ParameterSet``), bound by
  ``ssd:ParameterBinding``;
- every connection, scalar by scalar (the ones ``auto_connect`` made included), as
  ``ssd:Connection``; the units of measure as ``ssd:Units``; the stop time as
  ``ssd:DefaultExperiment``;
- what SSP 1.0 has no element for - each unit's communication step and decimation (every unit
  key but ``fmu``, ``parameters`` and ``inputs``), the base step (every top-level key SSP does
  not hold), the events and the viewer - in the System's ``ssc:Annotation`` of type
  ``org.robot-cosim.scenario`` (namespace NS_COSIM), values as JSON text.

The modules: master/ssp_export.py writes an archive (and what other tools need of it),
master/ssp_import.py reads one back into the scenario file the master runs,
master/ssp_archive.py reads the zip file itself, with limits, into temporary folders, and
master/ssp_names.py holds the names they share (the namespaces, element types, SspError).
"""

from master.ssp_archive import temporary_folders  # noqa: F401
from master.ssp_export import export_ssp, system_structure  # noqa: F401
from master.ssp_import import Translation, scenario_data, translate  # noqa: F401
from master.ssp_names import NS_SSC, NS_SSD, NS_SSV, SspError  # noqa: F401 (re-exported)
