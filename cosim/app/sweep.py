"""Sweeps: many variants of one scenario, run on Dask distributed (``cosim sweep``).

A sweep file names a base scenario and parameter axes; every variant is the base scenario plus
``--set`` overrides, run by :func:`master.run.run_scenario` (the code path of ``cosim run``)::

    name: friction_payload
    scenario: ../scenarios/paper_ctc_twin.yaml   # relative to this file
    stop_time: 1.0                               # optional: overrides the scenario's
    overrides: [drives.fidelity=averaged]        # --set assignments for every variant
    combine: grid        # grid: every combination of the axes; sample: `samples` variants
    samples: 16          # (sample only) number of variants
    seed: 1              # random axes and the sample's picks of list/range axes
    axes:
      controller.kp: [50, 100, 200]                               # explicit values
      mechanics.payload_mass: {range: [0, 10], num: 3}            # linear, ends included
      controller.sample_time: {range: [1.0e-4, 1.0e-3], num: 4, scale: log}
      friction:                                                   # one axis, two parameters
        targets: [drivetrain.T_C, drivetrain.T_brk]
        random: uniform    # value = base * f, f = 1 + U(-0.2, 0.2), one f for all targets
        relative: 0.2      # base: the scenario's value, else the FMU's start value
        num: 3             # (grid only) number of draws
      drivetrain.f_v: {random: normal, mean: 1.0e-3, std: 2.0e-4, num: 2}

Random axes: ``uniform`` (``low``/``high`` or ``relative``), ``normal`` (``mean``/``std``, or
``relative`` = std / base), ``loguniform`` (``low``/``high`` > 0); ``per_element: true`` draws one
factor per array element. Each axis has its own generator seeded by (seed, axis name), so adding
an axis leaves the others' draws unchanged.

Results (``DIR`` = ``-o``, default ``runs/sweeps/<name>``): ``DIR/runs/<key>.mcap`` and
``<key>.json`` per variant, ``DIR/results.csv`` (and ``results.parquet`` when pyarrow is present)
with one row per variant, ``DIR/sweep.json`` (which columns are parameters and metrics). A
variant's key is the sha256 of its resolved scenario, the base file's text and its FMUs' sha256:
a rerun skips variants whose record exists (``ok``, and ``failed`` unless ``retry_failed``);
``error`` (the engine failed: a worker died, an FMU was missing) is always retried.

Engine (docs/sweeps.md, Engine): the client reads each FMU once and scatters its bytes to
the workers; a worker writes them to a cache ``$TMPDIR/cosim-sweep-cache/<sha256>/`` (and the
scenario text likewise), runs the variant into a private temporary MCAP, computes the metrics
and returns the MCAP as bytes; the client writes it into ``DIR``. So remote workers need the
project installed, but no files of the client's. The workers of a LocalCluster (this machine)
store the MCAP and the record into ``DIR`` themselves, and the FMUs reach them directly rather
than through the scheduler. Each variant is submitted as soon as it is planned (the workers
start on the first while the client keys the rest).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import itertools
import json
import logging
import math
import os
import pickle
import re
import signal
import tempfile
import threading
import time
import uuid
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, \
    model_validator

from master.scenario import (Problem, Scenario, ScenarioError, ScenarioModel, apply_override,
                             load_scenario)
from support.atomic import atomic_path, write_text
from support.folder_lock import FolderBusyError, FolderLock
from support.yamlsource import (YamlSourceError, dotted, line_of, load_yaml, plain,
                               pydantic_problems)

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
LOCAL_CLUSTER_CONFIG = {"distributed.worker.profile.enabled": False,
                        "distributed.admin.tick.interval": "500ms",
                        "distributed.admin.system-monitor.interval": "2s",
                        "distributed.admin.system-monitor.gil.enabled": False,
                        "distributed.worker.memory.monitor-interval": "1s",
                        "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}
METRIC_GROUPS = ("err_max", "err_rms", "i_q_peak", "tau_m_peak", "e_dc")
RUN_COLUMNS = ("simulated_s", "wall_s", "wall_loop_s", "rtf")
TEXT_COLUMNS = ("key", "status", "reason", "reused", "worker", "mcap", "overrides")


class SweepError(ScenarioError):
    """A sweep file that cannot run; ``problems`` lists every :class:`Problem` (file:line)."""


# ---- schema ------------------------------------------------------------------------------------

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
            raise ValueError(f"expected exactly one of values, range, random; got "
                             f"{', '.join(kinds) or 'none'}")
        if self.values is not None and not self.values:
            raise ValueError("expected at least one value")
        if self.range is not None:
            if self.num is None:
                raise ValueError("a range needs num (the number of values, ends included)")
            if self.scale == "log" and min(self.range) <= 0:
                raise ValueError(f"a log range needs positive ends, got {list(self.range)}")
        if self.random is None:
            extra = [k for k in ("low", "high", "mean", "std", "relative", "base")
                     if getattr(self, k) is not None] + (["per_element"] if self.per_element
                                                         else [])
            if extra:
                raise ValueError(f"{', '.join(extra)}: only for random axes")
            return self
        return self._check_random()

    def _check_random(self) -> "AxisModel":
        absolute = {"uniform": ("low", "high"), "normal": ("mean", "std"),
                    "loguniform": ("low", "high")}[self.random]
        given = [k for k in ("low", "high", "mean", "std") if getattr(self, k) is not None]
        if self.relative is not None:
            if self.random == "loguniform":
                raise ValueError("relative is for uniform and normal draws")
            if given:
                raise ValueError(f"expected relative or {'/'.join(absolute)}, not both")
        else:
            if sorted(given) != sorted(absolute):
                raise ValueError(f"a {self.random} draw needs {' and '.join(absolute)} "
                                 f"(or relative), got {', '.join(given) or 'none'}")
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
        found.append((("samples",), "samples is for combine: sample (a grid has every "
                                    "combination)"))
    for name, axis in model.axes.items():
        loc = ("axes", name)
        for target in axis.targets or [name]:
            if not TARGET.fullmatch(target):
                found.append((loc, f"target {target!r}: expected UNIT.PARAMETER (e.g. "
                                   "controller.kp or controller.kp[1]) or stop_time"
                                   + ("" if axis.targets else "; or give targets:")))
        if axis.random and model.combine == "grid" and axis.num is None:
            found.append((loc, "a random axis in a grid needs num (the number of draws)"))
        if axis.random and model.combine == "sample" and axis.num is not None:
            found.append((loc, "num has no meaning in a sample (samples sets the number of "
                               "draws)"))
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


# ---- expansion -----------------------------------------------------------------------------

@dataclass
class Variant:
    """One point of the sweep: ``params`` (axis -> value; a relative axis records its factor)
    and the ``--set`` overrides that make it from the base scenario."""

    index: int
    params: dict[str, Any]
    overrides: list[str]


def _plain(value):
    """numpy scalars / arrays -> Python floats / lists (exact)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    return value


