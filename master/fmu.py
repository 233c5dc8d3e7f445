"""What the master knows of an FMU, FMI 2.0 or FMI 3.0 Co-Simulation: its description (read
with fmpy, no instantiation) and, by :func:`FmuUnit`, an instance of it (master/fmi2.py,
master/fmi3.py).

The master names every value a unit moves by a scalar name: an FMI 2.0 variable by its name
(``q[3]`` is one of six scalars), an FMI 3.0 array by its elements, ``u[2]``, ``A[1,3]``
(1-based, row-major, as FMI 2.0's structured names), moved together through the array's
value reference. :class:`Variable` is one such scalar; its ``type`` is the FMI type name of
its FMU's version (Real, Integer, ... or Float64, Int8, ...; master/fmi_types.py).
"""

from __future__ import annotations

import hashlib
import zipfile
from collections.abc import Mapping
from pathlib import Path
from types import MappingProxyType

import fmpy
from fmpy import read_model_description

from master.fmi_types import fits_type  # noqa: F401 (the system's checks take it from here)
from master.fmu_base import (  # noqa: F401 (re-exported)
    FMI3_STATUS_NAMES,
    NUMERIC_TYPES,
    STATUS_NAMES,
    FmiCallError,
    FmuLoadError,
    LogRecord,
    Variable,
    binary_problem,
    numeric_order,
    start_value,
    status_name,
)

# (FMI version, binary's name, CRC-32, size) -> its problem or None: a native unit's binary is
# megabytes, and the same bytes give the same answer
_CHECKED_BINARIES: dict[tuple[int, str, int, int], str | None] = {}


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _version(md, path: Path) -> int:
    """2 or 3 for a Co-Simulation FMU of FMI 2.0 or 3.0; FmuLoadError otherwise."""
    version = md.fmiVersion or ""
    major = 3 if version.startswith("3.") else 2 if version == "2.0" else None
    if major is None:
        raise FmuLoadError(f"{path}: expected FMI 2.0 or 3.0 Co-Simulation, got FMI {version}")
    if md.coSimulation is None:
        kinds = [
            k
            for k, part in (
                ("Model Exchange", md.modelExchange),
                ("Scheduled Execution", getattr(md, "scheduledExecution", None)),
            )
            if part
        ]
        raise FmuLoadError(
            f"{path}: expected an FMI {version} Co-Simulation FMU, got "
            f"{' and '.join(kinds) or 'no interface'} only (this master runs "
            "Co-Simulation)"
        )
    return major


class UnitDescription:
    """What the master knows of a unit before it runs: its ``variables`` (name ->
    :class:`Variable`), ``direct`` (output -> the inputs it depends on directly),
    ``initial_deps``, ``label`` (how messages name it). An FMU (:class:`FmuDescription`) or an
    external unit (master.external.ExternalDescription)."""

    variables: dict[str, Variable]
    direct: dict[str, set[str]]
    label: str
    # what only an FMU may have; a unit without them (an external one) is as an FMI 2.0 FMU
    fmi_version = 2
    clocks: Mapping[str, object] = MappingProxyType({})  # FMI 3.0 clocks by name
    structural: Mapping[str, object] = MappingProxyType({})  # FMI 3.0 structural parameters
    arrays: Mapping[str, object] = MappingProxyType({})  # FMI 3.0 arrays by name
    has_event_mode = False
    log_categories: tuple[str, ...] = ()

    def of_causality(self, causality: str, type_: str | None = "Real") -> list[Variable]:
        """Its scalars of this causality and type (None: any type; "Real": Real or
        Float64)."""
        types = {"Real", "Float64"} if type_ == "Real" else {type_}
        return [
            v
            for v in self.variables.values()
            if v.causality == causality and (type_ is None or v.type in types)
        ]

    def io_names(self, causality: str) -> tuple[list[str], list[str]]:
        """(numeric names in buffer order, String and Binary names) of the inputs or
        outputs."""
        every = self.of_causality(causality, None)
        return (
            [v.name for v in numeric_order(every)],
            [v.name for v in every if v.type in ("String", "Binary")],
        )

    @property
    def has_feedthrough(self) -> bool:
        return any(self.direct.values())


