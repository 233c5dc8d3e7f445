"""Seeded mutations of the shipped scenarios for tests/test_fuzz.py: each case is a scenario
text and the ``--set`` values to give with it, made by one or two of the mutations a careless
or hostile user makes (a line lost or doubled, a file cut short, a stray character, a number
or a key changed to an odd value, a key of the wrong kind, odd ``--set`` values). And seeded
unit files for ``cosim build --unit`` (unit_cases): damaged Python, odd variable declarations,
bytes that are not UTF-8, huge tables."""

from __future__ import annotations

import re
import textwrap
from pathlib import Path

import numpy as np

from cosim.app.locations import SCENARIO_DIR

# values a user might type where a number, a name or a list belongs
ODD_VALUES = (
    "0",
    "-1",
    "-0.001",
    ".inf",
    "-.inf",
    ".nan",
    "1e300",
    "1e-12",
    "1.5e-9",
    "1e30",
    "2147483648",
    "99999999999999999999999",
    "abc",
    "''",
    "null",
    "true",
    "[]",
    "[1, 2]",
    "{a: 1}",
    "0x10",
    "1_000",
    "'1.0'",
    "&a 1",
    "*nope",
    "[[[[1]]]]",
    '"\\u0000"',
    "é",
    "2.5e-3",
    "0.0005",
    "3",
)
ODD_KEYS = ("colour", "step_size", "fmu_path", "Parameters", "inputs", "events", "", "123")
SET_TARGETS = (
    "controller.kp[1]",
    "controller.kd",
    "controller.mode",
    "controller.step",
    "controller.sample_time",
    "controller.trajectory",
    "drives.fidelity",
    "drives.step",
    "drives.decimation",
    "drivetrain.friction_model",
    "mechanics.substeps",
    "mechanics.payload_mass",
    "mechanics.solver",
    "mechanics.q0",
    "mechanics.armature",
    "mechanics.nothing",
    "nounit.kp",
    "stop_time",
    "base_step",
    "name",
    "controller",
    "mechanics.fmu",
)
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
    return "".join(lines[: i + 1] + [lines[i]] + lines[i + 1 :])


def _cut_short(text, rng):
    return text[: rng.integers(len(text))]


def _stray_character(text, rng):
    i = rng.integers(len(text))
    return text[:i] + str(rng.choice(list(":-[]{}#&*!|>'\"%@`,\t"))) + text[i:]


def _odd_number(text, rng):
    numbers = list(NUMBER.finditer(text))
    if not numbers:
        return text
    m = numbers[rng.integers(len(numbers))]
    return text[: m.start()] + str(rng.choice(ODD_VALUES)) + text[m.end() :]


def _odd_value(text, rng):
    """The value after a random ``key:`` replaced by an odd one."""
    keys = list(re.finditer(r"(\w+): ([^\n,{}\[\]]+)", text))
    if not keys:
        return text
    m = keys[rng.integers(len(keys))]
    return text[: m.start(2)] + str(rng.choice(ODD_VALUES)) + text[m.end(2) :]


def _odd_key(text, rng):
    keys = list(re.finditer(r"(\w+):", text))
    m = keys[rng.integers(len(keys))]
    return text[: m.start(1)] + str(rng.choice(ODD_KEYS)) + text[m.end(1) :]


MUTATIONS = (
    _lose_line,
    _double_line,
    _cut_short,
    _stray_character,
    _odd_number,
    _odd_value,
    _odd_value,
    _odd_key,
)


def seeded_mutants(rng, sources: dict, n: int, mutate):
    """``n`` times (k, name, mutant): a source picked by ``rng`` with one or two mutations
    ``mutate(value, rng)`` (None: it cannot be mutated again); the caller may draw from
    ``rng`` between them, as the draws stay in one order for one seed."""
    names = sorted(sources)
    for k in range(n):
        name = names[rng.integers(len(names))]
        value = sources[name]
        for _ in range(rng.integers(1, 3)):
            mutant = mutate(value, rng)
            if mutant is None:
                break
            value = mutant
        yield k, name, value


