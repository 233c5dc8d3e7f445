"""A sweep file: its schema (pydantic) and loading with file:line problems; the constants
of a sweep (docs/sweeps.md)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from master.scenario import Problem, ScenarioError
from support.yamlsource import YamlSourceError, dotted, line_of, load_yaml, pydantic_problems

KEY_VERSION = 1  # bump when what a record holds changes: old records are then run again
Scalar = Union[bool, int, float, str]
Value = Union[Scalar, list[Scalar]]
TARGET = re.compile(r"[A-Za-z_]\w*\.[A-Za-z_]\w*(\[\d+\])?|stop_time")
CACHE_DIR_NAME = "cosim-sweep-cache"
# A LocalCluster for variants of ~0.1-10 s: no statistical profiler sampling the task every
# 10 ms, slower housekeeping ticks (blocked-loop checks, system and memory monitors), no GIL
# sampling thread (when gilknocker is installed). On an idle 2-core machine these took ~9 % of
# a core (measured: benchmarks/bench_sweep.py). The workers keep Dask's single-threaded BLAS /
# OpenMP environment but not its MALLOC_TRIM_THRESHOLD_: that hands numpy's freed buffers back
# to the OS at once, and a variant then took ~2000 page faults instead of ~300 (+10 ms system
# time); a variant's memory is small and freed when it ends.
LOCAL_CLUSTER_CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "500ms",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.system-monitor.gil.enabled": False,
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
}
METRIC_GROUPS = ("err_max", "err_rms", "i_q_peak", "tau_m_peak", "e_dc")
RUN_COLUMNS = ("simulated_s", "wall_s", "wall_loop_s", "rtf")
TEXT_COLUMNS = ("key", "status", "reason", "reused", "worker", "mcap", "overrides")


class SweepError(ScenarioError):
    """A sweep file that cannot run; ``problems`` lists every :class:`Problem` (file:line)."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class AxisModel(_Strict):
    """One swept axis: explicit values, a range, or seeded random draws."""

    targets: list[str] | None = None  # default: the axis name itself
    values: list[Value] | None = None
    range: tuple[float, float] | None = None
    num: int | None = Field(default=None, ge=1)
    scale: Literal["linear", "log"] = "linear"
    random: Literal["uniform", "normal", "loguniform"] | None = None
    low: float | None = None
    high: float | None = None
    mean: float | None = None
    std: float | None = Field(default=None, ge=0)
    relative: float | None = Field(default=None, ge=0)
    base: Union[float, list[float], None] = None
    per_element: bool = False

    @model_validator(mode="after")
    def _one_kind(self) -> "AxisModel":
        kinds = [k for k in ("values", "range", "random") if getattr(self, k) is not None]
        if len(kinds) != 1:
            raise ValueError(
                f"expected exactly one of values, range, random; got {', '.join(kinds) or 'none'}"
            )
        if self.values is not None and not self.values:
            raise ValueError("expected at least one value")
        if self.range is not None:
            if self.num is None:
                raise ValueError("a range needs num (the number of values, ends included)")
            if self.scale == "log" and min(self.range) <= 0:
                raise ValueError(f"a log range needs positive ends, got {list(self.range)}")
        if self.random is None:
            extra = [
                k
                for k in ("low", "high", "mean", "std", "relative", "base")
                if getattr(self, k) is not None
            ] + (["per_element"] if self.per_element else [])
            if extra:
                raise ValueError(f"{', '.join(extra)}: only for random axes")
            return self
        return self._check_random()

    def _check_random(self) -> "AxisModel":
        absolute = {
            "uniform": ("low", "high"),
            "normal": ("mean", "std"),
            "loguniform": ("low", "high"),
        }[self.random]
        given = [k for k in ("low", "high", "mean", "std") if getattr(self, k) is not None]
        if self.relative is not None:
            if self.random == "loguniform":
                raise ValueError("relative is for uniform and normal draws")
            if given:
                raise ValueError(f"expected relative or {'/'.join(absolute)}, not both")
        else:
            if sorted(given) != sorted(absolute):
                raise ValueError(
                    f"a {self.random} draw needs {' and '.join(absolute)} "
                    f"(or relative), got {', '.join(given) or 'none'}"
                )
            if self.base is not None or self.per_element:
                raise ValueError("base and per_element go with relative")
            if self.random != "normal" and not self.low < self.high:
                raise ValueError(f"expected low < high, got {self.low} and {self.high}")
            if self.random == "loguniform" and self.low <= 0:
                raise ValueError(f"a loguniform draw needs low > 0, got {self.low}")
        return self