class FmuDescription(UnitDescription):
    """What the master knows of an FMU without instantiating it."""

    def __init__(
        self,
        path: str | Path,
        runnable: bool = True,
        md=None,
        structure: dict[str, int] | None = None,
    ):
        """``runnable``: also require what instantiating needs (FmuLoadError otherwise, see
        :meth:`archive_problem`); without it, an FMU for another platform can be described.
        ``structure``: FMI 3.0 structural parameters' values (name -> int) that size its
        arrays, instead of their start values (see :meth:`configured`)."""
        self.path = Path(path)
        if md is None:
            if not self.path.is_file():
                raise FmuLoadError(f"{self.path}: no such FMU file")
            try:
                md = read_model_description(str(self.path), validate=False)
            except Exception as exc:  # fmpy raises several types for broken archives
                raise FmuLoadError(f"{self.path}: not a readable FMU: {exc}") from exc
        self.fmi_version = _version(md, self.path)
        self.md = md
        self.guid = md.instantiationToken if self.fmi_version == 3 else md.guid
        self.model_name = md.modelName
        self.model_identifier = md.coSimulation.modelIdentifier
        self.structure = dict(structure or {})
        if runnable and (problem := self.archive_problem()) is not None:
            raise FmuLoadError(f"{self.path}: {problem}")
        step = md.defaultExperiment.stepSize if md.defaultExperiment else None
        self.default_step = float(step) if step else None
        self.sha256 = _sha256(self.path) if self.path.is_file() else ""
        if self.fmi_version == 3:
            from master.fmi3_variables import Fmi3Variables

            try:
                found = Fmi3Variables(md, self.path, self.structure)
            except Exception as exc:  # noqa: BLE001 - a modelDescription fmpy read oddly
                raise FmuLoadError(
                    f"{self.path}: its FMI 3.0 variables cannot be read: "
                    f"{type(exc).__name__}: {exc}"
                ) from None
            self.problems = found.problems  # what the master cannot run (validate reports)
            self.variables, self.direct, self.initial_deps = (
                found.variables,
                found.direct,
                found.initial_deps,
            )
            self.clocks, self.structural = found.clocks, found.structural
            self.arrays = found.arrays
        else:
            self.problems, self.clocks, self.structural, self.arrays = [], {}, {}, {}
            self._fmi2_variables(md)
        cs = md.coSimulation
        self.variable_step = bool(cs.canHandleVariableCommunicationStepSize)
        self.only_once = bool(cs.canBeInstantiatedOnlyOncePerProcess)
        self.needs_tool = bool(cs.needsExecutionTool)
        self.has_event_mode = bool(getattr(cs, "hasEventMode", False))
        self.log_categories = [c.name for c in md.logCategories]

    def _fmi2_variables(self, md) -> None:
        self.variables: dict[str, Variable] = {
            v.name: Variable(
                v.name,
                v.valueReference,
                v.type,
                v.causality,
                v.variability,
                v.unit or (v.declaredType.unit if v.declaredType else None),
                v.start,
                v.description or "",
                tuple(
                    (item.name, int(item.value))
                    for item in (v.declaredType.items if v.declaredType else [])
                ),
                *_range(v),
            )
            for v in md.modelVariables
        }
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        self.direct: dict[str, set[str]] = {}
        for unknown in md.outputs:
            deps = unknown.dependencies
            self.direct[unknown.variable.name] = (
                {v.name for v in inputs}
                if deps is None
                else {d.name for d in deps if d.causality == "input"}
            )
        self.initial_deps: dict[str, set[str]] = {
            u.variable.name: (
                {v.name for v in inputs}
                if u.dependencies is None
                else {d.name for d in u.dependencies if d.causality == "input"}
            )
            for u in md.initialUnknowns
        }

    def configured(self, structure: dict[str, int]) -> "FmuDescription":
        """This FMU with its structural parameters at ``structure`` (FMI 3.0: the arrays they
        size have those dimensions); itself when nothing changes."""
        if not structure or structure == self.structure:
            return self
        key = tuple(sorted(structure.items()))
        cache = self.__dict__.setdefault("_configured", {})
        if key not in cache:
            cache[key] = FmuDescription(self.path, runnable=False, md=self.md, structure=structure)
        return cache[key]

    def archive_problem(self) -> str | None:
        """Why this FMU cannot be instantiated here, of what the modelDescription alone does
        not show: no GUID (instantiation token), a model identifier that is no C symbol
        prefix, no binary for this platform. None when it can."""
        token = "instantiationToken" if self.fmi_version == 3 else "guid"
        if not (self.guid or "").strip():
            return f"its modelDescription.xml has no {token}"
        if self.md.coSimulation.needsExecutionTool:
            return (
                'it needs its exporting tool to run (needsExecutionTool="true"), '
                "which this master cannot start"
            )
        identifier = self.model_identifier or ""
        if not identifier.isidentifier():
            return f"modelIdentifier {identifier!r} is not a C identifier"
        if self.fmi_version == 3:
            from master.fmi3 import FMI3_FUNCTIONS as functions

            platform = fmpy.platform_tuple
        else:
            from master.fmi2 import FMI2_SIGNATURES as functions

            platform = fmpy.platform
        binary = f"binaries/{platform}/{identifier}{fmpy.sharedLibraryExtension}"
        with zipfile.ZipFile(self.path) as archive:
            names = archive.namelist()
            if binary not in names:
                platforms = sorted(
                    {
                        n.split("/")[1]
                        for n in names
                        if n.startswith("binaries/") and n.count("/") >= 2
                    }
                )
                return (
                    f"no binary for this platform ({binary}); it has "
                    f"{', '.join(platforms) or 'no binaries'}"
                )
            info = archive.getinfo(binary)
            key = (self.fmi_version, binary, info.CRC, info.file_size)
            if key not in _CHECKED_BINARIES:
                _CHECKED_BINARIES[key] = binary_problem(binary, archive.read(binary), functions)
            return _CHECKED_BINARIES[key]

    @property
    def label(self) -> str:
        return self.path.name

    def metadata(self) -> dict:
        """What the recording's ``fmus`` metadata says of it."""
        return {
            "path": str(self.path),
            "guid": self.guid,
            "sha256": self.sha256,
            "model_name": self.model_name,
            "generation_tool": self.md.generationTool or "",
        }

    def status_name(self, status: int) -> str:
        return status_name(status, self.fmi_version)