def assignment(target: str, value) -> str:
    """``unit.name=<value as JSON>``: JSON is YAML, floats keep every bit (repr)."""
    return f"{target}={json.dumps(_plain(value))}"


def _base_value(scenario: Scenario, target: str, fmu_search: list[Path]):
    """The value a relative axis scales: the scenario's, else the FMU's start value."""
    from master.fmu import FmuDescription, FmuLoadError
    from master.system import expand_name

    if "." not in target:
        return getattr(scenario.model, target)
    unit, name = target.split(".", 1)
    config = scenario.model.units[unit]
    if name == "step":
        return config.step
    if name in config.parameters:
        return config.parameters[name]
    path = scenario.fmu_path(unit, fmu_search)
    if path is None:
        raise ValueError(f"FMU {config.fmu!r} of unit {unit!r} not found (for the base value); "
                         "give base:")
    try:
        desc = FmuDescription(path)
    except FmuLoadError as exc:
        raise ValueError(str(exc)) from None
    names = expand_name(desc, name)
    if not names:
        raise ValueError(f"no variable {name!r} in {path.name}")
    try:
        starts = [float(desc.variables[n].start) for n in names]
    except (TypeError, ValueError):
        raise ValueError(f"{target} has no numeric start value; give base:") from None
    return starts if names != [name] else starts[0]


def _draw_count(axis: AxisModel, model: SweepModel) -> int:
    return model.samples if model.combine == "sample" else axis.num


def _axis_rng(seed: int, name: str, stream: int = 0) -> np.random.Generator:
    return np.random.default_rng([seed, zlib.crc32(name.encode()), stream])


def _random_values(name: str, axis: AxisModel, model: SweepModel, bases: list
                   ) -> list[tuple[Any, list]]:
    """[(recorded value, [value per target])] of a random axis."""
    n = _draw_count(axis, model)
    rng = _axis_rng(model.seed, name)
    if axis.relative is None:
        if axis.random == "uniform":
            draws = rng.uniform(axis.low, axis.high, n)
        elif axis.random == "normal":
            draws = rng.normal(axis.mean, axis.std, n)
        else:
            draws = np.exp(rng.uniform(math.log(axis.low), math.log(axis.high), n))
        return [(float(v), [float(v)] * len(bases)) for v in draws]
    width = max(np.size(b) for b in bases) if axis.per_element else 1
    r = axis.relative
    unit = rng.uniform(-1.0, 1.0, (n, width)) if axis.random == "uniform" else \
        rng.standard_normal((n, width))
    factors = 1.0 + r * unit  # Uniform: base * (1 + U(-r, r)); normal: std = r * |base|
    out = []
    for f in factors:
        values = [_plain(np.asarray(b, dtype=float) * (f if np.ndim(b) else f[0]))
                  for b in bases]
        out.append((f.tolist() if axis.per_element else float(f[0]), values))
    return out


def _discrete_values(axis: AxisModel, n_targets: int) -> list[tuple[Any, list]]:
    if axis.values is not None:
        values = [_plain(v) for v in axis.values]
    elif axis.scale == "log":
        values = np.geomspace(*axis.range, axis.num).tolist()
    else:
        values = np.linspace(*axis.range, axis.num).tolist()
    return [(v, [v] * n_targets) for v in values]


