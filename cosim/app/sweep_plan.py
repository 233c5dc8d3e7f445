"""Planning a sweep on the client: each variant's key (its resolved scenario, the base file's
text and its FMUs' sha256) and the FMUs it needs."""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from dataclasses import dataclass, field
from pathlib import Path

from pydantic import ValidationError

from cosim.app.sweep_expand import Variant
from cosim.app.sweep_schema import KEY_VERSION, Sweep
from master.scenario import Scenario, ScenarioError, ScenarioModel, apply_override, load_scenario
from support.yamlsource import load_yaml, plain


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
    blob = json.dumps(
        {
            "v": KEY_VERSION,
            "scenario": model.model_dump(mode="json"),
            "text": _sha256_bytes(scenario_text.encode()),
            "fmus": fmu_sha,
        },
        sort_keys=True,
    )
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


def iter_plan(
    sweep: Sweep,
    variants: list[Variant],
    fmu_search: list[Path] = (),
    base_file: Scenario | None = None,
):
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
            resolved, todo = (
                (_copy(base), variant.overrides[len(fixed) :])
                if base is not None
                else (_copy(data), variant.overrides)
            )
            for a in todo:
                apply_override(resolved, a)
            model = ScenarioModel.model_validate(resolved)
        except (ScenarioError, ValidationError):
            try:  # the same checks again, for the file:line message
                load_scenario(path, variant.overrides, text)
                reason = "invalid scenario"
            except ScenarioError as exc:
                reason = str(exc)
            key = _sha256_bytes(
                json.dumps(
                    {"v": KEY_VERSION, "overrides": variant.overrides, "text": text}
                ).encode()
            )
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
