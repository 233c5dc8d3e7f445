"""Seeded mutations of the shipped scenarios for tests/test_fuzz.py: each case is a scenario
text and the ``--set`` values to give with it, made by one or two of the mutations a careless
or hostile user makes (a line lost or doubled, a file cut short, a stray character, a number
or a key changed to an odd value, a key of the wrong kind, odd ``--set`` values)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from cosim.app.locations import SCENARIO_DIR

# values a user might type where a number, a name or a list belongs
ODD_VALUES = ("0", "-1", "-0.001", ".inf", "-.inf", ".nan", "1e300", "1e-12", "1.5e-9", "1e30",
              "2147483648", "99999999999999999999999", "abc", "''", "null", "true", "[]",
              "[1, 2]", "{a: 1}", "0x10", "1_000", "'1.0'", "&a 1", "*nope", "[[[[1]]]]",
              "\"\\u0000\"", "é", "2.5e-3", "0.0005", "3")
ODD_KEYS = ("colour", "step_size", "fmu_path", "Parameters", "inputs", "events", "", "123")
SET_TARGETS = ("controller.kp[1]", "controller.kd", "controller.mode", "controller.step",
               "controller.sample_time", "controller.trajectory", "drives.fidelity",
               "drives.step", "drives.decimation", "drivetrain.friction_model",
               "mechanics.substeps", "mechanics.payload_mass", "mechanics.solver",
               "mechanics.q0", "mechanics.armature", "mechanics.nothing", "nounit.kp",
               "stop_time", "base_step", "name", "controller", "mechanics.fmu")
NUMBER = re.compile(r"(?<![\w.])-?\d+(\.\d+)?(e-?\d+)?(?![\w.])")


def shipped() -> dict[str, str]:
    return {p.stem: p.read_text() for p in sorted(SCENARIO_DIR.glob("*.yaml"))}


def _lose_line(text, rng):
    lines = text.splitlines(keepends=True)
    del lines[rng.integers(len(lines))]
    return "".join(lines)


def _double_line(text, rng):
    lines = text.splitlines(keepends=True)
    i = rng.integers(len(lines))
    return "".join(lines[:i + 1] + [lines[i]] + lines[i + 1:])


def _cut_short(text, rng):
    return text[:rng.integers(len(text))]


def _stray_character(text, rng):
    i = rng.integers(len(text))
    return text[:i] + str(rng.choice(list(":-[]{}#&*!|>'\"%@`,\t"))) + text[i:]


def _odd_number(text, rng):
    numbers = list(NUMBER.finditer(text))
    if not numbers:
        return text
    m = numbers[rng.integers(len(numbers))]
    return text[:m.start()] + str(rng.choice(ODD_VALUES)) + text[m.end():]


def _odd_value(text, rng):
    """The value after a random ``key:`` replaced by an odd one."""
    keys = list(re.finditer(r"(\w+): ([^\n,{}\[\]]+)", text))
    if not keys:
        return text
    m = keys[rng.integers(len(keys))]
    return text[:m.start(2)] + str(rng.choice(ODD_VALUES)) + text[m.end(2):]


def _odd_key(text, rng):
    keys = list(re.finditer(r"(\w+):", text))
    m = keys[rng.integers(len(keys))]
    return text[:m.start(1)] + str(rng.choice(ODD_KEYS)) + text[m.end(1):]


MUTATIONS = (_lose_line, _double_line, _cut_short, _stray_character, _odd_number, _odd_value,
             _odd_value, _odd_key)


def cases(seed: int, n: int) -> list[dict]:
    """``n`` cases: {name, text, overrides} from the shipped scenarios, reproducible by seed."""
    rng = np.random.default_rng(seed)
    sources = shipped()
    names = sorted(sources)
    out = []
    for k in range(n):
        name = names[rng.integers(len(names))]
        text = sources[name]
        for _ in range(rng.integers(1, 3)):
            text = MUTATIONS[rng.integers(len(MUTATIONS))](text, rng)
        overrides = []
        if rng.random() < 0.4:  # and a --set or two
            for _ in range(rng.integers(1, 3)):
                overrides.append(f"{rng.choice(SET_TARGETS)}={rng.choice(ODD_VALUES)}")
        if rng.random() < 0.15:  # or the shipped file as it is, with odd --set values only
            text = sources[name]
        out.append({"name": f"{k:03d}_{name}", "text": text, "overrides": overrides})
    return out
