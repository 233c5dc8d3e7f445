"""Units written by a user in Python (fmu_sources/user_unit.py) and ``cosim build --unit``; the
tutorial of docs/python_units.md end to end, its code taken from the page as it is."""

from __future__ import annotations

import json
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from fmu_helpers import Driven
from cosim.app.cli import main
from cosim.app.locations import SCENARIO_DIR
from cosim.mechanics import Mechanics
from cosim.robot import load_robot
from master.mcap_info import read_unit_channel
from master.run import run_scenario
from master.schedule import SimulationError

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "python_units.md"


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", TUTORIAL.read_text(), flags=re.S)


@pytest.fixture(scope="module")
def tutorial(tmp_path_factory):
    """The page's unit and scenario in a folder, the unit built with `cosim build --unit`."""
    folder = tmp_path_factory.mktemp("tutorial")
    (python,), (scenario,) = _blocks("python"), _blocks("yaml")
    (folder / "impedance_controller.py").write_text(python)
    (folder / "push_impedance.yaml").write_text(scenario)
    assert main(["build", "--unit", str(folder / "impedance_controller.py")]) == 0
    return folder


def test_tutorial_swaps_the_controller_by_one_line():
    """The page's scenario is the shipped twin_push.yaml with the controller's fmu: line
    changed, and nothing else."""
    (scenario,) = _blocks("yaml")
    ours, shipped = (
        scenario.splitlines(),
        (SCENARIO_DIR / "twin_push.yaml").read_text().splitlines(),
    )
    assert len(ours) == len(shipped)
    changed = [(a, b) for a, b in zip(shipped, ours) if a != b]
    assert len(changed) == 1
    assert changed[0][0].strip().startswith("fmu: controller.fmu")
    assert changed[0][1].strip().startswith("fmu: impedance_controller.fmu")
    assert ours[ours.index(changed[0][1]) - 1] == "  controller:"


def test_tutorial_fmu_passes_fmpy_validation(tutorial):
    fmu = tutorial / "impedance_controller.fmu"
    assert fmu.is_file()
    assert validate_fmu(str(fmu)) == []


def test_tutorial_fmu_says_it_needs_numpy_and_robot_cosim(tutorial):
    """The unit imports numpy and cosim (robot-cosim's physics): its FMU needs both where it
    runs, and says so (the page's claim)."""
    import zipfile

    with zipfile.ZipFile(tutorial / "impedance_controller.fmu") as fmu:
        needs = json.loads(fmu.read("resources/requirements.json"))
    assert [(p["distribution"], p["module"]) for p in needs["packages"]] == [
        ("robot-cosim", "cosim"),
        ("numpy", "numpy"),
    ]


def test_tutorial_runs_and_compares_with_computed_torque(tutorial, fmu_dir, tmp_path, capsys):
    ctc, imp = tmp_path / "push_ctc.mcap", tmp_path / "push_impedance.mcap"
    runs = {}
    for scenario, out in (
        (SCENARIO_DIR / "twin_push.yaml", ctc),
        (tutorial / "push_impedance.yaml", imp),
    ):  # as the page runs them
        runs[out] = run_scenario(
            scenario, out, fmu_search=[fmu_dir], progress=False, summary_signals=("err",)
        )
        assert runs[out].error is None and runs[out].simulated_s == pytest.approx(2.5)
    report = tmp_path / "compare.json"
    assert (
        main(["compare", str(ctc), str(imp), "--signals", "controller.err", "--json", str(report)])
        == 0
    )
    compared = json.loads(report.read_text())
    text = json.dumps(compared)
    for i in range(1, 7):
        assert f"controller.err[{i}]" in text
    # the page's claim: this impedance controller (stiffer than computed torque with the
    # paper's Kp = 100/s^2 on every joint, friction compensated at the reference speed) keeps
    # every joint's largest error below computed torque's over the push experiment
    err_ctc = np.array([runs[ctc].max_abs["controller"][f"err[{i}]"] for i in range(1, 7)])
    err_imp = np.array([runs[imp].max_abs["controller"][f"err[{i}]"] for i in range(1, 7)])
    assert np.all(err_imp < err_ctc), (err_imp, err_ctc)


