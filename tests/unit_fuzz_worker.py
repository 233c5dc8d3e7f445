"""The unit fuzz's worker process: drives one FMU (extracted folder, argv[1]) through fmpy with
seeded hostile calls - parameters and inputs random, extreme, non-finite and out of range, steps
tiny, huge, odd and invalid - and reports every call on stdout as one JSON line *before* making
it ({"case", "call"}) and its status after ({"status"}), so that the test names the call a hang
or a crash stopped in. Argv: folder, seed, number of cases. Each case is a fresh instance."""

from __future__ import annotations

import json
import math
import random
import sys

from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, defaultCallbacks

STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}


def say(**fields) -> None:
    print(json.dumps(fields), flush=True)


def real_value(rng: random.Random, var) -> float:
    """A hostile Real for ``var``: near its start, its bounds and beyond, huge, tiny, NaN, inf."""
    start = float(var.start) if var.start not in (None, "") else 0.0
    bounds = [float(b) for b in (var.min, var.max) if b is not None]
    choices = [
        start,
        start * rng.uniform(-3, 3),
        rng.uniform(-1, 1) * 10 ** rng.uniform(-12, 12),
        1e300,
        -1e300,
        5e-324,
        math.nan,
        math.inf,
        -math.inf,
        0.0,
    ]
    choices += [b + d for b in bounds for d in (0.0, -1e-9 * (1 + abs(b)), 1e-9 * (1 + abs(b)))]
    return rng.choice(choices)


def integer_value(rng: random.Random, var) -> int:
    start = int(var.start) if var.start not in (None, "") else 0
    return rng.choice([start, start + 1, start - 1, 0, -1, 2**31 - 1, -(2**31), rng.randint(-9, 9)])


def string_value(rng: random.Random, var) -> str:
    return rng.choice(
        [
            "",
            str(var.start or ""),
            "nonsense",
            "x" * 5000,
            "/no/such/file.csv",
            "\u00e9\u4e2d",
            "1e3",
        ]
    )


def step_size(rng: random.Random, default: float) -> float:
    return rng.choice(
        [
            default,
            default,
            default * rng.uniform(0.1, 3.0),
            1.6e-13,
            1e-15,
            default * 1000,
            5.0,
            0.0,
            -default,
            math.nan,
            math.inf,
        ]
    )


class Case:
    def __init__(self, md, folder: str, rng: random.Random, number: int):
        self.md, self.rng, self.number = md, rng, number
        self.fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=folder,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=f"fuzz{number}",
        )
        self._logger = fmi2CallbackLoggerTYPE(lambda *args: None)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = self._logger
        callbacks.allocateMemory = defaultCallbacks.allocateMemory
        callbacks.freeMemory = defaultCallbacks.freeMemory
        self.callbacks = callbacks

    def call(self, name: str, function, *args):
        say(case=self.number, call=name)
        try:
            function(*args)
            status = 0
        except Exception as exc:  # noqa: BLE001 - fmpy raises on discard, error, fatal
            status = getattr(exc, "status", None)
            if status is None:
                raise
        say(status=STATUS.get(status, status))
        return status

    def set_some(self, variables, count: int):
        for var in self.rng.sample(variables, min(count, len(variables))):
            vr = [var.valueReference]
            if var.type == "Real":
                value = real_value(self.rng, var)
                self.call(f"setReal {var.name}={value!r}", self.fmu.setReal, vr, [value])
            elif var.type in ("Integer", "Enumeration"):
                value = integer_value(self.rng, var)
                self.call(f"setInteger {var.name}={value}", self.fmu.setInteger, vr, [value])
            elif var.type == "Boolean":
                self.call(
                    f"setBoolean {var.name}", self.fmu.setBoolean, vr, [self.rng.random() < 0.5]
                )
            else:
                value = string_value(self.rng, var)
                self.call(f"setString {var.name}={value[:40]!r}", self.fmu.setString, vr, [value])

    def run(self) -> None:
        md, rng = self.md, self.rng
        parameters = [v for v in md.modelVariables if v.causality == "parameter"]
        inputs = [v for v in md.modelVariables if v.causality == "input"]
        reals = [v.valueReference for v in md.modelVariables if v.type == "Real"]
        default = (
            float(md.defaultExperiment.stepSize)
            if md.defaultExperiment and md.defaultExperiment.stepSize
            else 1e-3
        )
        self.call("instantiate", self.fmu.instantiate, False, self.callbacks, False)
        try:
            if self.call("setupExperiment", self.fmu.setupExperiment, None, 0.0) > 1:
                return
            self.set_some(parameters, rng.randint(0, 3))
            if self.call("enterInitializationMode", self.fmu.enterInitializationMode) > 1:
                return
            self.set_some(inputs, rng.randint(0, 3))
            if self.call("exitInitializationMode", self.fmu.exitInitializationMode) > 1:
                return
            t = 0.0
            for _ in range(rng.randint(1, 40)):
                if rng.random() < 0.3:
                    self.set_some(inputs, rng.randint(1, 4))
                h = step_size(rng, default)
                status = self.call(f"doStep t={t!r} h={h!r}", self.fmu.doStep, t, h)
                self.call("getReal", self.fmu.getReal, reals)
                if status > 1:
                    break
                t += h
            self.call("terminate", self.fmu.terminate)
        finally:
            self.call("freeInstance", self.fmu.freeInstance)


def main() -> None:
    folder, seed, cases = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    md = read_model_description(folder)
    rng = random.Random(seed)
    for number in range(cases):
        Case(md, folder, rng, number).run()
    say(done=True)


if __name__ == "__main__":
    main()
