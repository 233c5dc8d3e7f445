"""Drive one FMU through fmpy in tests: instantiate, set by name, step, read by name."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

# the outputs of the drives units (fmu_sources/drives, fmu_sources/ideal_drives): the joint
# vectors, then the scalar bus power and the energies
DRIVE_OUTPUTS = (
    "tau_m",
    "i_d",
    "i_q",
    "v_d",
    "v_q",
    "i_a",
    "i_b",
    "i_c",
    "duty_a",
    "duty_b",
    "duty_c",
    "p_elec",
    "p_copper",
)
DRIVE_ENERGY_OUTPUTS = ("p_dc", "e_dc", "e_copper", "e_mech")


class Driven:
    """A started FMU instance with name-based access; ``messages`` holds its log lines."""

    def __init__(
        self,
        path: Path | None,
        instance: str = "unit",
        parameters: dict | None = None,
        inputs: dict | None = None,
        t0: float = 0.0,
        init: bool = True,
        unzipped: tuple | None = None,
    ):
        """``parameters`` are set before Initialization Mode, ``inputs`` in it (with ``init``).
        ``unzipped``: (model description, directory) of the FMU extracted once for several
        instances (``path`` is then unused and the directory stays at close)."""
        if unzipped is None:
            self.md = read_model_description(str(path))
            self.dir = tempfile.mkdtemp(prefix="fmu_test_")
            extract(str(path), self.dir)
        else:
            self.md, self.dir = unzipped
        self._owns_dir = unzipped is None
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.vr = {name: v.valueReference for name, v in self.vars.items()}
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=self.dir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=instance,
        )
        self.messages: list[str] = []
        self._logger = fmi2CallbackLoggerTYPE(
            lambda env, name, status, category, message: self.messages.append(
                message.decode() if message else ""
            )
        )
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        self.fmu.instantiate(callbacks=callbacks)
        self.fmu.setupExperiment(startTime=t0)
        self.t = t0
        for name, value in (parameters or {}).items():
            self.set(name, value)
        if init:
            self.fmu.enterInitializationMode()
            for name, value in (inputs or {}).items():
                self.set(name, value)
            self.fmu.exitInitializationMode()

    def names(self, base: str) -> list[str]:
        if base in self.vars:
            return [base]
        return [f"{base}[{i}]" for i in range(1, 100) if f"{base}[{i}]" in self.vars]

    def refs(self, base: str) -> list[int]:
        """The value references of ``base`` (a variable, or the elements of an array)."""
        return [self.vr[n] for n in self.names(base)]

    def set(self, name: str, value) -> None:
        """Set a variable, or every element of an array (one value, broadcast, or one each);
        an array of Reals in one fmi2SetReal, so it is checked and applied as a whole. An
        Enumeration takes an item name (as a scenario does) or its value."""
        names = self.names(name)
        values = list(np.broadcast_to(np.asarray(value, dtype=object), (len(names),)))
        if len(names) > 1 and all(self.vars[n].type == "Real" for n in names):
            self.fmu.setReal([self.vr[n] for n in names], [float(v) for v in values])
            return
        for n, v in zip(names, values):
            var = self.vars[n]
            vr = [var.valueReference]
            if var.type == "Real":
                self.fmu.setReal(vr, [float(v)])
            elif var.type == "Integer":
                self.fmu.setInteger(vr, [int(v)])
            elif var.type == "Enumeration":
                self.fmu.setInteger(vr, [self.item_value(n, v)])
            elif var.type == "Boolean":
                self.fmu.setBoolean(vr, [bool(v)])
            else:
                self.fmu.setString(vr, [str(v)])

    def item_value(self, name: str, value) -> int:
        """The value of Enumeration ``name`` for an item name (or a value, as it is)."""
        if not isinstance(value, str):
            return int(value)
        items = {item.name: int(item.value) for item in self.vars[name].declaredType.items}
        return items[value]  # KeyError for a word that is not an item

    def get(self, name: str) -> np.ndarray:
        names = self.names(name)
        values = self.fmu.getReal([self.vr[n] for n in names])
        return np.array(values) if len(names) > 1 or name not in self.vars else values[0]

    def step(self, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=h)
        self.t += h

    def restart(self, t0: float = 0.0) -> None:
        """fmi2Reset, then the experiment from ``t0`` again: the instance as instantiated,
        before Initialization Mode."""
        self.fmu.reset()
        self.t = t0
        self.fmu.setupExperiment(startTime=t0)

    def rewound(self, run) -> tuple:
        """``run()`` from the FMU state now, then ``run()`` again after fmi2SetFMUstate back to
        that state (and time): the two results."""
        saved = self.fmu.getFMUState()
        t_saved = self.t
        first = run()
        self.fmu.setFMUState(saved)
        self.t = t_saved
        again = run()
        self.fmu.freeFMUState(saved)
        return first, again

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()
        if self._owns_dir:
            shutil.rmtree(self.dir, ignore_errors=True)


def assert_same_records(first: list[dict], second: list[dict]) -> None:
    """Two runs' records (one {output: values} a step) equal bit for bit, step by step."""
    for one, two in zip(first, second):
        for name in one:
            assert np.array_equal(one[name], two[name]), name