def test_impedance_settles_where_the_spring_balances_the_wrench(tutorial, fmu_dir, tmp_path):
    """Reference held at theta0, no friction, ideal drives, a constant flange wrench f: the
    gravity compensation cancels g(q) exactly (same robot file), so the arm comes to rest where
    K (q - q_d) = J(q)^T f (the plant's J^T f, cosim.mechanics), solved here by fixed-point
    iteration."""
    theta0 = [0.2, -0.6, 0.9, 0.3, 0.7, 0.2]
    wrench = [40.0, -20.0, 30.0, 1.0, 2.0, 0.5]
    scenario = tmp_path / "hold.yaml"
    scenario.write_text(
        textwrap.dedent(f"""\
        name: hold
        stop_time: 4.0
        units:
          controller:
            fmu: {tutorial / "impedance_controller.fmu"}
            step: 1.0e-3
            parameters: {{theta0: {theta0}, thetar: 0.0, model_T_C: 0.0}}
          drives: {{fmu: ideal_drives.fmu, step: 1.0e-3}}
          drivetrain: {{fmu: drivetrain.fmu, step: 1.0e-3,
                       parameters: {{friction_model: none}}}}
          mechanics:
            fmu: mechanics.fmu
            step: 1.0e-3
            parameters: {{armature: true, q0: {theta0}}}
            inputs: {{f_ext: {wrench}}}
        connections:
          - mechanics.q -> controller.q_meas
          - mechanics.qd -> controller.qd_meas
        """)
    )
    out = tmp_path / "hold.mcap"
    run_scenario(scenario, out, fmu_search=[fmu_dir], progress=False)
    _, mech = read_unit_channel(out, "/mechanics")
    q_end = mech["q"][-1]

    K = np.array([2000.0, 2000.0, 800.0, 60.0, 60.0, 15.0])  # the unit's default stiffness
    plant = Mechanics(load_robot(), armature=True)
    q = np.array(theta0)
    for _ in range(100):
        q = np.array(theta0) + plant.generalized_wrench(q, np.array(wrench)) / K
    deflection = q - np.array(theta0)
    assert np.abs(deflection).min() > 1e-3  # a real deflection, not a trivial balance
    # measured: |q_end - q| = 3.2e-15 rad (rounding; the slowest mode has decayed after 4 s);
    # 1e-12 rad leaves a margin of 300 and is 1e-9 of the smallest deflection
    assert np.abs(q_end - q).max() < 1e-12, (q_end - q, deflection)


GAIN = """
from fmu_sources.user_unit import Unit, Var, vector


class Counter(Unit):
    name = "counter"
    description = "counts its steps; a Boolean and a String output"
    default_step = 1e-3
    variables = [
        Var("every", "parameter", "fixed", type="Integer", start=2),
        Var("label", "parameter", "fixed", type="String", start="tick"),
        *vector("u", 2, "input", start=0.0, unit="N.m"),
        Var("count", "output", type="Integer", initial_depends=()),
        Var("even", "output", type="Boolean"),
        Var("text", "output", type="String"),
        *vector("y", 2, "output", unit="N.m", initial_depends=("u",)),
    ]

    def setup(self):
        self["count"] = 0
        self["even"] = True
        self["text"] = self["label"] + " 0"
        self["y"] = 3.0 * self["u"]

    def step(self, t, h):
        self["count"] = self["count"] + 1
        self["even"] = self["count"] % self["every"] == 0
        self["text"] = f"{self['label']} {self['count']}"
        self["y"] = 3.0 * self["u"]
"""


