"""``cosim build --unit`` refuses a unit file it cannot package before it writes anything: one
line naming the file, its line, the variable and what was expected, exit 2, no FMU and no
partial file; and its checks take time linear in the number of variables."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from cosim.app.cli import main

HEAD = "from fmu_sources.user_unit import Unit, Var, vector\n\nclass A(Unit):\n    name = 'a'\n"
STEP = "    def step(self, t, h):\n        pass\n"


def _table(*declarations: str) -> str:
    """A unit file whose variables are ``declarations``, one a line from line 6."""
    return (
        HEAD
        + "    variables = [\n"
        + "".join(f"        {d},\n" for d in declarations)
        + "    ]\n"
        + STEP
    )


# (unit file text or bytes, what the one line says after "cosim build: <path>:")
BAD_UNITS = {
    "causality": (
        _table('Var("y", "sideways")'),
        r"6: y: causality 'sideways': expected one of parameter, calculatedParameter, "
        r"input, output, local",
    ),
    "unit causality": (
        _table('Var("p", "calculatedParameter", "fixed")'),
        r"6: p: causality 'calculatedParameter': expected one of parameter, "
        r"input, output, local",
    ),
    "variability": (
        _table('Var("u", "input", "constant", start=1.0)'),
        r"6: u: variability 'constant' for a Real input: expected one of discrete, "
        r"continuous",
    ),
    "parameter variability": (
        _table('Var("p", "parameter", "continuous", start=1.0)'),
        r"6: p: variability 'continuous' for a Real parameter: expected "
        r"one of fixed, tunable",
    ),
    # FMI 2.0 lets a local be fixed (a dependent parameter); a unit's locals change in step
    "local variability": (
        _table('Var("z", "local", "fixed", start=1.0)'),
        r"6: z: variability 'fixed' for a local: expected continuous or discrete",
    ),
    "initial": (
        _table('Var("p", "parameter", "fixed", start=1.0, initial="calculated")'),
        r"6: p: initial 'calculated' for a parameter of variability fixed: expected "
        r"'exact'",
    ),
    "start needed": (
        _table('Var("y", "output", initial="exact")'),
        r"6: y: an output of initial 'exact' needs a start value \(start=\.\.\.\)",
    ),
    "digit first": (
        _table('Var("1x", "output")'),
        r"6: '1x': not an FMI 2\.0 structured name: expected letters, digits and _",
    ),
    "space": (_table('Var("a b", "output")'), r"6: 'a b': not an FMI 2\.0 structured name"),
    "quoted": (
        _table("""Var("'q'", "output")"""),
        r"6: 'q': expected a name of letters, digits, _ and '\.', with at most one index "
        r"\[k\] \(k >= 1\) at its end",
    ),
    "index 0": (_table('Var("q[0]", "output")'), r"6: q\[0\]: expected a name of letters"),
    "two indices": (_table('Var("q[1,2]", "output")'), r"6: q\[1,2\]: expected a name"),
    "twice": (
        _table('Var("u", "input", start=0.0)', 'Var("y", "output")', 'Var("y", "output")'),
        r"8: y: declared twice: expected each name once",
    ),
    # the name not written in the class: the message points at the class statement (line 4)
    "twice by a constant": (
        'Y = "y"\n' + _table('Var(Y, "output")', 'Var(Y, "output")'),
        r"4: y: declared twice: expected each name once",
    ),
    # one Var listed twice: its name's one string is the line of both declarations
    "twice by repetition": (
        HEAD + '    variables = [Var("y", "output")] * 2\n' + STEP,
        r"5: y: declared twice: expected each name once",
    ),
    # the name written again later (in step): the declaration's line, not the later one
    "name used later": (
        HEAD + '    variables = [Var("y", "sideways")]\n'
        "    def step(self, t, h):\n        setattr(self, 'y', 1.0)\n",
        r"5: y: causality 'sideways': expected one of",
    ),
    "case": (
        _table('Var("Speed", "output")', 'Var("speed", "output")'),
        r"7: speed: differs from Speed only in case: expected names that differ otherwise "
        r"too \(a recording's fields are lower-cased names, for ROS 2\)",
    ),
    "array case": (
        _table('*vector("Q", 2, "output")', '*vector("q", 2, "output")'),
        r"7: q\[1\]: differs from Q only in case",
    ),
    "type": (
        _table('Var("y", "output", type="Float")'),
        r"6: y: type must be one of \('Real', 'Integer', 'Enumeration', 'Boolean', "
        r"'String'\), got 'Float'",
    ),
    "Real start text": (
        _table('Var("p", "parameter", start="abc")'),
        r"6: p: start 'abc': expected a finite number",
    ),
    "Real start inf": (
        _table('Var("p", "parameter", start=float("inf"))'),
        r"6: p: start inf: expected a finite number",
    ),
    "Integer start 2.5": (
        _table('Var("n", "parameter", type="Integer", start=2.5)'),
        r"6: n: start 2\.5: expected an integer in \[-2147483648, 2147483647\]",
    ),
    "Integer start 2**40": (
        _table('Var("n", "parameter", type="Integer", start=2**40)'),
        r"6: n: start 1099511627776: expected an integer in",
    ),
    "Boolean start": (
        _table('Var("b", "parameter", type="Boolean", start="yes")'),
        r"6: b: start 'yes': expected True or False",
    ),
    "String start": (
        _table('Var("s", "parameter", type="String", start=5)'),
        r"6: s: start 5 is not text: expected text \(a String\)",
    ),
    "String start NUL": (
        _table(r'Var("s", "parameter", type="String", start="a\x00b")'),
        r"6: s: start 'a\\x00b' holds '\\x00', which XML cannot hold",
    ),
    "min above start": (
        _table('Var("p", "parameter", start=1.0, min=2.0)'),
        r"6: p: start 1\.0 outside \[2\.0, inf\]",
    ),
    "max nan": (
        _table('Var("p", "parameter", start=1.0, max=float("nan"))'),
        r"6: p: max nan: expected a finite number",
    ),
    "unit": (
        _table('Var("y", "output", unit="furlong")'),
        r"6: y: unit 'furlong': expected one of fmu_sources\.variables\.UNITS \(rad, ",
    ),
    "depends text": (
        _table('Var("u", "input", start=0.0)', 'Var("y", "output", depends="u")'),
        r"7: y: depends='u': expected a tuple of variable names",
    ),
    "depends unknown": (
        _table('Var("y", "output", depends=("nope",))'),
        r"6: y: depends: dependency 'nope' is not a variable",
    ),
    "depends on output": (
        _table('Var("x", "output")', 'Var("y", "output", depends=("x",))'),
        r"7: y: depends on x, which is not an input",
    ),
    "initial_depends": (
        _table('Var("u", "input", start=0.0, initial_depends=("u",))'),
        r"6: u: only outputs have initial dependencies",
    ),
    "array order": (
        _table('Var("y[2]", "output")', 'Var("y[1]", "output")'),
        r"6: y\[2\]: expected y\[1\] next: an array's elements are declared in order",
    ),
    "array gap": (
        _table('Var("y[1]", "output")', 'Var("y[3]", "output")'),
        r"7: y\[3\]: expected y\[2\] next: an array's elements are declared in order",
    ),
    "array apart": (
        _table('Var("y[1]", "output")', 'Var("z", "output")', 'Var("y[2]", "output")'),
        r"8: y\[2\]: expected right after y\[1\]",
    ),
    "array kinds": (
        _table('Var("y[1]", "output")', 'Var("y[2]", "output", type="Integer")'),
        r"7: y\[2\]: an Integer output \(discrete\) in an array of Real outputs",
    ),
    "scalar and array": (
        _table('Var("y", "output")', 'Var("y[1]", "output")'),
        r"6: y\[1\]: y is declared both as a scalar and as an array",
    ),
    "not a Var": (_table("1", "2"), r"3: variables\[0\] is 1: expected a Var"),
    "vector size": (
        _table('*vector("u", 10**12, "input")'),
        r"6: u: vector of 1000000000000 elements: expected a whole number from 0 to "
        r"1000000",
    ),
    "vector starts": (
        _table('*vector("u", 3, "input", start=[1.0, 2.0])'),
        r"6: u: start has 2 values for u\[1\.\.3\]: expected 3, or one for all",
    ),
    "description": (
        _table('Var("y", "output", description="bell\\x07")'),
        r"6: y: description 'bell\\x07' holds '\\x07', which XML cannot hold",
    ),
    "enumeration items": (
        _table(
            'Var("e", "parameter", type="Enumeration", items=("a", "a"), '
            'declared_type="E", start=1)'
        ),
        r"6: e: duplicate items in \('a', 'a'\)",
    ),
    "enumeration start": (
        _table(
            'Var("e", "parameter", type="Enumeration", items=("a", "b"), '
            'declared_type="E", start="c")'
        ),
        r"6: e: start 'c' is not one of its items a, b",
    ),
    # the class and the file
    "name": (
        HEAD.replace("'a'", "'a-b'") + "    variables = [Var('y', 'output')]\n" + STEP,
        r"3: A: name = 'a-b': expected an identifier of at most 100 characters",
    ),
    "long name": (
        HEAD.replace("'a'", repr("a" * 101)) + "    variables = [Var('y', 'output')]\n" + STEP,
        r"3: A: name = 'a{101}': expected an identifier of at most 100",
    ),
    "description lines": (
        HEAD + "    description = 'two\\nlines'\n    variables = [Var('y', 'output')]\n" + STEP,
        r"3: A: description = 'two\\nlines': expected one line of text",
    ),
    "default_step": (
        HEAD + "    default_step = float('inf')\n    variables = [Var('y', 'output')]\n" + STEP,
        r"3: A: default_step = inf: expected a step > 0 s or None",
    ),
    "text default_step": (  # a number written as text is no step
        HEAD + "    default_step = '0.1'\n    variables = [Var('y', 'output')]\n" + STEP,
        r"3: A: default_step = '0\.1': expected a step > 0 s or None",
    ),
    "zero default_step": (  # a step of 0 s would never advance the unit
        HEAD + "    default_step = 0.0\n    variables = [Var('y', 'output')]\n" + STEP,
        r"3: A: default_step = 0\.0: expected a step > 0 s or None",
    ),
    "two units": (  # a second Unit subclass in the file: which one is the FMU?
        _table('Var("y", "output")')
        + "class B(Unit):\n    name = 'b'\n    variables = [Var('z', 'output')]\n"
        + STEP,
        r" expected exactly one subclass of fmu_sources\.user_unit\.Unit, found A, B",
    ),
    "variables": (HEAD + "    variables = 5\n" + STEP, r"3: variables = 5: expected a list of Var"),
    "step": (
        HEAD + "    variables = [Var('y', 'output')]\n    step = 5\n",
        r"3: A: step = 5: expected a method, def step\(self, \.\.\.\)",
    ),
    "not UTF-8": (
        ("# caf\xe9\n" + _table('Var("y", "output")')).encode("latin-1"),
        r"1: byte 0xe9 \(column 6\) is not UTF-8 text: save the file as UTF-8 \(or "
        r"declare its encoding in its first line, e\.g\. # -\*- coding: latin-1 -\*-\)",
    ),
    "not UTF-8 later": (
        _table('Var("y", "output", description="caf\xe9")').encode("latin-1"),
        r"6: byte 0xe9 \(column 44\) is not UTF-8 text",
    ),
    "NUL": (
        _table('Var("y", "output")').replace("pass", "pass\0"),
        r"9: a NUL character: expected Python source text",
    ),
    "unknown coding": (
        "# -*- coding: klingon -*-\n" + _table('Var("y", "output")'),
        r" unknown encoding: klingon",
    ),
    "syntax": (_table('Var("y", "output"'), r"\d+: syntax error: "),
    "exit": ("import sys\nsys.exit(0)\n" + _table('Var("y", "output")'), r"2: SystemExit: 0"),
    "uncarried import": (
        "import fmu_sources.cxx\n" + _table('Var("y", "output")'),
        r"1: imports fmu_sources\.cxx, which a unit's FMU does not carry: "
        r"expected one of fmu_sources, fmu_sources\.slave, "
        r"fmu_sources\.user_unit, fmu_sources\.variables",
    ),
}


@pytest.mark.parametrize("name", BAD_UNITS)
def test_a_bad_unit_file_is_refused_in_one_line_before_anything_is_written(name, tmp_path, capsys):
    text, expected = BAD_UNITS[name]
    path = tmp_path / "unit.py"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    out = tmp_path / "out"
    assert main(["build", "--unit", str(path), "--out", str(out)]) == 2
    captured = capsys.readouterr()
    (line,) = captured.err.splitlines()
    assert line.startswith(f"cosim build: {path}:"), line
    assert re.match(re.escape(f"cosim build: {path}:") + expected, line), line
    assert captured.out == ""
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["unit.py"]


def test_a_file_with_a_declared_encoding_is_packaged_byte_for_byte(tmp_path):
    text = "# -*- coding: latin-1 -*-\n" + _table('Var("y", "output", description="caf\xe9")')
    path = tmp_path / "unit.py"
    path.write_bytes(text.encode("latin-1"))
    assert main(["build", "--unit", str(path)]) == 0
    import zipfile

    with zipfile.ZipFile(tmp_path / "a.fmu") as fmu:
        assert fmu.read("resources/unit.py") == path.read_bytes()
        assert 'description="café"' in fmu.read("modelDescription.xml").decode()


def test_every_file_is_checked_before_any_is_written(tmp_path, capsys):
    """Of two unit files the second is bad: neither FMU is written."""
    good, bad = tmp_path / "good.py", tmp_path / "bad.py"
    good.write_text(_table('Var("y", "output")'))
    bad.write_text(_table('Var("y", "sideways")').replace("'a'", "'b'"))
    assert main(["build", "--unit", str(good), "--unit", str(bad)]) == 2
    assert "bad.py:6: y: causality 'sideways'" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.py", "good.py"]


def test_two_files_of_one_unit_name_are_refused(tmp_path, capsys):
    first, second = tmp_path / "first.py", tmp_path / "second.py"
    for path in (first, second):
        path.write_text(_table('Var("y", "output")'))
    assert main(["build", "--unit", str(first), "--unit", str(second)]) == 2
    assert "both make" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.fmu"))


# ---- time linear in the table ------------------------------------------------------------


def _big_unit(n: int) -> str:
    """n variables: an input array of n/2 and n/2 outputs, each depending on one input."""
    half = n // 2
    outputs = "".join(
        f"        Var('y{i}', 'output', unit='1', depends=('u[{i % half + 1}]',), "
        f"initial_depends=('u[{i % half + 1}]',)),\n"
        for i in range(n - half)
    )
    return (
        HEAD
        + f"    variables = [\n        *vector('u', {half}, 'input', unit='1'),\n"
        + outputs
        + "    ]\n"
        + STEP
    )


def _python_lines_run(n: int, folder: Path) -> int:
    """How many lines of Python (line events, sys.settrace) checking, describing and
    instantiating a unit of n variables runs: every step but the C compiler's."""
    from fmu_sources.user_fmu import check_unit, tool_annotation
    from fmu_sources.variables import model_description

    path = folder / f"big_{n}.py"
    path.write_text(_big_unit(n))
    count = 0

    def tracer(frame, event, arg):
        nonlocal count
        count += event == "line"
        return tracer

    sys.settrace(tracer)
    try:
        unit = check_unit(path)
        model_description(unit.cls.table, "a", "a", "", tool_annotation=tool_annotation(unit.needs))
        unit.cls("a", str(folder))
    finally:
        sys.settrace(None)
    return count


def test_checking_a_unit_takes_lines_linear_in_its_variables(tmp_path):
    """Twice the variables, about twice the Python lines run (measured: 1.95x from 1000 to
    2000 variables; a check that looks at every variable once per variable, as expand() and
    index() once did, gives 3.5x and more). Lines run, not seconds: the same count on any
    machine, at any load. (A loop in C - `x in list` on strings - runs no line; a Var's
    comparison, a dataclass's __eq__, does.)"""
    _python_lines_run(200, tmp_path)  # imports and caches, once
    small, large = _python_lines_run(1000, tmp_path), _python_lines_run(2000, tmp_path)
    assert 1.8 < large / small < 2.3, (small, large)
