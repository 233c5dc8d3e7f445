"""The native units as FMI 3.0 FMUs (``cosim build --fmi 3``: native/fmi3_cunit.c on the
units' own CUnit, the modelDescription from the same tables, fmu_sources/variables_fmi3.py):
valid against the FMI 3.0 XML schemas of the Modelica Association (tests/fmi3_schema, FMI
3.0.2, BSD 2-Clause) and fmpy's FMI 3 validation; the master sees the same scalars as in their
FMI 2.0 FMUs; binaries as portable as the FMI 2.0 ones, exporting FMI 3.0's functions only;
the front end's checks; and the twin's recordings, message for message, the FMI 2.0 units'."""

from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu
from lxml import etree
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from cosim.app.locations import SCENARIO_DIR
from helpers_host import C_BASE_SYSTEM
from fmu_sources.build import FMI3_PLATFORM, build_all, has_fmi3, project_units
from master.fmi3 import FMI3_FUNCTIONS
from master.fmu import FmuDescription
from master.run import run_scenario

SCHEMA = Path(__file__).resolve().parent / "fmi3_schema" / "fmi3ModelDescription.xsd"
NATIVE = sorted(spec.name for spec in project_units() if has_fmi3(spec))
TYPE_OF = {
    "Real": "Float64",
    "Integer": "Int32",
    "Enumeration": "Enumeration",
    "Boolean": "Boolean",
    "String": "String",
}


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("fmus")
    build_all(out, fmi=(2, 3))
    return out


def test_every_native_unit_is_built_as_fmi3():
    assert NATIVE == sorted(
        [
            "controller",
            "drivetrain",
            "drivetrain_elastic",
            "drives",
            "ideal_drives",
            "mechanics",
            "playback",
        ]
    )


@pytest.mark.parametrize("unit", NATIVE)
def test_valid_against_the_fmi3_schemas_and_fmpy(fmus, unit):
    fmu = fmus / f"{unit}_fmi3.fmu"
    schema = etree.XMLSchema(etree.parse(str(SCHEMA)))
    with zipfile.ZipFile(fmu) as archive:
        document = etree.fromstring(archive.read("modelDescription.xml"))
        names = archive.namelist()
    assert schema.validate(document), schema.error_log
    assert validate_fmu(str(fmu)) == []
    assert f"binaries/{FMI3_PLATFORM}/{unit}.so" in names


@pytest.mark.parametrize("unit", NATIVE)
def test_the_master_sees_the_fmi2_units_scalars(fmus, unit):
    """Element by element the FMI 3.0 FMU has the FMI 2.0 one's variables (q[3] an element of
    the array q), their types in FMI 3.0's names, causality, variability, start, unit,
    range and direct dependencies (per array)."""
    two, three = (FmuDescription(fmus / f"{unit}{suffix}.fmu") for suffix in ("", "_fmi3"))
    assert list(three.variables) == list(two.variables)
    for name, v2 in two.variables.items():
        v3 = three.variables[name]
        assert (TYPE_OF[v2.type], v2.causality, v2.variability, v2.unit, v2.start, v2.items) == (
            v3.type,
            v3.causality,
            v3.variability,
            v3.unit,
            v3.start,
            v3.items,
        ), name
        if v2.type in ("Real", "Integer"):
            assert (v2.min, v2.max) == (v3.min, v3.max), name
    # direct dependencies: FMI 3.0 lists them per array (tau_j depends on qd), the elements'
    # of FMI 2.0 (tau_j[1] on qd[1]) are among them
    assert set(three.direct) == set(two.direct)
    whole = lambda names: {
        e
        for n in names  # noqa: E731
        for e in three.arrays[three.variables[n].fmi_name]
    }
    for output, inputs in two.direct.items():
        assert three.direct[output] == whole(
            inputs
            | {d for o in three.arrays[three.variables[output].fmi_name] for d in two.direct[o]}
        )