def axis_points(sweep: Sweep, base: Scenario, fmu_search: list[Path]
                ) -> dict[str, list[tuple[Any, list]]]:
    """For each axis, its points [(recorded value, [value per target])]; raises SweepError."""
    problems, points = [], {}
    for name, axis in sweep.model.axes.items():
        targets = axis.targets or [name]
        loc = ("axes", name)
        bad = [t for t in targets if "." in t and t.split(".")[0] not in base.model.units]
        if bad:
            problems.append(sweep.problem(loc, f"no unit {bad[0].split('.')[0]!r} in "
                                               f"{base.path.name}; units are "
                                               f"{', '.join(base.model.units)}"))
            continue
        if axis.random is None:
            points[name] = _discrete_values(axis, len(targets))
            continue
        try:
            bases = [axis.base if axis.base is not None else _base_value(base, t, fmu_search)
                     for t in targets] if axis.relative is not None else [0.0] * len(targets)
            for b in bases:
                if not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                           for x in np.ravel(np.asarray(b, dtype=object))):
                    raise ValueError(f"expected a numeric base value, got {b!r}")
        except ValueError as exc:
            problems.append(sweep.problem(loc, str(exc)))
            continue
        points[name] = _random_values(name, axis, sweep.model, bases)
    if problems:
        raise SweepError(problems)
    return points


def expand(sweep: Sweep, fmu_search: list[Path] = (), stop_time: float | None = None
           ) -> list[Variant]:
    """The sweep's variants, in a stable order (a grid: the last axis varies fastest)."""
    return _expand(sweep, fmu_search, stop_time)[1]


def _expand(sweep: Sweep, fmu_search: list[Path], stop_time: float | None
            ) -> tuple[Scenario, list[Variant]]:
    """(the base scenario with the sweep's own overrides, the variants)."""
    fixed = list(sweep.model.overrides)
    stop = stop_time if stop_time is not None else sweep.model.stop_time
    if stop is not None:
        fixed.append(assignment("stop_time", float(stop)))
    base = load_scenario(sweep.scenario_path, fixed)
    external = [name for name, unit in base.model.units.items() if unit.is_external]
    if external:
        raise ScenarioError([base.problem(("units", external[0], "external"), "a sweep runs "
                                          "its variants side by side; an external unit's "
                                          "client serves one run at a time")])
    points = axis_points(sweep, base, list(fmu_search))
    names = list(points)
    if sweep.model.combine == "grid":
        combos = list(itertools.product(*(points[n] for n in names)))
    else:
        picks = {}
        for name in names:
            axis = sweep.model.axes[name]
            if axis.random:
                picks[name] = points[name]
            else:
                index = _axis_rng(sweep.model.seed, name, 1).integers(
                    len(points[name]), size=sweep.model.samples)
                picks[name] = [points[name][i] for i in index]
        combos = list(zip(*(picks[n] for n in names)))
    variants = []
    for index, combo in enumerate(combos):
        overrides = list(fixed)
        params = {}
        for name, (recorded, values) in zip(names, combo):
            params[name] = recorded
            targets = sweep.model.axes[name].targets or [name]
            overrides += [assignment(t, v) for t, v in zip(targets, values)]
        variants.append(Variant(index, params, overrides))
    return base, variants


# ---- planning: keys and FMUs on the client -------------------------------------------------------

def _sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


class _FileHashes:
    """sha256 of files, each read once (keyed by resolved path, size and mtime)."""

    def __init__(self):
        self._cache: dict[tuple, str] = {}

    def __call__(self, path: Path) -> str:
        stat = path.stat()
        key = (str(path), stat.st_size, stat.st_mtime_ns)
        if key not in self._cache:
            self._cache[key] = _sha256_bytes(path.read_bytes())
        return self._cache[key]


@dataclass
class PlannedVariant:
    variant: Variant
    key: str  # sha256 hex of the resolved variant
    fmus: dict[str, tuple[str, Path]] = field(default_factory=dict)  # unit -> (sha256, path)
    status: str | None = None  # set when the client already knows the outcome
    reason: str = ""

    @property
    def short(self) -> str:
        return self.key[:16]


def variant_key(model: ScenarioModel, scenario_text: str, fmu_sha: dict[str, str]) -> str:
    """sha256 of what determines a run: resolved scenario, base file text, FMU contents."""
    blob = json.dumps({"v": KEY_VERSION, "scenario": model.model_dump(mode="json"),
                       "text": _sha256_bytes(scenario_text.encode()), "fmus": fmu_sha},
                      sort_keys=True)
    return _sha256_bytes(blob.encode())


def _copy(data: dict) -> dict:
    """A deep copy of plain YAML data (pickle: ~5x faster than copy.deepcopy)."""
    return pickle.loads(pickle.dumps(data, pickle.HIGHEST_PROTOCOL))


def _resolved_base(data: dict, fixed: list[str]) -> dict | None:
    """The base scenario's data with the overrides every variant shares, or None if they fail
    (each variant then reports the failure itself)."""
    resolved = _copy(data)
    try:
        for a in fixed:
            apply_override(resolved, a)
    except ScenarioError:
        return None
    return resolved