def expect_error(unit: Driven, call, *fragments: str, any_line: bool = False) -> None:
    """``call()`` fails with fmi2Error, logging: its last line holds every fragment (with
    ``any_line``: the lines it logged hold them, a unit that names each bad element)."""
    logged = len(unit.messages)
    with pytest.raises(FMICallException) as info:
        call()
    assert info.value.status == 3
    lines = unit.messages[logged:]
    assert lines, "no message logged"
    text = "\n".join(lines) if any_line else lines[-1]
    for fragment in fragments:
        assert fragment in text, (fragment, lines)


def expect_step_rules(unit: Driven, h: float) -> None:
    """fmi2DoStep of a unit in Step Mode at t = 0 refuses a step of 0 or less and, after a step of
    1 ms, a communication point that does not continue from the last one; from within
    rounding of it (1e-13 relative) it takes a step ``h`` (``unit.t`` stays at 1 ms)."""
    expect_error(unit, lambda: unit.fmu.doStep(0.0, 0.0), "step size", "> 0")
    expect_error(unit, lambda: unit.fmu.doStep(0.0, -1e-3), "step size", "> 0")
    unit.step(1e-3)
    expect_error(
        unit,
        lambda: unit.fmu.doStep(0.0, 1e-3),
        "communication point 0 does not continue from the last one (0.001",
    )
    unit.fmu.doStep(1e-3 * (1 + 1e-13), h)  # within rounding of the last point


def built_unzipped(specs, out: Path) -> dict[str, tuple[Path, object, str]]:
    """{name: (FMU path, model description, unzipped directory)}: each UnitSpec built into
    ``out`` and extracted once beside it, for instances that share the copy."""
    from fmu_sources.build import build_fmu

    units = {}
    for spec in specs:
        path = build_fmu(spec, out)
        directory = out / f"{spec.name}_unzipped"
        extract(str(path), str(directory))
        units[spec.name] = (path, read_model_description(str(path)), str(directory))
    return units


def build_fmus(out: Path, specs) -> Path:
    """Build each UnitSpec into ``out``; returns ``out`` (for module-scoped fixtures)."""
    from fmu_sources.build import build_fmu

    for spec in specs:
        build_fmu(spec, out)
    return out


def kernel_resources(root: Path, sources: list[Path], library: str) -> dict[str, Path]:
    """Two resources/ folders of a Python unit, each with the packaged robot file: "python"
    without its compiled kernel (the reference path) and "compiled" with ``library`` built from
    ``sources``."""
    from fmu_sources.build import compile_library, default_robot_file

    folders = {"python": root / "python", "compiled": root / "compiled"}
    for folder in folders.values():
        folder.mkdir()
        shutil.copy(default_robot_file(), folder / "robot.yaml")
    compile_library(list(sources), folders["compiled"] / library)
    return folders


def initialized_slave(
    cls, instance: str, folder: Path, parameters: dict, inputs: dict, t0: float = 0.0
):
    """A Python unit's slave driven through Initialization Mode as the C front end drives it:
    ``parameters`` set by name before (an Enumeration's by item name or value), ``inputs``
    written into its buffer, then exited at the start time ``t0``."""
    from fmu_sources.slave import INSTANTIATED

    slave = cls(instance, str(folder))
    for name, value in parameters.items():
        if name in slave._kind_of:
            var = slave.table.by_name(name)
            if var.type == "Enumeration" and isinstance(value, str):  # an item's name
                value = var.items.index(value) + 1
            slave.set_values(slave._kind_of[name], [slave._refs[name]], [value], INSTANTIATED)
        elif name in slave._refs:  # one Real, e.g. an array's element
            slave.reals[slave._refs[name]] = value
        else:
            slave.view(name)[:] = value
    for name, value in inputs.items():
        slave.view(name)[:] = value
    slave.setup_experiment(t0, None, None)
    slave.exit_initialization_mode(t0)
    return slave