def test_a_joint_vector_is_one_float64_array_of_six(fmus):
    md = read_model_description(str(fmus / "mechanics_fmi3.fmu"))
    by_name = {v.name: v for v in md.modelVariables}
    q = by_name["q"]
    assert (q.type, q.shape, q.causality, q.unit) == ("Float64", (6,), "output", "rad")
    assert by_name["time"].causality == "independent" and by_name["time"].valueReference == 0
    assert "q[1]" not in by_name and "f_ext[1]" in by_name  # f_ext: N and N.m, six scalars
    assert len({v.valueReference for v in md.modelVariables}) == len(md.modelVariables)
    drives = {
        v.name: v for v in read_model_description(str(fmus / "drives_fmi3.fmu")).modelVariables
    }
    assert drives["fidelity"].type == "Enumeration"
    assert [i.name for i in drives["fidelity"].declaredType.items] == [
        "ideal",
        "averaged",
        "switching",
    ]


def _elf(binary: Path, *options: str) -> str:
    return subprocess.run(
        ["readelf", "--wide", *options, str(binary)], capture_output=True, text=True, check=True
    ).stdout


@pytest.mark.parametrize("unit", NATIVE)
def test_the_binary_needs_only_the_base_system_and_exports_fmi3_only(fmus, unit, tmp_path):
    """As the FMI 2.0 binaries: libraries of the base system only (libstdc++ linked in), no
    glibc symbol version above 2.28, no path of the build machine; exported: every function
    FMI 3.0 defines (fmpy loads them all), nothing of FMI 2.0 or of the front end."""
    with zipfile.ZipFile(fmus / f"{unit}_fmi3.fmu") as archive:
        data = archive.read(f"binaries/{FMI3_PLATFORM}/{unit}.so")
    binary = tmp_path / f"{unit}.so"
    binary.write_bytes(data)
    needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[(.+?)\]", _elf(binary, "-d")))
    assert needed <= C_BASE_SYSTEM, needed - C_BASE_SYSTEM
    versions = {
        tuple(map(int, v.split(".")))
        for v in re.findall(r"@GLIBC_([0-9.]+)", _elf(binary, "--dyn-syms"))
    }
    assert max(versions) <= (2, 28)
    exported = {
        line.split()[-1]
        for line in _elf(binary, "--dyn-syms").splitlines()
        if " FUNC " in line and " GLOBAL " in line and " UND " not in line
    }
    assert exported == set(FMI3_FUNCTIONS)
    root = str(Path(__file__).resolve().parents[1]).encode()
    assert root not in data and str(tmp_path).encode() not in data


# ---- the front end -------------------------------------------------------------------------------