def iter_plan(sweep: Sweep, variants: list[Variant], fmu_search: list[Path] = (),
              base_file: Scenario | None = None):
    """Resolve each variant's scenario and FMUs on this machine and key it, one at a time (so
    an engine can start on the first variants while the others are planned). ``base_file``:
    the sweep's scenario as :func:`_expand` read it (else it is read again)."""
    path = sweep.scenario_path
    if base_file is not None and base_file.document is not None:
        data, text = plain(base_file.document), base_file.text
    else:
        _, data = load_yaml(path)
        text = path.read_text()
    hashes = _FileHashes()
    # the overrides all variants share (sweep overrides, stop time) are applied once
    fixed = os.path.commonprefix([v.overrides for v in variants]) if len(variants) > 1 else []
    base = _resolved_base(data, fixed)
    found: dict[str, Path | None] = {}  # the FMU file of each `fmu:` entry
    for variant in variants:
        try:
            resolved, todo = ((_copy(base), variant.overrides[len(fixed):])
                              if base is not None else (_copy(data), variant.overrides))
            for a in todo:
                apply_override(resolved, a)
            model = ScenarioModel.model_validate(resolved)
        except (ScenarioError, ValidationError):
            try:  # the same checks again, for the file:line message
                load_scenario(path, variant.overrides, text)
                reason = "invalid scenario"
            except ScenarioError as exc:
                reason = str(exc)
            key = _sha256_bytes(json.dumps({"v": KEY_VERSION, "overrides": variant.overrides,
                                            "text": text}).encode())
            yield PlannedVariant(variant, key, status="failed", reason=reason)
            continue
        scenario = Scenario(model, path, None, text, list(variant.overrides))
        fmus, missing = {}, []
        for unit in model.units:
            name = model.units[unit].fmu
            if name not in found:
                found[name] = scenario.fmu_path(unit, list(fmu_search))
            fmu = found[name]
            if fmu is None:
                missing.append(f"{unit}: FMU {model.units[unit].fmu!r} not found")
            else:
                fmus[unit] = (hashes(fmu), fmu)
        key = variant_key(model, text, {u: s for u, (s, _) in fmus.items()})
        item = PlannedVariant(variant, key, fmus)
        if missing:
            item.status, item.reason = "error", "; ".join(missing) + " (run `cosim build`)"
        yield item


# ---- the task: runs on a worker (or in this process) ---------------------------------------------

def _cache_file(sha: str, name: str, data: bytes) -> Path:
    """``$TMPDIR/cosim-sweep-cache/<sha>/<name>``, written once (atomically) per machine."""
    folder = Path(tempfile.gettempdir()) / CACHE_DIR_NAME / sha
    target = folder / name
    if not target.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        partial = folder / f".{name}.{uuid.uuid4().hex}.part"
        partial.write_bytes(data)
        os.replace(partial, target)
    return target


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return "local"


_UNIT_POOL = None  # this process's master.pool.UnitPool: the loaded FMUs kept between variants


def unit_pool():
    """The pool of loaded FMU instances that the variants run in this process (a Dask worker,
    or the client for a serial sweep) share: each variant after the first of a scenario resets
    the units (fmi2Reset) instead of loading and instantiating them (master.pool)."""
    global _UNIT_POOL
    if _UNIT_POOL is None:
        from master.pool import UnitPool

        _UNIT_POOL = UnitPool()
    return _UNIT_POOL


def run_variant(job: dict, scenario_text: str, fmus: dict[str, tuple[str, str, bytes]]) -> dict:
    """Run one variant; returns its record (status, reason, run figures, metrics) with the MCAP
    as ``mcap_bytes``, or, when ``job["out_dir"]`` is set (the sweep folder, on a file system
    this process shares with the client), with both stored there (:func:`_store`). ``job``:
    key, overrides, scenario_file (base file name), scenario_label (its path on the client, for
    messages), out_dir; ``fmus``: unit -> (sha256, file name, bytes)."""
    from master.run import run_scenario
    from master.schedule import SimulationError

    start = time.perf_counter()
    scenario = _cache_file(_sha256_bytes(scenario_text.encode()), job["scenario_file"],
                           scenario_text.encode())
    fmu_overrides = [assignment(f"{unit}.fmu", str(_cache_file(sha, name, data)))
                     for unit, (sha, name, data) in fmus.items()]
    record = {"key": job["key"], "status": "ok", "reason": "", "worker": _worker_name()}
    with tempfile.TemporaryDirectory(prefix="cosim-variant-") as tmp:
        output = Path(tmp) / "run.mcap"
        summary = None
        try:
            summary = run_scenario(scenario, output, job["overrides"] + fmu_overrides,
                                   progress=False,
                                   pool=unit_pool() if job.get("reuse_units", True) else None)
        except ScenarioError as exc:
            record["status"], record["reason"] = "failed", str(exc)
        except SimulationError as exc:
            if exc.interrupted:  # Ctrl-C (a serial sweep): the sweep stops, no result
                raise KeyboardInterrupt from None
            record["status"], record["reason"] = "failed", str(exc)
            summary = getattr(exc, "summary", None)
        record["reason"] = record["reason"].replace(str(scenario), job["scenario_label"])
        if summary is not None:
            record.update(simulated_s=summary.simulated_s, wall_s=summary.wall_total_s,
                          wall_loop_s=summary.wall_loop_s, rtf=summary.real_time_factor)
        if record["status"] == "ok":
            record["metrics"] = variant_metrics(output)
        record["mcap_bytes"] = output.read_bytes() if output.is_file() else b""
    record["task_s"] = time.perf_counter() - start
    if job.get("out_dir"):
        record = _store(Path(job["out_dir"]), job["key"][:16], record)
    if summary is not None and summary.interrupt_pending:  # a serial sweep: this one is done
        raise KeyboardInterrupt  # (and stored, when out_dir is given), the sweep stops
    return record


# ---- metrics -------------------------------------------------------------------------------------

