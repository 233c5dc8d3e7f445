"""Scenario files: schema, ``--set`` overrides, and validation with file:line messages.

A scenario names its units (FMU + instance name + step + parameter and input values), the
connections between them, the stop time, events, logging and viewer options::

    name: paper_ctc_twin
    stop_time: 2.5
    units:
      controller: {fmu: controller.fmu, step: 1.0e-3, parameters: {mode: computed_torque}}
      mechanics:  {fmu: mechanics.fmu, step: 1.0e-3, inputs: {f_ext: [0, 0, 0, 0, 0, 0]}}
    connections:
      - controller.tau_m_ref -> drives.tau_m_ref      # arrays connect element by element
      - mechanics.q -> controller.q_meas
    auto_connect: true        # also connect every input to the one output of the same name
    events:
      - {time: 1.0, set: mechanics.f_ext[3], value: -50.0}

Units are SI and radians; a key that says ``_deg`` is in degrees. :func:`validate` returns
every problem at once, each as ``file:line: key: what is wrong, what was expected``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from support.external_protocol import MAX_SIGNALS, parse_address
from support.yamlsource import (
    Problem,
    YamlSourceError,
    dotted,
    in_document,
    line_of,
    load_yaml,
    load_yaml_text,
    pydantic_problems,
)

Scalar = Union[bool, int, float, str]
NS = 1_000_000_000  # the scheduler counts time in integer nanoseconds
MAX_TIME_S = 1.0e6  # 11.6 days: any time on the grid, in ns, fits an int64 with room to spare
MAX_DECIMATION = 10**9
EPS = 2.0**-52


def _on_the_grid(seconds: float, smallest_ns: int) -> float:
    """A time the scheduler can count: finite, at most MAX_TIME_S, a whole number of ns."""
    if not math.isfinite(seconds):
        raise ValueError(f"expected a finite time in s, got {seconds}")
    if seconds > MAX_TIME_S:
        raise ValueError(f"expected at most {MAX_TIME_S:g} s, got {seconds:g} s")
    ns = seconds * NS
    if ns < smallest_ns:
        raise ValueError(f"expected at least {smallest_ns} ns, got {seconds:g} s")
    if abs(ns - round(ns)) > 1e-6 + 4 * EPS * ns:  # beyond the rounding of seconds * 1e9
        raise ValueError(f"{seconds!r} s is not a whole number of nanoseconds (the time grid)")
    return seconds


Step = Annotated[float, AfterValidator(lambda s: _on_the_grid(s, 1))]  # >= 1 ns
Instant = Annotated[float, AfterValidator(lambda s: _on_the_grid(s, 0))]  # >= 0


class ScenarioError(ValueError):
    """A scenario that cannot run; ``problems`` lists every :class:`Problem`. A schema error
    also carries ``salvaged``: the scenario without the parts the schema refused (None when
    too little is left), on which the checks against the FMUs still run (see
    :func:`master.system.scenario_problems`), with ``dropped_units``, the units it lost."""

    def __init__(
        self,
        problems: list["Problem"],
        salvaged: "Scenario | None" = None,
        dropped_units: frozenset[str] = frozenset(),
    ):
        self.problems = problems
        self.salvaged = salvaged
        self.dropped_units = dropped_units
        super().__init__("\n".join(str(p) for p in problems))


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


MISSED = "missed"  # the Boolean output every external unit has: this step's reply was missed
SIGNAL_NAME = r"[A-Za-z_][A-Za-z0-9_]*"


class SignalConfig(_Strict):
    """One input or output an external unit declares: a scalar, or an array of ``size``
    elements named ``name[1]`` .. ``name[size]``; every value travels as a float64."""

    type: Literal["Real", "Integer", "Boolean"] = "Real"
    size: int = Field(default=1, ge=1, le=MAX_SIGNALS)
    unit: str | None = Field(default=None, pattern=r"^\S+$")  # of measure, as FMI units


class OutputConfig(SignalConfig):
    # the value on_miss: safe puts out when a reply is missed (one for every element, or a list)
    safe: Union[float, list[float]] = 0.0

    @model_validator(mode="after")
    def _safe_fits(self):
        if isinstance(self.safe, list) and len(self.safe) != self.size:
            raise ValueError(f"safe: {self.size} elements, got a list of {len(self.safe)}")
        return self


def _signal_names(signals: dict) -> dict:
    for name in signals:
        if not re.fullmatch(SIGNAL_NAME, name):
            raise ValueError(f"signal name {name!r} must be an identifier")
        if name == MISSED:
            raise ValueError(
                f"{MISSED!r} is the output the master adds to every external unit "
                "(1 where a reply was missed); choose another name"
            )
    return signals


class InterfaceConfig(_Strict):
    """The signals of an external unit, in the order its datagrams carry them."""

    inputs: dict[str, SignalConfig] = {}
    outputs: dict[str, OutputConfig] = {}

    _names = field_validator("inputs", "outputs")(_signal_names)

    @model_validator(mode="after")
    def _fits(self):
        both = set(self.inputs) & set(self.outputs)
        if both:
            raise ValueError(f"{sorted(both)[0]!r} is both an input and an output")
        for signals in (self.inputs, self.outputs):
            if sum(s.size for s in signals.values()) > MAX_SIGNALS:
                raise ValueError(f"more than {MAX_SIGNALS} values do not fit one datagram")
        return self


EXTERNAL_KEYS = ("interface", "timeout", "connect_timeout", "on_miss")


class UnitConfig(_Strict):
    fmu: str | None = None  # an FMU file, or
    external: str | None = None  # an external unit's address, udp://HOST:PORT (docs/external.md)
    step: Step
    parameters: dict[str, Union[Scalar, list[Scalar]]] = {}
    inputs: dict[str, Union[Scalar, list[Scalar]]] = {}
    decimation: int = Field(default=1, ge=1, le=MAX_DECIMATION)
    log: Union[bool, list[str]] = False  # the FMU's log: true (every category) or categories
    group: str | None = None  # auto_connect joins units of the same group (one arm of several)
    # an external unit's: its signals, how long the master waits for a reply (s of wall time;
    # None: 10 s in lock-step, the step at --realtime), for the client at the start (s), and
    # what a missed reply gets
    interface: InterfaceConfig | None = None
    timeout: float | None = Field(default=None, gt=0, le=3600)
    connect_timeout: float = Field(default=10.0, gt=0, le=3600)
    on_miss: Literal["hold", "safe", "stop"] = "stop"

    @field_validator("external")
    @classmethod
    def _address(cls, text):
        if text is not None:
            parse_address(text)
        return text

    @staticmethod
    def external_only_keys() -> set[str]:
        """The keys that only an external unit has."""
        return {"external", *EXTERNAL_KEYS}

    @model_validator(mode="after")
    def _kind(self):
        if (self.fmu is None) == (self.external is None):
            raise ValueError(
                "a unit is an FMU or an external unit: give `fmu: FILE` or "
                "`external: udp://HOST:PORT`" + (", not both" if self.fmu else "")
            )
        given = self.model_fields_set
        if self.fmu is not None:
            extra = [k for k in EXTERNAL_KEYS if k in given]
            if extra:
                raise ValueError(f"{extra[0]} is a key of an external unit; this unit is an FMU")
            return self
        if self.interface is None:
            raise ValueError("an external unit needs `interface:` with its inputs and outputs")
        for key in ("parameters", "log"):
            if key in given and getattr(self, key):
                raise ValueError(f"an external unit has no {key}; its client holds its own")
        return self

    @property
    def is_external(self) -> bool:
        return self.external is not None


class EventConfig(_Strict):
    time: Instant
    set: str
    value: Scalar


class ViewerConfig(_Strict):
    unit: str | None = None  # the unit whose outputs carry the link poses
    frames: list[str] = []  # frame names; poses from <frame>_pos[1..3], <frame>_quat[1..4]
    parent: str = "base_link"
    joint_positions: str = "q"  # output array for /joint_states positions
    joint_velocities: str = "qd"
    joint_efforts: str = "tau_j"  # an input (recorded from its source) or output array
    urdf_resource: str = "robot.urdf"
    tf_rate_hz: float = Field(default=100.0, gt=0)
    # several arms in one cell: each viewer names its frames, joints and topics
    # "<prefix>/..." and places its base at base_xyz (m), turned by base_yaw (rad) about the
    # vertical, in the frame "world"
    prefix: str = Field(default="", pattern=r"^([A-Za-z][A-Za-z0-9_]*)?$")
    base_xyz: Annotated[list[float], Field(min_length=3, max_length=3)] = [0.0, 0.0, 0.0]
    base_yaw: float = 0.0


class ScenarioModel(_Strict):
    name: str
    description: str = ""
    stop_time: Step
    base_step: Step | None = None
    units: dict[str, UnitConfig]
    connections: list[str] = []
    auto_connect: bool = True
    events: list[EventConfig] = []
    viewer: ViewerConfig | list[ViewerConfig] | None = None

    @property
    def viewers(self) -> list[ViewerConfig]:
        """The viewer sections (one per arm), [] without any."""
        if self.viewer is None:
            return []
        return self.viewer if isinstance(self.viewer, list) else [self.viewer]

    @field_validator("units")
    @classmethod
    def _names(cls, units: dict) -> dict:
        for name in units:
            if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
                raise ValueError(f"instance name {name!r} must be an identifier")
        if not units:
            raise ValueError("a scenario needs at least one unit")
        return units


@dataclass
class Scenario:
    """A parsed scenario with where each key came from."""

    model: ScenarioModel
    path: Path
    document: Any  # ruamel document (line numbers); None for a scenario built in code
    text: str
    overrides: list[str] = field(default_factory=list)
    # where a key came from when the file was translated from elsewhere (an SSP archive):
    # dotted key -> (file, line, element), and the message as said there (master.ssp_import)
    origin: Any = None

    def line(self, *loc) -> int | None:
        return line_of(self.document, loc) if self.document is not None else None

    def problem(self, loc: tuple, message: str) -> Problem:
        if self.origin is not None:
            return Problem(*self.origin(dotted(loc)), self.origin.message(message))
        return Problem(str(self.path), self.line(*loc), dotted(loc), message)

    def fmu_path(self, unit: str, search: list[Path]) -> Path | None:
        """The unit's FMU: relative to the scenario's folder, then each search folder (None
        for an external unit)."""
        if self.model.units[unit].fmu is None:
            return None
        name = Path(self.model.units[unit].fmu)
        candidates = (
            [name]
            if name.is_absolute()
            else [self.path.parent / name] + [folder / name for folder in search]
        )
        return next((c for c in candidates if c.is_file()), None)


def apply_override(data: dict, assignment: str) -> None:
    """``--set instance.name=value`` (a parameter) or ``--set stop_time=2`` (a top-level key).
    The value is read as YAML (numbers, true/false, strings, [lists])."""
    if "=" not in assignment:
        raise ScenarioError(
            [Problem("--set", None, assignment, "expected KEY=VALUE, e.g. controller.kp[1]=50")]
        )
    key, raw = assignment.split("=", 1)
    try:
        value = load_yaml_text(raw, f"--set {key}") if raw.strip() else ""
    except YamlSourceError as exc:
        raise ScenarioError([Problem("--set", None, key, exc.reason)]) from None
    if "." not in key:
        data[key] = value
        return
    unit, name = key.split(".", 1)
    units = data.setdefault("units", {})
    if unit not in units:
        raise ScenarioError(
            [
                Problem(
                    "--set", None, key, f"no unit {unit!r}; units are {', '.join(units) or 'none'}"
                )
            ]
        )
    if name in (
        "step",
        "fmu",
        "decimation",
        "log",
        "external",
        "timeout",
        "connect_timeout",
        "on_miss",
    ):
        units[unit][name] = value
        return
    inputs = units[unit].get("inputs")
    if isinstance(inputs, dict) and (name in inputs or name.split("[", 1)[0] in inputs):
        inputs[name] = value  # after the file's value of that input: the override wins
    else:
        units[unit].setdefault("parameters", {})[name] = value


def load_scenario(path: str | Path, overrides: list[str] = (), text: str | None = None) -> Scenario:
    """Parse and schema-check a scenario (raises :class:`ScenarioError` with every problem)."""
    path = Path(path)
    origin = None
    if path.suffix == ".ssp" and text is None:  # an SSP archive: its scenario (master/ssp.py)
        from master.ssp import SspError, translate

        try:
            translation = translate(path)
        except SspError as exc:
            raise ScenarioError(exc.problems) from None
        path, origin = translation.path, translation.origin
    try:
        document, data = load_yaml(path, text)
    except YamlSourceError as exc:
        raise ScenarioError([exc.problem()]) from None
    for assignment in overrides:
        apply_override(data, assignment)
    text = text if text is not None else path.read_text()
    try:
        model = ScenarioModel.model_validate(data)
    except ValidationError as exc:
        salvaged, dropped = _salvage(data, exc)
        problems = pydantic_problems(path, document, exc)
        if origin is not None:
            problems = [origin.relocate(p, path) for p in problems]
        raise ScenarioError(
            problems,
            salvaged and Scenario(salvaged, path, document, text, list(overrides), origin),
            dropped,
        ) from None
    return Scenario(model, path, document, text, list(overrides), origin)


# ---- what the schema accepted of a scenario it refused ------------------------------------------

_UNIT_DEFAULTS = {
    "decimation",
    "parameters",
    "inputs",
    "timeout",
    "connect_timeout",
    "on_miss",
}  # keys of a unit that have a default
_TOP_DEFAULTS = {"description", "base_step", "connections", "auto_connect", "events", "viewer"}


def _salvage(data: dict, exc: ValidationError) -> tuple["ScenarioModel | None", frozenset]:
    """``data`` without what the schema refused: a bad parameter, decimation, list item or
    optional key is left out, a bad input value becomes 0 (so the input still counts as given),
    a unit with a bad step or FMU or none is left out. (None, ...) when a required top-level
    key (name, stop_time, units) is wrong: then nothing is left to check."""
    import copy

    data = copy.deepcopy(data)
    dropped_units, drop_items = set(), set()
    for error in exc.errors():
        loc = in_document(data, error["loc"])
        if error["type"] == "missing" and error["loc"][:1] == ("units",):
            loc = tuple(error["loc"][:2])  # the unit lacks fmu or step
        head = loc[:1]
        if head == ("units",) and len(loc) >= 2 and isinstance(data["units"], dict):
            unit = data["units"][loc[1]]
            if len(loc) >= 4 and loc[2] == "inputs":
                unit["inputs"][loc[3]] = 0.0
            elif len(loc) >= 4 and loc[2] == "parameters":
                del unit["parameters"][loc[3]]
            elif len(loc) >= 3 and (
                loc[2] in _UNIT_DEFAULTS or loc[2] not in ("fmu", "external", "interface", "step")
            ):
                del unit[loc[2]]
            else:
                dropped_units.add(loc[1])
        elif head in (("events",), ("connections",)) and len(loc) >= 2:
            drop_items.add(loc[:2])
        elif len(loc) >= 1 and (
            loc[0] in _TOP_DEFAULTS or loc[0] not in ScenarioModel.model_fields
        ):
            data.pop(loc[0], None)
        else:
            return None, frozenset()
    for unit in dropped_units:
        data["units"].pop(unit, None)
    for key, index in sorted(drop_items, reverse=True):
        if isinstance(data.get(key), list):
            del data[key][index]
    try:
        return ScenarioModel.model_validate(data), frozenset(dropped_units)
    except ValidationError:
        return None, frozenset()


# ---- time grid ---------------------------------------------------------------------------------


def to_ns(seconds: float) -> int:
    return int(round(seconds * NS))


def base_step_ns(model: ScenarioModel) -> int:
    """The base step: given, or the greatest common divisor of the unit steps."""
    if model.base_step is not None:
        return to_ns(model.base_step)
    return math.gcd(*[to_ns(u.step) for u in model.units.values()])