class _Unit:
    """An FMI 3.0 FMU driven by fmpy's FMU3Slave: its log collected."""

    def __init__(self, fmu: Path, folder: Path):
        md = read_model_description(str(fmu))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        extract(str(fmu), str(folder))
        self.fmu = FMU3Slave(
            guid=md.instantiationToken,
            unzipDirectory=str(folder),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="unit",
        )
        self.log = []
        self.fmu.instantiate(
            loggingOn=True, logMessage=lambda e, s, c, m: self.log.append(m.decode())
        )

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def test_the_front_end_checks_values_types_and_counts(fmus, tmp_path):
    """A value outside the table's range, a function of another type, a wrong nValues: each
    fmi3Error with its message in FMI 3.0's names; time is value reference 0; Enumerations
    through fmi3Get/SetInt64, Booleans and Strings as FMI 3.0 has them."""
    unit = _Unit(fmus / "mechanics_fmi3.fmu", tmp_path / "m")
    vr = unit.vr
    try:
        unit.fmu.enterInitializationMode(startTime=0.0, stopTime=1.0)
        with pytest.raises(FMICallException):
            unit.fmu.setFloat64([vr["tau_j"]], [0.0] * 5)  # an array of 6
        assert (
            unit.log[-1] == "fmi3SetFloat64: the 1 value references hold 6 values, got nValues = 5"
        )
        with pytest.raises(FMICallException):
            unit.fmu.setFloat64([vr["tau_j"]], [1e6] * 6)
        assert unit.log[-1].startswith("fmi3SetFloat64: tau_j[1] = 1000000: expected <= 100000")
        with pytest.raises(FMICallException):
            unit.fmu.getInt32([vr["q"]])
        assert (
            unit.log[-1] == f"fmi3GetInt32: value reference {vr['q']} is not a Int32 "
            "variable of this FMU"
        )
        assert unit.fmu.getBoolean([vr["armature"]]) == [True]
        assert unit.fmu.getInt64([vr["solver"]]) == [1]  # ros34pw2
        unit.fmu.setInt64([vr["solver"]], [2])
        with pytest.raises(FMICallException):
            unit.fmu.setInt64([vr["solver"]], [2**40])
        assert unit.log[-1] == "fmi3SetInt64: solver = 1099511627776: expected 1..3"
        unit.fmu.exitInitializationMode()
        assert unit.fmu.getFloat64([0]) == [0.0]
        unit.fmu.doStep(0.0, 0.001)
        assert unit.fmu.getFloat64([0, vr["e_pot"]])[0] == 0.001
    finally:
        unit.close()
    playback = _Unit(fmus / "playback_fmi3.fmu", tmp_path / "p")
    try:
        playback.fmu.setString([playback.vr["file"]], ["/no/such/table.csv"])
        assert playback.fmu.getString([playback.vr["file"]]) == ["/no/such/table.csv"]
        playback.fmu.enterInitializationMode(startTime=0.0)
        with pytest.raises(FMICallException):
            playback.fmu.exitInitializationMode()
        assert any(m.startswith("fmi3ExitInitializationMode:") for m in playback.log)
        assert not any("fmi2" in m for m in playback.log)
    finally:
        playback.fmu.freeInstance()


def test_the_fmu_state_repeats_a_step_bit_for_bit(fmus, tmp_path):
    unit = _Unit(fmus / "mechanics_fmi3.fmu", tmp_path / "m")
    q = unit.vr["q"]
    try:
        unit.fmu.setFloat64([unit.vr["tau_j"]], [5.0, -20.0, 3.0, 1.0, 0.5, 0.1])
        unit.fmu.enterInitializationMode(startTime=0.0)
        unit.fmu.exitInitializationMode()
        state = unit.fmu.getFMUState()
        unit.fmu.doStep(0.0, 0.01)
        first = unit.fmu.getFloat64([q], 6)
        unit.fmu.setFMUState(state)
        unit.fmu.doStep(0.0, 0.01)
        assert unit.fmu.getFloat64([q], 6) == first
        assert first != [0.0] * 6
        unit.fmu.freeFMUState(state)
    finally:
        unit.close()


def _ideal_drives_started(fmus: Path, folder: Path, fmi: int, on_instantiated, on_init_mode):
    """ideal_drives' FMI ``fmi`` FMU instantiated with logging off, ``on_instantiated`` and
    then ``on_init_mode`` (True, False or None: no call) given to its SetDebugLogging in the
    states named, through Initialization Mode: the messages its logger got."""
    name = "ideal_drives.fmu" if fmi == 2 else "ideal_drives_fmi3.fmu"
    md = read_model_description(str(fmus / name))
    extract(str(fmus / name), str(folder))
    log: list[str] = []
    if fmi == 2:
        fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=str(folder),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="unit",
        )
        logger = fmi2CallbackLoggerTYPE(lambda env, n, status, c, m: log.append(m.decode()))
        callbacks = fmi2CallbackFunctions(
            logger=logger,
            allocateMemory=defaultCallbacks.allocateMemory,
            freeMemory=defaultCallbacks.freeMemory,
        )
        fmu.instantiate(callbacks=callbacks, loggingOn=False)
        fmu.setupExperiment(startTime=0.0)
    else:
        fmu = FMU3Slave(
            guid=md.instantiationToken,
            unzipDirectory=str(folder),
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName="unit",
        )
        fmu.instantiate(loggingOn=False, logMessage=lambda e, s, c, m: log.append(m.decode()))
    if on_instantiated is not None:
        fmu.setDebugLogging(on_instantiated, [])
    fmu.enterInitializationMode()
    if on_init_mode is not None:
        fmu.setDebugLogging(on_init_mode, [])
    fmu.exitInitializationMode()
    fmu.terminate()
    fmu.freeInstance()
    return log