def variant_metrics(mcap: str | Path) -> dict[str, float]:
    """Metrics of a run from its MCAP (at the recorded rate):

    - ``err_max[j]``, ``err_rms[j]``: max |e_j| and sqrt(mean(e_j^2)) of the controller's
      tracking error ``err`` [rad] over the recorded samples, j = 1..6;
    - ``i_q_peak[j]`` [A], ``tau_m_peak[j]`` [N*m]: max |i_q|, max |tau_m| of the drives unit
      (the unit recording both);
    - ``e_dc`` [J]: the drives' DC-bus energy at the last sample.
    Signals a scenario does not record are left out."""
    from master.mcap_info import find_unit_channels

    control, drives = (None if channel is None else channel[1] for channel in
                       find_unit_channels(mcap, ("err",), ("i_q", "tau_m")))
    metrics: dict[str, float] = {}

    def per_joint(name: str, values: np.ndarray) -> None:
        for j, v in enumerate(np.atleast_1d(values), start=1):
            metrics[f"{name}[{j}]"] = float(v)

    if control is not None:
        err = np.asarray(control["err"], dtype=float).reshape(len(control["err"]), -1)
        if len(err):
            per_joint("err_max", np.max(np.abs(err), axis=0))
            per_joint("err_rms", np.sqrt(np.mean(err ** 2, axis=0)))
    if drives is not None:
        if len(drives["i_q"]):
            per_joint("i_q_peak", np.max(np.abs(drives["i_q"]), axis=0))
            per_joint("tau_m_peak", np.max(np.abs(drives["tau_m"]), axis=0))
        if "e_dc" in drives and len(drives["e_dc"]):
            last = np.atleast_1d(drives["e_dc"][-1])
            if last.size == 1:
                metrics["e_dc"] = float(last[0])
            else:
                per_joint("e_dc", last)
    return metrics


# ---- the sweep -----------------------------------------------------------------------------------

@dataclass
class SweepResult:
    out_dir: Path
    rows: list[dict]  # one per variant, in the sweep's order (see ``columns``)
    columns: list[str]
    parameters: list[str]
    metrics: list[str]
    ran: int  # variants run now
    skipped: int  # variants whose record was reused
    wall_s: float
    table_csv: Path
    table_parquet: Path | None

    def count(self, status: str) -> int:
        return sum(row["status"] == status for row in self.rows)


def _records_dir(out_dir: Path) -> Path:
    return out_dir / "runs"


def _load_record(out_dir: Path, item: PlannedVariant) -> dict | None:
    path = _records_dir(out_dir) / f"{item.short}.json"
    try:
        record = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if record.get("key") != item.key:
        return None
    if record.get("mcap") and not (out_dir / record["mcap"]).is_file():
        return None
    return record


def _store(out_dir: Path, short: str, record: dict) -> dict:
    """Write the MCAP and the record of variant ``short`` (atomically); returns the record
    without the bytes."""
    folder = _records_dir(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    data = record.pop("mcap_bytes", b"")
    if data:
        mcap = folder / f"{short}.mcap"
        with atomic_path(mcap) as partial:
            partial.write_bytes(data)
        record["mcap"] = str(mcap.relative_to(out_dir))
    if record["status"] in ("ok", "failed"):  # "error" is not a result: retried next time
        write_text(folder / f"{short}.json", json.dumps(record, indent=1))
    return record


def _job(item: PlannedVariant, sweep: Sweep, out_dir: Path | None, reuse: bool = True) -> dict:
    """What a task needs of a variant; ``out_dir``: the sweep folder when the task runs on
    this machine (it stores its results there itself), else None (it returns them);
    ``reuse``: run in the process's loaded units (:func:`unit_pool`)."""
    return {"key": item.key, "overrides": item.variant.overrides,
            "reuse_units": reuse,
            "scenario_file": sweep.scenario_path.name,
            "scenario_label": str(sweep.scenario_path),
            "out_dir": str(out_dir.resolve()) if out_dir is not None else None}


class _Bar:
    """rich progress over the variants to run (only when asked or on a terminal, never under
    CI); its total grows as planning finds variants not done before."""

    def __init__(self, label: str, enabled: bool):
        self.bar = None
        self.label, self.enabled = label, enabled
        self.total = self.failed = 0

    def expect(self, n: int) -> None:
        self.total += n
        if self.bar is None and self.enabled:
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn,
                                       TimeRemainingColumn)

            self.bar = Progress(TextColumn(f"[bold]{self.label}"), BarColumn(),
                                MofNCompleteColumn(),
                                TextColumn("{task.fields[failed]} failed"),
                                TimeRemainingColumn(), transient=True)
            self.bar.start()
            self.task = self.bar.add_task("sweep", total=self.total, failed=0)
        elif self.bar is not None:
            self.bar.update(self.task, total=self.total)

    def advance(self, record: dict) -> None:
        self.failed += record["status"] != "ok"
        if self.bar is not None:
            self.bar.update(self.task, advance=1, failed=self.failed)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A distributed Client: of the cluster at ``scheduler``, else of a LocalCluster with one
    single-threaded worker process per core (``workers`` overrides the count)."""
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler)
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    # no dashboard; its HTTP server (health checks) on a free port, not the usual 8787
    with dask.config.set(LOCAL_CLUSTER_CONFIG):
        with _sigint_ignored():
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None,
                                   scheduler_kwargs={"dashboard_address": ":0"},
                                   silence_logs=logging.ERROR)
        with cluster, Client(cluster) as client:
            yield client


@contextlib.contextmanager
def _sigint_ignored():
    """SIGINT ignored while the LocalCluster starts its worker processes, which keep that: a
    Ctrl-C at the terminal (sent to every process of the group) reaches the client alone,
    which stops the sweep (see run_sweep), not the workers in the middle of a variant."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class _SerialEngine:
    """Runs each variant in this process as it is submitted (storing its results itself)."""

    def __init__(self, sweep: Sweep, text: str, on_done, out_dir: Path):
        self.sweep, self.text, self.on_done, self.out_dir = sweep, text, on_done, out_dir
        self.blobs: dict[str, bytes] = {}

    def submit(self, item: PlannedVariant) -> None:
        fmus = {}
        for unit, (sha, path) in item.fmus.items():
            if sha not in self.blobs:
                self.blobs[sha] = Path(path).read_bytes()
            fmus[unit] = (sha, Path(path).name, self.blobs[sha])
        self.on_done(item, run_variant(_job(item, self.sweep, self.out_dir, self.reuse),
                                       self.text, fmus),
                     stored=True)

    def finish(self) -> None:
        pass

    def cancel(self) -> None:
        pass