def _range(v) -> tuple[float | None, float | None]:
    """(min, max) of an fmpy ModelVariable: its own, else its declared type's (FMI 2.0 Real
    and Integer; an Enumeration's values are its items)."""
    declared = v.declaredType
    bounds = []
    for key in ("min", "max"):
        value = getattr(v, key, None)
        if value is None and declared is not None:
            value = getattr(declared, key, None)
        bounds.append(float(value) if value is not None and v.type in ("Real", "Integer") else None)
    return bounds[0], bounds[1]


def FmuUnit(description: FmuDescription, instance: str, log_capacity: int = 50):  # noqa: N802
    """An instance of the FMU (not instantiated yet): :class:`master.fmi2.Fmi2Unit` or
    :class:`master.fmi3.Fmi3Unit`, by its FMI version."""
    if description.fmi_version == 3:
        from master.fmi3 import Fmi3Unit

        return Fmi3Unit(description, instance, log_capacity)
    from master.fmi2 import Fmi2Unit

    return Fmi2Unit(description, instance, log_capacity)


_DESCRIBED: dict[tuple, FmuDescription] = {}


def describe(path: str | Path) -> FmuDescription:
    """:class:`FmuDescription` of a runnable FMU, read once per file version (path, inode, size,
    modification time) in this process: runs of many variants do not parse the XML again."""
    path = Path(path)
    try:
        stat = path.stat()
    except OSError:
        return FmuDescription(path)  # which reports it
    key = (str(path.resolve()), stat.st_ino, stat.st_size, stat.st_mtime_ns)
    if key not in _DESCRIBED:
        _DESCRIBED[key] = FmuDescription(path)
    return _DESCRIBED[key]