@pytest.mark.parametrize("fmi", [2, 3])
def test_set_debug_logging_switches_the_ok_messages_on_and_off(fmus, tmp_path, fmi):
    """FMI 2.0 (2.1.5) and FMI 3.0: SetDebugLogging(loggingOn) switches debug logging on (true)
    or off, in any state of the instance, Instantiated and Initialization Mode here (the
    standards' state machines allow it in all): ideal_drives' one message of status OK, the
    axes it drives at the end of Initialization Mode (logEvents), arrives only while on."""
    started = _ideal_drives_started
    axes = "ideal drives, 6 axes"
    assert not any(axes in m for m in started(fmus, tmp_path / "off", fmi, None, None))
    assert any(axes in m for m in started(fmus, tmp_path / "on", fmi, True, None))
    assert not any(axes in m for m in started(fmus, tmp_path / "on_off", fmi, True, False))


# ---- the same recordings -------------------------------------------------------------------------


def _messages(path) -> list[tuple]:
    with open(path, "rb") as handle:
        return [
            (c.topic, m.log_time, m.publish_time, m.data)
            for _, c, m in make_reader(handle).iter_messages(log_time_order=False)
        ]


@pytest.mark.parametrize(
    "scenario, stop, engine, as_fmi3",
    [
        ("paper_ctc_twin", 0.2, "native", "all"),
        ("paper_ctc_twin", 0.05, "python", "all"),
        ("twin_ctc_elastic", 0.05, "native", "all"),
        ("twin_replay", 0.2, "native", "all"),
        ("twin_ctc_switching", 0.02, "native", "all"),
        # mixed: the FMI 3.0 mechanics among the FMI 2.0 controller, drives and drivetrain
        ("paper_ctc_twin", 0.2, "native", "mechanics"),
        ("paper_ctc_twin", 0.05, "python", "mechanics+drives"),
    ],
)
def test_the_twin_records_the_same_messages_with_its_units_as_fmi3(
    fmus, tmp_path, scenario, stop, engine, as_fmi3
):
    """Every native unit as FMI 3.0 (the rigid drivetrain refreshed in Event Mode), or those
    of ``as_fmi3`` ("mechanics+drives") among FMI 2.0 ones: every message (topic, times,
    bytes) the all-FMI 2.0 run records."""
    import yaml

    path = SCENARIO_DIR / f"{scenario}.yaml"
    units = yaml.safe_load(path.read_text())["units"]
    chosen = NATIVE if as_fmi3 == "all" else as_fmi3.split("+")
    sets = [
        f"{u}.fmu={c['fmu'][:-4]}_fmi3.fmu" for u, c in units.items() if c["fmu"][:-4] in chosen
    ]
    assert len(sets) == (len(units) if as_fmi3 == "all" else len(chosen))
    runs = {}
    for name, overrides in (("fmi2", []), ("fmi3", sets)):
        runs[name] = tmp_path / f"{name}.mcap"
        run_scenario(
            path,
            runs[name],
            overrides,
            stop_time=stop,
            fmu_search=[fmus],
            engine=engine,
            progress=False,
        )
    two, three = _messages(runs["fmi2"]), _messages(runs["fmi3"])
    assert len(two) > 30 and three == two
    with open(runs["fmi3"], "rb") as handle:  # every channel decodes (mcap-ros2-support)
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        decoded = sum(1 for _ in reader.iter_decoded_messages(log_time_order=False))
    assert decoded == len(three)