class _DaskEngine:
    """Submits each variant to the cluster as it is planned; ``finish`` collects the results
    as they complete (a failed task is recorded as an engine error, the sweep goes on)."""

    def __init__(self, client, sweep: Sweep, text: str, on_done, out_dir: Path):
        from distributed import LocalCluster, as_completed

        self.client, self.sweep, self.text, self.on_done = client, sweep, text, on_done
        self.shipped = {}  # sha -> Future of the FMU's bytes (each sent once, kept on workers)
        self.items = {}  # Future -> PlannedVariant
        self.done = as_completed()
        # Workers on this machine (a LocalCluster) store their results in the sweep folder
        # themselves, and the client reads the record from there: no MCAP bytes through the
        # sockets and no fetching of the result (two round trips: ~7 ms CPU per variant); the
        # FMUs go straight to them, not through the scheduler. Other clusters: the task returns
        # the MCAP bytes, fetched as Dask does by default.
        local = isinstance(getattr(client, "cluster", None), LocalCluster)
        self.out_dir = out_dir if local else None
        self.direct = True if local else None

    def _ship(self, item: PlannedVariant) -> None:
        """Scatter the FMUs not on the workers yet, all in one round trip."""
        new = {sha: path for sha, path in item.fmus.values() if sha not in self.shipped}
        if new:
            blobs = [Path(path).read_bytes() for path in new.values()]
            self.shipped.update(zip(new, self.client.scatter(blobs, broadcast=True,
                                                             direct=self.direct)))

    def submit(self, item: PlannedVariant) -> None:
        self._ship(item)
        fmus = {unit: (sha, Path(path).name, self.shipped[sha])
                for unit, (sha, path) in item.fmus.items()}
        job = _job(item, self.sweep, self.out_dir, self.reuse)
        future = self.client.submit(run_variant, job,
                                    self.text, fmus, pure=False,
                                    key=f"cosim-variant-{item.short}-{uuid.uuid4().hex[:8]}")
        self.items[future] = item
        self.done.add(future)

    def finish(self) -> None:
        try:
            for future in self.done:
                item = self.items.pop(future)
                record, stored = self._result(future, item)
                future.release()
                self.on_done(item, record, stored=stored)
        finally:
            self.cancel()

    def _result(self, future, item: PlannedVariant) -> tuple[dict, bool]:
        """(the variant's record, whether it is in the sweep folder already)."""
        if self.out_dir is not None and future.status == "finished":
            record = _load_record(self.out_dir, item)  # the worker stored it
            if record is not None:
                return record, True
        try:
            return self.client.gather(future, direct=self.direct), False
        except Exception as exc:  # a worker died, or the task raised: record it, go on
            return {"key": item.key, "status": "error",
                    "reason": f"{type(exc).__name__}: {exc}"}, False

    def cancel(self) -> None:
        if self.items:
            self.client.cancel(list(self.items))
            self.items.clear()