def _unit_file(folder: Path, text: str, name: str = "unit.py") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def test_every_type_through_fmpy_simulate(tmp_path):
    """fmpy's own simulate_fmu drives the unit: the counter is the number of steps taken,
    Boolean and String outputs follow it, and the Real array is 3 u."""
    assert main(["build", "--unit", str(_unit_file(tmp_path, GAIN))]) == 0
    fmu = tmp_path / "counter.fmu"
    assert validate_fmu(str(fmu)) == []
    signal = np.array(
        [(0.0, 1.5, -2.0), (1.0, 1.5, -2.0)],
        dtype=[("time", float), ("u[1]", float), ("u[2]", float)],
    )
    result = simulate_fmu(
        str(fmu),
        stop_time=0.01,
        step_size=1e-3,
        output_interval=1e-3,
        input=signal,
        start_values={"every": 3},
        output=["count", "even", "y[1]", "y[2]"],
    )
    steps = np.round(result["time"] / 1e-3).astype(int)
    assert list(result["count"]) == list(steps)
    assert list(result["even"]) == [s % 3 == 0 for s in steps]
    assert np.all(result["y[1]"] == 4.5) and np.all(result["y[2]"] == -6.0)
    # simulate_fmu records no Strings: read the String output through fmi2GetString
    unit = Driven(fmu, parameters={"label": "tock"})
    try:
        text = unit.md.modelVariables[[v.name for v in unit.md.modelVariables].index("text")]
        for k in range(1, 4):
            unit.step(1e-3)
            assert unit.fmu.getString([text.valueReference]) == [f"tock {k}".encode()]
    finally:
        unit.close()


TYPED_FROM_DATA = """
import json

from fmu_sources.user_unit import Unit, Var

# types read as data (a JSON table): strings equal to "Real", not the same objects
TYPES = json.loads('{"u": "Real", "y": "Real", "n": "Integer"}')


class Typed(Unit):
    name = "typed"
    default_step = 1e-3
    variables = [
        Var("u", "input", type=TYPES["u"], start=0.0),
        Var("y", "output", type=TYPES["y"], initial_depends=("u",)),
        Var("n", "output", type=TYPES["n"], initial_depends=()),
    ]

    def setup(self):
        self["y"] = 2.0 * self["u"]
        self["n"] = 0

    def step(self, t, h):
        self["y"] = 2.0 * self["u"]
        self["n"] = self["n"] + 1
"""


def test_a_type_given_as_data_is_the_type_it_names(tmp_path):
    """A Var's type is compared by value: a unit whose types come from a JSON table reads
    and writes its Reals and Integers as one that writes them in the code (y = 2 u, n the
    steps taken), through fmpy's simulate_fmu."""
    assert main(["build", "--unit", str(_unit_file(tmp_path, TYPED_FROM_DATA))]) == 0
    signal = np.array([(0.0, 1.5), (1.0, 1.5)], dtype=[("time", float), ("u", float)])
    result = simulate_fmu(
        str(tmp_path / "typed.fmu"),
        stop_time=0.005,
        step_size=1e-3,
        output_interval=1e-3,
        input=signal,
        output=["y", "n"],
    )
    assert np.all(result["y"] == 3.0)
    assert list(result["n"]) == list(np.round(result["time"] / 1e-3).astype(int))


def _run_stops(path, name: str, instance: str, match: str) -> None:
    """The unit file ``path`` builds (`cosim build --unit`, into its folder) as ``name``.fmu; a
    10 ms scenario of it as ``instance`` stops with a SimulationError matching ``match``."""
    assert main(["build", "--unit", str(path)]) == 0
    scenario = path.parent / f"{name}.yaml"
    unit = f"{instance}: {{fmu: {name}.fmu, step: 1.0e-3}}"
    scenario.write_text(f"name: {name}\nstop_time: 0.01\nunits: {{{unit}}}\n")
    with pytest.raises(SimulationError, match=match):
        run_scenario(scenario, path.parent / f"{name}.mcap", progress=False)


