"""A sweep's variants: the axes' values (explicit, ranges, seeded draws from the FMU's or the
scenario's base values), crossed or sampled into --set overrides."""

from __future__ import annotations

import itertools
import json
import math
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cosim.app.sweep_schema import AxisModel, Sweep, SweepError, SweepModel
from master.scenario import Scenario, ScenarioError, load_scenario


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
        raise ValueError(
            f"FMU {config.fmu!r} of unit {unit!r} not found (for the base value); give base:"
        )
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


def _random_values(
    name: str, axis: AxisModel, model: SweepModel, bases: list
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
    unit = (
        rng.uniform(-1.0, 1.0, (n, width))
        if axis.random == "uniform"
        else rng.standard_normal((n, width))
    )
    factors = 1.0 + r * unit  # Uniform: base * (1 + U(-r, r)); normal: std = r * |base|
    out = []
    for f in factors:
        values = [_plain(np.asarray(b, dtype=float) * (f if np.ndim(b) else f[0])) for b in bases]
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


def axis_points(
    sweep: Sweep, base: Scenario, fmu_search: list[Path]
) -> dict[str, list[tuple[Any, list]]]:
    """For each axis, its points [(recorded value, [value per target])]; raises SweepError."""
    problems, points = [], {}
    for name, axis in sweep.model.axes.items():
        targets = axis.targets or [name]
        loc = ("axes", name)
        bad = [t for t in targets if "." in t and t.split(".")[0] not in base.model.units]
        if bad:
            problems.append(
                sweep.problem(
                    loc,
                    f"no unit {bad[0].split('.')[0]!r} in "
                    f"{base.path.name}; units are "
                    f"{', '.join(base.model.units)}",
                )
            )
            continue
        if axis.random is None:
            points[name] = _discrete_values(axis, len(targets))
            continue
        try:
            bases = (
                [
                    axis.base if axis.base is not None else _base_value(base, t, fmu_search)
                    for t in targets
                ]
                if axis.relative is not None
                else [0.0] * len(targets)
            )
            for b in bases:
                if not all(
                    isinstance(x, (int, float)) and not isinstance(x, bool)
                    for x in np.ravel(np.asarray(b, dtype=object))
                ):
                    raise ValueError(f"expected a numeric base value, got {b!r}")
        except ValueError as exc:
            problems.append(sweep.problem(loc, str(exc)))
            continue
        points[name] = _random_values(name, axis, sweep.model, bases)
    if problems:
        raise SweepError(problems)
    return points


def expand(
    sweep: Sweep, fmu_search: list[Path] = (), stop_time: float | None = None
) -> list[Variant]:
    """The sweep's variants, in a stable order (a grid: the last axis varies fastest)."""
    return _expand(sweep, fmu_search, stop_time)[1]


def _expand(
    sweep: Sweep, fmu_search: list[Path], stop_time: float | None
) -> tuple[Scenario, list[Variant]]:
    """(the base scenario with the sweep's own overrides, the variants)."""
    fixed = list(sweep.model.overrides)
    stop = stop_time if stop_time is not None else sweep.model.stop_time
    if stop is not None:
        fixed.append(assignment("stop_time", float(stop)))
    base = load_scenario(sweep.scenario_path, fixed)
    external = [name for name, unit in base.model.units.items() if unit.is_external]
    if external:
        raise ScenarioError(
            [
                base.problem(
                    ("units", external[0], "external"),
                    "a sweep runs "
                    "its variants side by side; an external unit's "
                    "client serves one run at a time",
                )
            ]
        )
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
                    len(points[name]), size=sweep.model.samples
                )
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