def run_sweep(sweep: Sweep | str | Path, out_dir: str | Path | None = None, *,
              scheduler: str | None = None, workers: int | None = None, client=None,
              serial: bool = False, fmu_search: list[Path] = (), stop_time: float | None = None,
              retry_failed: bool = False, progress: bool | None = None,
              reuse_units: bool = True) -> SweepResult:
    """Run every variant not done yet and write the results table.

    Engine: ``client`` (a distributed.Client to reuse), else ``scheduler`` (address of a
    running cluster), else a LocalCluster of ``workers`` processes (default: one per core);
    ``serial=True`` runs in this process without Dask. Variants are submitted as they are
    planned; no cluster is started when every variant is already done. ``reuse_units``: each
    process keeps its loaded FMUs between variants (:func:`unit_pool`; False loads them
    afresh for every variant). Raises SweepError / ScenarioError for a bad sweep."""
    from master.run import show_progress

    start = time.perf_counter()
    sweep = sweep if isinstance(sweep, Sweep) else load_sweep(sweep)
    out_dir = Path(out_dir) if out_dir else Path("runs") / "sweeps" / sweep.model.name
    fmu_search = [Path(p) for p in fmu_search]
    base_file, variants = _expand(sweep, fmu_search, stop_time)
    try:
        lock = FolderLock(out_dir)
    except FolderBusyError:
        raise SweepError([Problem("-o", None, str(out_dir), "another sweep is writing into "
                                  "this folder now (it is locked): wait for it, or choose "
                                  "another -o")]) from None
    with lock:  # held until the table is written
        text = base_file.text
        records: dict[str, dict] = {}
        planned, seen = [], set()
        bar = _Bar(sweep.model.name, progress if progress is not None else show_progress())

        ctrl_c = _CtrlC()

        def on_done(item: PlannedVariant, record: dict, stored: bool = False) -> None:
            records[item.key] = record if stored else _store(out_dir, item.short, record)
            bar.advance(record)
            ctrl_c.check()

        engine = _LazyEngine(sweep, text, on_done, out_dir, serial, client, scheduler, workers,
                             reuse_units)
        interrupted = False
        try:
            with ctrl_c, engine:
                for item in iter_plan(sweep, variants, fmu_search, base_file):
                    planned.append(item)
                    if item.key in seen:
                        continue
                    seen.add(item.key)
                    record = _known_record(out_dir, item, retry_failed)
                    if record is None:
                        bar.expect(1)
                        engine.submit(item)
                    else:
                        records[item.key] = record
                    ctrl_c.check()
                engine.finish()
        except KeyboardInterrupt:
            interrupted = True
            # the table lists every variant: those not planned yet are planned now (an interrupt
            # inside the plan's generator ended it)
            with contextlib.suppress(KeyboardInterrupt):
                planned.extend(iter_plan(sweep, variants[len(planned):], fmu_search, base_file))
        finally:
            bar.close()
            _stored_meanwhile(out_dir, planned, records)
            result = _write_results(sweep, out_dir, planned, records, engine.submitted,
                                    time.perf_counter() - start,
                                    "interrupted" if interrupted else "not run")
        if interrupted:
            raise SweepInterrupted(result)
        return result