def test_an_error_in_the_step_stops_the_run_with_its_message(tmp_path, fmu_dir):
    path = _unit_file(
        tmp_path,
        """
        from fmu_sources.user_unit import FmuError, Unit, Var

        class Broken(Unit):
            name = "broken"
            variables = [Var("y", "output", unit="1")]

            def step(self, t, h):
                if t >= 0.005:
                    raise FmuError(f"{self.instance_name}: gave up at t = {t:.3f} s")
        """,
    )
    _run_stops(path, "broken", "b", r"b: gave up at t = 0\.005 s")


def test_a_non_finite_output_stops_the_run_naming_it(tmp_path):
    path = _unit_file(
        tmp_path,
        """
        from fmu_sources.user_unit import Unit, Var

        class Diverging(Unit):
            name = "diverging"
            variables = [Var("y", "output", unit="1")]

            def step(self, t, h):
                self["y"] = float("nan") if t >= 0.004 else t
        """,
    )
    _run_stops(path, "diverging", "d", r"y = nan at t = 0\.005 s is not finite")


@pytest.mark.parametrize(
    "text, expected",
    [
        (
            "from fmu_sources.user_unit import Unit\nclass A(Unit)\n    pass\n",
            r"unit\.py:2: syntax error",
        ),
        (
            "from fmu_sources.user_unit import Unit, Var\n\nclass A(Unit):\n    name = 'a'\n"
            "    variables = [Var('y', 'output', unit='furlong')]\n",
            r"unit\.py:5: y: unit 'furlong': expected one of fmu_sources\.variables\.UNITS",
        ),
        (
            "x = 1\n",
            r"unit\.py: expected exactly one subclass of fmu_sources\.user_unit\.Unit, "
            r"found none",
        ),
        (
            "from fmu_sources.user_unit import Unit, Var\n\nclass A(Unit):\n    name = 'a b'\n"
            "    variables = [Var('y', 'output')]\n    def step(self, t, h): pass\n",
            r"unit\.py:3: A: name = 'a b': expected an identifier",
        ),
        (
            "from fmu_sources.user_unit import Unit, Var\n\nclass A(Unit):\n    name = 'a'\n"
            "    variables = [Var('y', 'output')]\n",
            r"unit\.py:3: A: does not implement step",
        ),
    ],
)
def test_a_bad_unit_file_is_refused_with_its_line(tmp_path, capsys, text, expected):
    path = _unit_file(tmp_path, text)
    assert main(["build", "--unit", str(path)]) == 2
    err = capsys.readouterr().err
    assert re.search(expected, err), err
    assert "Traceback" not in err
    assert not list(tmp_path.glob("*.fmu"))


def test_direct_feedthrough_recomputes_outputs_on_a_get(tmp_path):
    """An output with ``depends`` follows its input between steps: fmi2GetReal after
    fmi2SetReal returns the new y = 2 u (the front end calls outputs()); the modelDescription
    lists the dependency, as the master needs it to order the units."""
    path = _unit_file(
        tmp_path,
        """
        from fmu_sources.user_unit import Unit, Var

        class Double(Unit):
            name = "double"
            variables = [Var("u", "input", start=1.0, unit="1"),
                         Var("y", "output", unit="1", depends=("u",), initial_depends=("u",))]

            def setup(self):
                self.outputs()

            def step(self, t, h):
                self.outputs()

            def outputs(self):
                self["y"] = 2.0 * self["u"]
        """,
    )
    assert main(["build", "--unit", str(path)]) == 0
    fmu = tmp_path / "double.fmu"
    assert validate_fmu(str(fmu)) == []
    unit = Driven(fmu)
    try:
        assert unit.get("y") == 2.0
        unit.step(1e-3)
        for u in (3.0, -0.5):
            unit.set("u", u)
            assert unit.get("y") == 2.0 * u
        outputs = unit.md.outputs
        assert [d.name for d in outputs[0].dependencies] == ["u"]
    finally:
        unit.close()