class SweepModel(_Strict):
    name: str
    description: str = ""
    scenario: str
    stop_time: float | None = Field(default=None, gt=0)
    overrides: list[str] = []
    combine: Literal["grid", "sample"] = "grid"
    samples: int | None = Field(default=None, ge=1)
    seed: int = Field(default=0, ge=0)
    axes: dict[str, AxisModel]

    @field_validator("axes", mode="before")
    @classmethod
    def _shorthand(cls, axes):
        if isinstance(axes, dict):
            return {name: {"values": a} if isinstance(a, list) else a for name, a in axes.items()}
        return axes

    @field_validator("axes")
    @classmethod
    def _some(cls, axes: dict) -> dict:
        if not axes:
            raise ValueError("a sweep needs at least one axis")
        return axes


def _cross_checks(model: SweepModel) -> list[tuple[tuple, str]]:
    """(location, message) of what the schema alone cannot see: targets, combine vs axes."""
    found = []
    if model.combine == "sample" and model.samples is None:
        found.append((("combine",), "combine: sample needs samples (the number of variants)"))
    if model.combine == "grid" and model.samples is not None:
        found.append(
            (("samples",), "samples is for combine: sample (a grid has every combination)")
        )
    for name, axis in model.axes.items():
        loc = ("axes", name)
        for target in axis.targets or [name]:
            if not TARGET.fullmatch(target):
                found.append(
                    (
                        loc,
                        f"target {target!r}: expected UNIT.PARAMETER (e.g. "
                        "controller.kp or controller.kp[1]) or stop_time"
                        + ("" if axis.targets else "; or give targets:"),
                    )
                )
        if axis.random and model.combine == "grid" and axis.num is None:
            found.append((loc, "a random axis in a grid needs num (the number of draws)"))
        if axis.random and model.combine == "sample" and axis.num is not None:
            found.append((loc, "num has no meaning in a sample (samples sets the number of draws)"))
    return found


@dataclass
class Sweep:
    """A parsed sweep file with where each key came from."""

    model: SweepModel
    path: Path
    document: Any
    text: str

    @property
    def scenario_path(self) -> Path:
        """The base scenario: a file relative to the sweep file, else a shipped one by name."""
        from cosim.app.locations import SCENARIO_DIR, shipped

        path = Path(self.model.scenario)
        path = path if path.is_absolute() else self.path.parent / path
        if not path.is_file() and self.model.scenario in shipped(SCENARIO_DIR):
            return shipped(SCENARIO_DIR)[self.model.scenario]
        return path

    def problem(self, loc: tuple, message: str) -> Problem:
        line = line_of(self.document, loc) if self.document is not None else None
        return Problem(str(self.path), line, dotted(loc), message)


def load_sweep(path: str | Path, text: str | None = None) -> Sweep:
    """Parse and schema-check a sweep file (raises :class:`SweepError` with every problem)."""
    path = Path(path)
    try:
        document, data = load_yaml(path, text)
    except YamlSourceError as exc:
        raise SweepError([exc.problem()]) from None
    try:
        model = SweepModel.model_validate(data)
    except ValidationError as exc:
        raise SweepError(pydantic_problems(path, document, exc)) from None
    sweep = Sweep(model, path, document, text if text is not None else path.read_text())
    problems = [sweep.problem(loc, message) for loc, message in _cross_checks(model)]
    if not sweep.scenario_path.is_file():
        problems.append(sweep.problem(("scenario",), f"no scenario file {sweep.scenario_path}"))
    if problems:
        raise SweepError(problems)
    return sweep