class _CtrlC:
    """Ctrl-C during a sweep, outside a variant's run (which takes it itself; SIGTERM: the
    same, by master.run.terminate_as_interrupt): the KeyboardInterrupt Python raises,
    remembered, so that one raised where Python drops it (in a finalizer: "Exception ignored
    in ...") still stops the sweep after the variant. A context that installs it (main thread
    only: elsewhere signals do not arrive)."""

    def __init__(self):
        self.pressed = False
        self.previous = None

    def __call__(self, signum, frame) -> None:
        self.pressed = True
        raise KeyboardInterrupt

    def check(self) -> None:
        if self.pressed:
            raise KeyboardInterrupt

    def __enter__(self) -> "_CtrlC":
        if threading.current_thread() is threading.main_thread():
            self.previous = signal.signal(signal.SIGINT, self)
        return self

    def __exit__(self, *exc) -> None:
        if self.previous is not None:
            signal.signal(signal.SIGINT, self.previous)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped a sweep: ``result`` is its table as far as it got (the variants not
    finished have status error, reason interrupted, and run when the sweep runs again)."""

    def __init__(self, result: "SweepResult"):
        super().__init__("sweep interrupted")
        self.result = result


def _stored_meanwhile(out_dir: Path, planned: list[PlannedVariant], records: dict) -> None:
    """Add the records of variants that workers stored in the sweep folder but the client has
    not collected (the sweep stopped before it did)."""
    for item in planned:
        if item.key not in records and (record := _load_record(out_dir, item)) is not None:
            records[item.key] = record


def _known_record(out_dir: Path, item: PlannedVariant, retry_failed: bool) -> dict | None:
    """The record of a variant that needs no run (done before, or failed in planning), else
    None."""
    old = _load_record(out_dir, item)
    if old is not None and (old["status"] == "ok" or not retry_failed):
        return {**old, "reused": True}
    if item.status == "failed":
        return _store(out_dir, item.short, {"key": item.key, "status": "failed",
                                      "reason": item.reason})
    if item.status == "error":
        return {"key": item.key, "status": "error", "reason": item.reason}
    return None


class _LazyEngine:
    """The sweep's engine, started at the first variant to run (no cluster when none is);
    as a context: a LocalCluster it started is closed at the end, unfinished variants are
    cancelled on an exception."""

    def __init__(self, sweep: Sweep, text: str, on_done, out_dir: Path, serial: bool, client,
                 scheduler: str | None, workers: int | None, reuse: bool = True):
        self.sweep, self.text, self.on_done, self.out_dir = sweep, text, on_done, out_dir
        self.reuse = reuse
        self.serial, self.client = serial, client
        self.scheduler, self.workers = scheduler, workers
        self.stack = contextlib.ExitStack()
        self.engine = None
        self.submitted = 0
        self.local_pids: list[int] = []

    def submit(self, item: PlannedVariant) -> None:
        if self.engine is None:
            if self.serial:
                self.engine = _SerialEngine(self.sweep, self.text, self.on_done, self.out_dir)
                self.engine.reuse = self.reuse
            else:
                client = self.client
                if client is None:
                    client = self.stack.enter_context(dask_client(self.scheduler, self.workers))
                    if self.scheduler is None:  # our LocalCluster: its worker processes
                        self.local_pids = list(client.run(os.getpid).values())
                self.engine = _DaskEngine(client, self.sweep, self.text, self.on_done,
                                          self.out_dir)
                self.engine.reuse = self.reuse
        self.submitted += 1
        self.engine.submit(item)

    def finish(self) -> None:
        if self.engine is not None:
            self.engine.finish()

    def __enter__(self) -> "_LazyEngine":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None and issubclass(exc_type, KeyboardInterrupt):
            self._stop_local_workers()  # at once: what they run now is not waited for
        try:
            if exc_type is not None and self.engine is not None:
                self.engine.cancel()
        finally:
            self.stack.close()

    def _stop_local_workers(self) -> None:
        """Kill the worker processes of the LocalCluster this sweep started (a variant they
        run now is not stored, and runs again next time)."""
        if self.local_pids:  # the scheduler's complaints of workers lost on purpose: silence
            logging.getLogger("distributed").setLevel(logging.CRITICAL)
        for pid in self.local_pids:
            with contextlib.suppress(OSError):
                os.kill(pid, signal.SIGKILL)


# ---- the table -----------------------------------------------------------------------------------

def _metric_order(name: str) -> tuple:
    base, _, index = name.partition("[")
    group = METRIC_GROUPS.index(base) if base in METRIC_GROUPS else len(METRIC_GROUPS)
    return group, base, int(index.rstrip("]") or 0)


def _write_results(sweep: Sweep, out_dir: Path, planned: list[PlannedVariant],
                   records: dict[str, dict], ran: int, wall_s: float,
                   missing: str = "not run") -> SweepResult:
    parameters = list(sweep.model.axes)
    metric_names = sorted({m for r in records.values() for m in r.get("metrics", {})},
                          key=_metric_order)
    columns = ["variant", "key", "status", "reason", *parameters, *RUN_COLUMNS, *metric_names,
               "reused", "worker", "task_s", "mcap", "overrides"]
    rows = []
    for item in planned:
        record = records.get(item.key, {"status": "error", "reason": missing})
        row = {"variant": item.variant.index, "key": item.short, "status": record["status"],
               "reason": record.get("reason", ""), **item.variant.params}
        row.update({c: record.get(c) for c in (*RUN_COLUMNS, "worker", "task_s", "mcap")})
        row.update({m: record.get("metrics", {}).get(m) for m in metric_names})
        row["reused"] = bool(record.get("reused"))
        row["overrides"] = item.variant.overrides
        rows.append(row)
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / "results.csv"
    _write_csv(csv_path, columns, rows)
    parquet_path = _write_parquet(out_dir / "results.parquet", columns, rows)
    index = {"name": sweep.model.name, "sweep_file": str(sweep.path),
             "scenario": str(sweep.scenario_path), "combine": sweep.model.combine,
             "variants": len(planned), "parameters": parameters,
             "relative_axes": [n for n, a in sweep.model.axes.items() if a.relative is not None],
             "metrics": [*metric_names, *RUN_COLUMNS], "columns": columns}
    write_text(out_dir / "sweep.json", json.dumps(index, indent=1))
    return SweepResult(out_dir, rows, columns, parameters, metric_names, ran,
                       sum(bool(r.get("reused")) for r in records.values()), wall_s, csv_path,
                       parquet_path)


def cell(value) -> str:
    """A table cell as text: numbers exactly (repr), strings as they are, lists as JSON."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return ""
    if isinstance(value, str):
        return value
    return json.dumps(value)


def _write_csv(path: Path, columns: list[str], rows: list[dict]) -> None:
    with atomic_path(path) as partial, partial.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        writer.writerows([cell(row.get(c)) for c in columns] for row in rows)


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _write_parquet(path: Path, columns: list[str], rows: list[dict]) -> Path | None:
    """results.parquet: numeric columns as float64 (variant as int64), others as text."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    arrays = {}
    for column in columns:
        values = [row.get(column) for row in rows]
        present = [v for v in values if v is not None]
        if column == "variant":
            arrays[column] = pa.array(values, pa.int64())
        elif present and all(_is_number(v) for v in present):
            arrays[column] = pa.array([None if v is None else float(v) for v in values],
                                      pa.float64())
        else:
            arrays[column] = pa.array([None if v is None else cell(v) for v in values],
                                      pa.string())
    with atomic_path(path) as partial:
        pq.write_table(pa.table(arrays), partial)
    return path


def read_results(sweep_dir: str | Path) -> tuple[dict, list[dict]]:
    """(sweep.json index, rows of results.csv with numbers as floats) of a sweep folder."""
    sweep_dir = Path(sweep_dir)
    try:
        index = json.loads((sweep_dir / "sweep.json").read_text())
        with (sweep_dir / "results.csv").open(newline="") as handle:
            raw = list(csv.DictReader(handle))
    except (OSError, ValueError) as exc:
        raise ValueError(f"{sweep_dir}: expected a sweep folder (sweep.json, results.csv): "
                         f"{exc}") from None
    rows = []
    for row in raw:
        parsed = {}
        for key, text in row.items():
            if key in TEXT_COLUMNS:
                parsed[key] = text
                continue
            try:
                parsed[key] = float(text) if text != "" else None
            except ValueError:
                parsed[key] = text
        rows.append(parsed)
    return index, rows