def _mutated(text: str, rng) -> str:
    return MUTATIONS[rng.integers(len(MUTATIONS))](text, rng)


def cases(seed: int, n: int) -> list[dict]:
    """``n`` cases: {name, text, overrides} from the shipped scenarios, reproducible by seed."""
    rng = np.random.default_rng(seed)
    sources = shipped()
    out = []
    for k, name, text in seeded_mutants(rng, sources, n, _mutated):
        overrides = []
        if rng.random() < 0.4:  # and a --set or two
            for _ in range(rng.integers(1, 3)):
                overrides.append(f"{rng.choice(SET_TARGETS)}={rng.choice(ODD_VALUES)}")
        if rng.random() < 0.15:  # or the shipped file as it is, with odd --set values only
            text = sources[name]
        out.append({"name": f"{k:03d}_{name}", "text": text, "overrides": overrides})
    return out


# ---- unit files for `cosim build --unit` ---------------------------------------------------

UNIT_TEMPLATES = {
    "gain": '''
"""y = k u for an array, and the steps taken."""
import numpy as np

from fmu_sources.user_unit import FmuError, Unit, Var, vector


class Gain(Unit):
    name = "gain"
    description = "y = k u"
    default_step = 1e-3
    variables = [
        Var("k", "parameter", "tunable", start=2.0, unit="1", min=-10.0, max=10.0),
        *vector("u", 3, "input", start=[1.0, -2.0, 0.5], unit="N.m"),
        *vector("y", 3, "output", unit="N.m", initial_depends=("u", "k")),
        Var("steps", "output", type="Integer"),
    ]

    def setup(self):
        if not abs(self["k"]) < 10:
            raise FmuError("k out of range")
        self["y"] = self["k"] * np.asarray(self["u"])
        self["steps"] = 0

    def step(self, t, h):
        self["y"] = self["k"] * np.asarray(self["u"])
        self["steps"] = self["steps"] + 1
''',
    "kinds": """
from fmu_sources.user_unit import Unit, Var, vector


class Kinds(Unit):
    name = "kinds"
    variables = [
        Var("every", "parameter", "fixed", type="Integer", start=2, min=1),
        Var("label", "parameter", "fixed", type="String", start="tick"),
        Var("on", "parameter", "tunable", type="Boolean", start=True),
        Var("mode", "parameter", "fixed", type="Enumeration", items=("slow", "fast"),
            declared_type="Mode", start="fast"),
        Var("x", "local", "continuous"),
        Var("count", "output", type="Integer"),
        Var("text", "output", type="String"),
    ]

    def setup(self):
        self["count"] = 0
        self["text"] = self["label"]

    def step(self, t, h):
        self["count"] = self["count"] + 1
        self["text"] = f"{self['label']} {self['count']} {self.choice('mode')}"
""",
    "feedthrough": """
from fmu_sources.user_unit import Unit, Var, vector


class Double(Unit):
    name = "double"
    variables = [
        *vector("u", 6, "input", start=0.0, unit="rad"),
        *vector("y", 6, "output", unit="rad", depends=("u[{i}]",), initial_depends=("u[{i}]",)),
    ]

    def setup(self):
        self.outputs()

    def step(self, t, h):
        self.outputs()

    def outputs(self):
        self["y"] = 2.0 * self["u"]
""",
}
# what a user might write where a name, a causality, a type or a unit goes
ODD_WORDS = (
    "sideways",
    "",
    "1x",
    "a b",
    "q[0]",
    "q[1,2]",
    "'q'",
    "Q",
    "K",
    "continuous",
    "constant",
    "calculatedParameter",
    "Float",
    "furlong",
    "exact",
    "approx",
    "é",
    "\\x00",
    "\\x07",
    "\\udc80",
    "x" * 300,
    "fmu_sources.cxx",
    "u[7]",
    "y",
    "k",
)
ODD_CODE = (
    "raise SystemExit(3)",
    "import fmu_sources.cxx",
    "import no_such_module_xyz",
    "variables = 5",
    "name = 'a-b'",
    "default_step = float('nan')",
    "step = 5",
    "description = 'two\\nlines'",
    "x = " + "(" * 120 + "1" + ")" * 120,
    "class Other(Unit):\n    pass",
    "import sys; sys.exit(0)",
)
STRING = re.compile(r"\"([^\"\n]*)\"|'([^'\n]*)'")


