"""What the SSP modules share: the namespaces, the annotation types of this project and of the
tools it writes for, the archive's fixed names, and the error a bad archive raises."""

from __future__ import annotations

from xml.etree import ElementTree as ET

from master.fmi_types import FLOATS, INTEGERS
from support.yamlsource import Problem

NS_SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
NS_SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
NS_SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
NS_COSIM = "https://github.com/robot-cosim/ssp/1.0"
# the namespaces the other tools' own annotations use (they match the prefixes literally)
NS_OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
NS_OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
ANNOTATION = "org.robot-cosim.scenario"
OMS_ANNOTATION = "org.openmodelica"  # OMSimulator: which master runs the system
OSP_ANNOTATION = "com.opensimulationplatform"  # libcosim: its fixed-step algorithm
FMU_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
SSD_NAME = "SystemStructure.ssd"
TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")  # SSP 1.0's
# an FMI type as SSP 1.0 types a connector or a parameter value (FMI 3.0's numbers as Real or
# Integer; a value SSP 1.0 cannot hold, an integer beyond 32 bits, goes to the annotation)
SSP_TYPE = {
    **{t: "Real" for t in FLOATS},
    **{t: "Integer" for t in INTEGERS if t != "Enumeration"},
    "Boolean": "Boolean",
    "String": "String",
    "Enumeration": "Enumeration",
    "Binary": "Binary",
}
for _prefix, _uri in (
    ("ssd", NS_SSD),
    ("ssc", NS_SSC),
    ("ssv", NS_SSV),
    ("cosim", NS_COSIM),
    ("oms", NS_OMS),
    ("osp", NS_OSP),
):
    ET.register_namespace(_prefix, _uri)


class SspError(ValueError):
    """An SSP archive that cannot be read as a scenario; ``problems`` lists every one."""

    def __init__(self, problems: list[Problem]):
        self.problems = problems
        super().__init__("\n".join(str(p) for p in problems))


def q(ns: str, tag: str) -> str:
    """ElementTree's name of ``tag`` in namespace ``ns``."""
    return f"{{{ns}}}{tag}"