def test_a_unit_subclassing_one_imported_from_another_module_is_the_one_unit(tmp_path):
    """Only the classes the file itself defines count: a Unit subclass it imports (here from
    a module named after "_cosim_user_unit_..." in sort order) is its base, not a second
    unit."""
    import sys

    from fmu_sources.user_unit import load_unit

    _unit_file(
        tmp_path,
        """
        from fmu_sources.user_unit import Unit, Var

        class Base(Unit):
            name = "base"
            variables = [Var("y", "output", unit="1")]

            def step(self, t, h):
                self["y"] = t
        """,
        name="zz_shared_units.py",
    )
    path = _unit_file(
        tmp_path,
        """
        from fmu_sources.user_unit import Var
        from zz_shared_units import Base

        class Mine(Base):
            name = "mine"
            variables = [Var("y", "output", unit="1"), Var("k", "parameter", "fixed", start=2.0)]
        """,
    )
    sys.path.insert(0, str(tmp_path))
    try:
        unit = load_unit(path)
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("zz_shared_units", None)
    assert unit.__name__ == "Mine" and unit.name == "mine"


def test_reading_a_variable_the_unit_does_not_declare_stops_the_run_naming_it(tmp_path, fmu_dir):
    path = _unit_file(
        tmp_path,
        """
        from fmu_sources.user_unit import Unit, Var

        class Lost(Unit):
            name = "lost"
            variables = [Var("y", "output", unit="1")]

            def step(self, t, h):
                self["y"] = self["u"]
        """,
    )
    _run_stops(path, "lost", "l", r"l: no variable 'u' in Lost")


ANNOTATED = """
from fmu_sources.user_unit import Unit, Var


class Annotated(Unit):
    name = "annotated"
    gain: float = 2.0
    variables = [Var("y", "output", unit="1")]

    def step(self, t, h):
        self["y"] = self.gain
"""


def test_a_unit_file_compiles_with_its_own_future_statements_only(tmp_path):
    """The file is compiled as Python's import compiles a module: with the ``from __future__``
    statements it has, not those of the code loading it (CPython's compile(): with
    dont_inherit the flags "in the surrounding code are ignored"; user_unit.py itself has
    ``from __future__ import annotations``). Its annotations are then evaluated, as when the
    import system (importlib's own file loader) runs the same file."""
    import importlib.util
    import sys

    from fmu_sources.user_unit import load_unit

    path = _unit_file(tmp_path, ANNOTATED)
    spec = importlib.util.spec_from_file_location("plain_import_of_unit", path)
    imported = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = imported
    try:
        spec.loader.exec_module(imported)
        unit = load_unit(path)
    finally:
        sys.modules.pop(spec.name)
    assert imported.Annotated.__annotations__ == {"gain": float}
    assert unit.__annotations__ == imported.Annotated.__annotations__


def test_import_called_without_a_level_works_in_the_fmu(tmp_path):
    """Inside the FMU the unit's ``__import__`` is the FMU's (fmu_sources taken from its own
    copy); called as Python's builtin is documented, ``__import__(name, globals=None,
    locals=None, fromlist=(), level=0)``, with no level given it imports absolutely: y =
    hypot(3, 4) = 5 from math, and ``fmu_sources.variables`` is the FMU's copy, not a module
    of that name (carried = 1)."""
    path = _unit_file(
        tmp_path,
        """
        from fmu_sources.user_unit import Unit, Var

        class Importing(Unit):
            name = "importing"
            variables = [Var("y", "output", unit="1"), Var("carried", "output", unit="1")]

            def step(self, t, h):
                self["y"] = __import__("math").hypot(3.0, 4.0)
                variables = __import__("fmu_sources.variables", fromlist=("UNITS",))
                self["carried"] = float(variables.__name__ != "fmu_sources.variables")
        """,
    )
    assert main(["build", "--unit", str(path)]) == 0
    result = simulate_fmu(
        str(tmp_path / "importing.fmu"),
        stop_time=0.003,
        step_size=1e-3,
        output_interval=1e-3,
        output=["y", "carried"],
    )
    assert list(result["y"][1:]) == [5.0] * 3 and list(result["carried"][1:]) == [1.0] * 3