def _odd_string(text, rng):
    """A string literal's content replaced by an odd word."""
    strings = list(STRING.finditer(text))
    if not strings:
        return text
    m = strings[rng.integers(len(strings))]
    group = 1 if m.group(1) is not None else 2
    return text[: m.start(group)] + str(rng.choice(ODD_WORDS)) + text[m.end(group) :]


def _not_utf8(text, rng):
    """A byte that is not UTF-8 (as a surrogate escape, written back as the byte)."""
    i = rng.integers(len(text))
    return text[:i] + chr(0xDC00 + int(rng.choice([0x80, 0xE9, 0xFF, 0xC3]))) + text[i:]


def _nul(text, rng):
    i = rng.integers(len(text))
    return text[:i] + "\0" + text[i:]


def _huge_table(text, rng):
    """The first vector grown to thousands of elements."""
    return re.sub(
        r"vector\(\"(\w+)\", \d+",
        lambda m: f'vector("{m.group(1)}", {rng.choice([1500, 4000, 8000, 20000])}',
        text,
        count=1,
    )


def _twin_variable(text, rng):
    """A Var line declared again, as it is or with its name in capitals."""
    lines = text.splitlines(keepends=True)
    declarations = [k for k, line in enumerate(lines) if line.strip().startswith("Var(")]
    if not declarations:
        return text
    k = declarations[rng.integers(len(declarations))]
    twin = (
        re.sub(r"Var\(\"(\w+)", lambda m: f'Var("{m.group(1).upper()}', lines[k])
        if rng.random() < 0.5
        else lines[k]
    )
    return "".join(lines[: k + 1] + [twin] + lines[k + 1 :])


def _odd_code(text, rng):
    """A line of odd code in the class body or at the top of the file."""
    code = str(rng.choice(ODD_CODE))
    if rng.random() < 0.5:
        return code + "\n" + text
    at = text.index("    variables")
    return text[:at] + textwrap.indent(code, "    ") + "\n" + text[at:]


UNIT_MUTATIONS = (
    _lose_line,
    _double_line,
    _cut_short,
    _stray_character,
    _odd_number,
    _odd_string,
    _odd_string,
    _not_utf8,
    _nul,
    _huge_table,
    _twin_variable,
    _odd_code,
    _odd_code,
)


def unit_cases(seed: int, n: int) -> list[dict]:
    """``n`` unit files {name, text} from UNIT_TEMPLATES and the tutorial's unit
    (docs/python_units.md), each with one or two mutations (an eighth of them left as they
    are; one in ten a table of thousands of variables, mostly not damaged otherwise),
    reproducible by seed. ``text`` holds surrogate escapes for bytes that are not UTF-8."""
    rng = np.random.default_rng(seed)
    tutorial = (Path(__file__).resolve().parents[1] / "docs" / "python_units.md").read_text()
    sources = {
        **UNIT_TEMPLATES,
        "tutorial": re.search(r"```python\n(.*?)```", tutorial, re.S).group(1),
    }
    names = sorted(sources)
    out = []
    for k in range(n):
        huge = k % 10 == 9  # one in ten a huge table, with or without a second mutation
        name = str(rng.choice(["gain", "feedthrough"])) if huge else names[rng.integers(len(names))]
        text = _huge_table(sources[name], rng) if huge else sources[name]
        if rng.random() >= 0.125:
            for _ in range(int(rng.random() < 0.3) if huge else rng.integers(1, 3)):
                text = UNIT_MUTATIONS[rng.integers(len(UNIT_MUTATIONS))](text, rng)
        out.append({"name": f"{k:03d}_{name}", "text": text})
    return out
