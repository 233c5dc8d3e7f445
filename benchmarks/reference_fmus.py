"""The Modelica Association's Reference FMUs (FMI 3.0, and FMI 2.0 beside them) through
``cosim run``, each output compared with fmpy's ``simulate_fmu`` of the same FMU at the same
steps, exactly (docs/scenarios.md, "FMI 3.0"). Not part of the test suite: it needs the
Reference FMUs, built from their sources outside this repository: ``--sources`` (a checkout
of modelica/Reference-FMUs) builds them with CMake as FMI 3.0 and as FMI 2.0 into ``--build``
(a folder outside this repository), or ``--fmus`` / ``--fmi2-fmus`` name folders of ``.fmu``
files built before.

    python benchmarks/reference_fmus.py --sources SRC --build DIR [--only NAME ...]
    python benchmarks/reference_fmus.py --fmus DIR [--fmi2-fmus DIR] [--only NAME ...]
        [--project-unit UNIT ...] [--stop-time T] [-o DIR]

Each FMU runs alone in a scenario at its DefaultExperiment's step (0.01 s without one) up to
its stop time (or ``--stop-time``), from its start values; fmpy simulates it with
``output_interval`` the same step. Feedthrough runs twice over: ``a`` with every input set
(each type near its range's ends), ``b`` with every input connected from ``a``'s outputs; both
are compared with fmpy given ``a``'s inputs (Strings and Binaries, which fmpy does not
record, with the inputs they pass through). StateSpace runs with its structural parameters at
their start; Roberts from t = 0 (not its 1e-5 s) for 10 s (not its 1e8 s). An FMU the master
does not run (Scheduled Execution only: Clocks) is listed with the reason. ``--project-unit``
adds the project's own native units as FMI 3.0 FMUs, built into the output folder (fmpy
reaches its communication points by adding steps up, so a unit whose result depends on the
step's last bits, the mechanics, differs in the last digits). Prints one line per FMU: the
outputs, the steps, the values compared, those that differ (0 expected) and by how much, and
writes ``reference_fmus.json``. simulate_fmu steps from start + n h, the master from the
nearest double of n h (its integer-nanosecond grid): an FMU whose result depends on the last
bits of its communication points (Roberts: its fixed solver steps end where they come close
to the next point) can differ. Its values are then compared once more with the FMU driven by
fmpy's FMU classes at the master's points; exit 1 when a Reference FMU's value differs there
too.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
try:
    import cosim  # noqa: F401
except ImportError:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

from machine import machine_info, run_main  # noqa: E402

DEFAULT_STEP = 0.01
LONGEST_S = 10.0  # a longer stop time (Roberts: 1e8 s) is cut to this
NS = 1_000_000_000
# Feedthrough's inputs: each type near the ends of its range (FMI 3.0 Reference FMU names)
FEEDTHROUGH_INPUTS = {
    "Float32_continuous_input": 3.4e38,
    "Float32_discrete_input": -1.5e-38,
    "Float64_continuous_input": -1.7976931348623157e308,
    "Float64_discrete_input": 5e-324,
    "Int8_input": -128,
    "UInt8_input": 255,
    "Int16_input": -32768,
    "UInt16_input": 65535,
    "Int32_input": -2147483648,
    "UInt32_input": 4294967295,
    "Int64_input": -9223372036854775808,
    "UInt64_input": 18446744073709551615,
    "Boolean_input": True,
    "String_input": "every type, connected",
    "Binary_input": "00ff7f80",
    "Enumeration_input": 2,
}


def _cosim(*args) -> subprocess.CompletedProcess:
    return subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from cosim.app.entry import main; sys.exit(main())",
            *map(str, args),
        ],
        capture_output=True,
        text=True,
    )


def _yaml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return json.dumps(value)


def _plan(fmu: Path, stop_override: float | None):
    """(step, stop time, numeric outputs, String/Binary outputs) of an FMU, or a string: why
    the master does not run it."""
    from master.fmu import FmuDescription, FmuLoadError

    try:
        desc = FmuDescription(fmu)
    except FmuLoadError as exc:
        return str(exc).split(": ", 1)[-1]
    if desc.problems:
        return "; ".join(desc.problems)
    experiment = desc.md.defaultExperiment
    step = desc.default_step or DEFAULT_STEP
    stop = stop_override or (
        float(experiment.stopTime) if experiment and experiment.stopTime else 1.0
    )
    stop = round(min(stop, LONGEST_S) / step) * step
    outputs = [v for v in desc.md.modelVariables if v.causality == "output"]
    numeric = [v.name for v in outputs if v.type not in ("String", "Binary", "Clock")]
    objects = [v.name for v in outputs if v.type in ("String", "Binary")]
    return step, stop, numeric, objects


def _recorded(mcap: Path) -> dict[str, list]:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list] = {}
    with open(mcap, "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        for _, channel, message, value in reader.iter_decoded_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, value))
    return out


def _field(name: str) -> str:
    from master.ros2msg import field_name

    return field_name(name)


def _compare(rows, reference, numeric, objects, expected_objects) -> tuple[int, int, list]:
    """(values compared, differing values, what differs: how many, by how much at most) of
    one unit's recording."""
    compared, differing, notes = 0, 0, []
    times = [t for t, _ in rows]
    reference_times = [round(t * NS) for t in reference["time"]]
    if times != reference_times:
        return 0, 1, [f"steps differ: {len(times)} recorded, fmpy {len(reference_times)}"]
    for name in numeric:
        ours = np.array([np.asarray(getattr(m, _field(name))).reshape(-1) for _, m in rows])
        theirs = np.array([np.asarray(r[name]).reshape(-1) for r in reference])
        compared += ours.size
        same = (
            (ours == theirs) | (np.isnan(ours) & np.isnan(theirs))
            if ours.dtype.kind == "f"
            else ours == theirs
        )
        if not same.all():
            differing += int((~same).sum())
            largest = np.nanmax(np.abs(ours.astype(float) - theirs.astype(float)))
            notes.append(f"{name}: {int((~same).sum())} values differ, by up to {largest:.3g}")
    for name in objects:
        want = expected_objects.get(name)
        values = [getattr(m, _field(name)) for _, m in rows]
        values = [bytes(v) if not isinstance(v, str) else v for v in values]
        if want is not None:
            compared += len(values)
            bad = sum(v != want for v in values)
            differing += bad
            if bad:
                notes.append(f"{name}: {bad} values differ from {want!r}")
    return compared, differing, notes


def _run_one(name: str, fmu: Path, folder: Path, stop_override: float | None) -> dict:
    from fmpy import simulate_fmu

    plan = _plan(fmu, stop_override)
    if isinstance(plan, str):
        return {"fmu": name, "runs": False, "reason": plan}
    step, stop, numeric, objects = plan
    feedthrough = fmu.stem == "Feedthrough"
    units = {"a": {"fmu": str(fmu), "step": step}}
    connections = []
    start = {}
    if feedthrough:  # every input it has (FMI 2.0's Feedthrough has fewer types)
        from master.fmu import FmuDescription

        variables = FmuDescription(fmu).variables
        start = {k: v for k, v in FEEDTHROUGH_INPUTS.items() if k in variables}
        units["a"]["inputs"] = start
        units["b"] = {"fmu": str(fmu), "step": step}
        connections = [f"a.{n.replace('input', 'output')} -> b.{n}" for n in start]
    lines = [f"name: {name.lower()}", f"stop_time: {stop!r}", "auto_connect: false", "units:"]
    for unit, config in units.items():
        inputs = ", ".join(f"{k}: {_yaml(v)}" for k, v in config.get("inputs", {}).items())
        lines.append(
            f"  {unit}: {{fmu: {json.dumps(config['fmu'])}, step: {step!r}"
            + (f", inputs: {{{inputs}}}" if inputs else "")
            + "}"
        )
    if connections:
        lines += ["connections:", *[f"  - {c}" for c in connections]]
    scenario = folder / f"{name}.yaml"
    scenario.write_text("\n".join(lines) + "\n")
    recording = folder / f"{name}.mcap"
    result = _cosim("run", scenario, "-o", recording)
    if result.returncode != 0:
        return {
            "fmu": name,
            "runs": False,
            "reason": (result.stderr.strip().splitlines() or ["cosim run failed"])[-1],
        }
    fmpy_start = {
        k: (v.removeprefix("0x") if isinstance(v, str) and k.startswith("Binary") else v)
        for k, v in start.items()
    }
    reference = simulate_fmu(
        str(fmu),
        start_time=0.0,
        stop_time=stop,
        output_interval=step,
        start_values=fmpy_start,
        output=numeric,
    )
    recorded = _recorded(recording)
    expected = {}
    if "String_input" in start:
        expected["String_output"] = start["String_input"]
    if "Binary_input" in start:
        expected["Binary_output"] = bytes.fromhex(start["Binary_input"])
    total, differing, notes = 0, 0, []
    for unit in units:
        compared, bad, why = _compare(recorded[f"/{unit}"], reference, numeric, objects, expected)
        total, differing = total + compared, differing + bad
        notes += [f"{unit}: {n}" for n in why]
    replay = None
    if differing:  # fmpy's own points: start + n h; the master's: the nearest doubles of n h
        replay = _replay_differing(fmu, recorded, list(units), numeric, start, step)
    run = json.loads(_metadata(recording)["run"]["simulated_s"])
    ended = _metadata(recording)["run"]["reason"]
    return {
        "fmu": name,
        "runs": True,
        "step_s": step,
        "stop_s": stop,
        "simulated_s": run,
        "units": list(units),
        "outputs": len(numeric) + len(objects),
        "steps": len(reference),
        "values_compared": total,
        "values_differing": differing,
        "notes": notes,
        "ended": ended,
        "replay_differing": replay,
    }


def _replay_differing(
    fmu: Path, recorded: dict, units: list[str], numeric: list[str], start: dict, step: float
) -> int:
    """The values of the recording that differ from the same FMU driven by fmpy's FMU classes
    (its public API) at the master's communication points, t = n h_ns / 1e9 and h = h_ns / 1e9
    (simulate_fmu steps from start + n h, whose last bits may differ)."""
    from fmpy import extract, instantiate_fmu, read_model_description

    md = read_model_description(str(fmu))
    by_name = {v.name: v for v in md.modelVariables}
    h_ns = round(step * NS)
    differing = 0
    with tempfile.TemporaryDirectory() as folder:
        extract(str(fmu), folder)
        for unit in units:
            rows = recorded[f"/{unit}"]
            slave = instantiate_fmu(folder, md, fmi_type="CoSimulation")
            _set_start(slave, md, by_name, start if unit == "a" else {})
            if md.fmiVersion.startswith("3"):
                slave.enterInitializationMode(startTime=0.0)
            else:
                slave.setupExperiment(startTime=0.0)
                slave.enterInitializationMode()
            slave.exitInitializationMode()
            if unit != "a":  # b's inputs are a's outputs, which the master connected
                _set_start(slave, md, by_name, start)
            for k, (t_ns, message) in enumerate(rows):
                if k:
                    slave.doStep((t_ns - h_ns) / NS, h_ns / NS)
                for name in numeric:
                    value = _get(slave, md, by_name[name])
                    ours = np.asarray(getattr(message, _field(name))).reshape(-1)
                    differing += int((np.asarray(value).reshape(-1) != ours).sum())
            slave.terminate()
            slave.freeInstance()
    return differing


def _fmpy_call(slave, md, type_: str, kind: str):
    """fmpy's get/set function of an FMI type: getFloat64 (FMI 3.0), getReal (FMI 2.0)."""
    if md.fmiVersion.startswith("3"):
        return getattr(slave, kind + ("Int64" if type_ == "Enumeration" else type_))
    return getattr(slave, kind + ("Integer" if type_ == "Enumeration" else type_))


def _get(slave, md, variable):
    return _fmpy_call(slave, md, variable.type, "get")([variable.valueReference])


def _set_start(slave, md, by_name, values: dict) -> None:
    for name, value in values.items():
        variable = by_name[name]
        if variable.type in ("String", "Binary"):
            continue  # numeric outputs only are compared
        _fmpy_call(slave, md, variable.type, "set")([variable.valueReference], [value])


def _metadata(path: Path) -> dict:
    from mcap.reader import make_reader

    with open(path, "rb") as handle:
        return {m.name: m.metadata for m in make_reader(handle).iter_metadata()}


def _project_units(names: list[str], folder: Path) -> dict[str, Path]:
    """The project's native units ``names`` as FMI 3.0 FMUs, built into ``folder``."""
    if not names:
        return {}
    from fmu_sources.build import build_all

    return {f"{p.stem}": p for p in build_all(folder / "project", names=names, fmi=(3,))}


MODELS = ("BouncingBall", "Dahlquist", "Feedthrough", "Resource", "Stair", "VanDerPol")
MODELS_FMI3 = (*MODELS, "Clocks", "Roberts", "StateSpace")  # the sources' CMakeLists.txt


def build_reference_fmus(sources: Path, build: Path) -> dict[int, Path]:
    """The Reference FMUs built from ``sources`` with CMake, FMI 3.0 and FMI 2.0, each in its
    own folder under ``build``: {version: folder of the .fmu files}."""
    if not (sources / "CMakeLists.txt").is_file() or not (sources / "Stair").is_dir():
        raise SystemExit(
            f"error: {sources}: not a checkout of the Reference FMUs' sources "
            "(no CMakeLists.txt and Stair/)"
        )
    folders = {}
    for version, models in ((3, MODELS_FMI3), (2, MODELS)):
        folder = build / f"fmi{version}"
        steps = [
            [
                "cmake",
                "-S",
                str(sources),
                "-B",
                str(folder),
                "-G",
                "Ninja",
                f"-DFMI_VERSION={version}",
                "-DCMAKE_BUILD_TYPE=Release",
                # GCC 12 warns on Resource's strncpy, which their -Werror makes an error
                "-DCMAKE_C_FLAGS=-Wno-error=stringop-truncation",
            ],
            ["cmake", "--build", str(folder), "--target", *models],
        ]
        for step in steps:
            try:
                done = subprocess.run(step, capture_output=True, text=True)
            except FileNotFoundError:
                raise SystemExit(
                    "error: cmake not found (building the Reference FMUs needs CMake and Ninja)"
                ) from None
            if done.returncode != 0:
                raise SystemExit(
                    f"error: {' '.join(step[:2])} of the FMI {version} Reference "
                    f"FMUs failed:\n{(done.stdout + done.stderr)[-2000:]}"
                )
        folders[version] = folder / "fmus"
    return folders


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--sources",
        type=Path,
        help="the Reference FMUs' sources: build them (FMI 3.0 and 2.0) into --build",
    )
    parser.add_argument("--build", type=Path, help="where --sources are built")
    parser.add_argument("--fmus", type=Path, help="folder of the FMI 3.0 Reference FMUs (.fmu)")
    parser.add_argument("--fmi2-fmus", type=Path, help="folder of the FMI 2.0 Reference FMUs")
    parser.add_argument("--only", nargs="*", default=[], help="only these FMUs (file stems)")
    parser.add_argument(
        "--project-unit",
        nargs="*",
        default=[],
        metavar="UNIT",
        help="also the project's native UNIT as an FMI 3.0 FMU",
    )
    parser.add_argument("--stop-time", type=float, help="instead of each FMU's stop time")
    parser.add_argument(
        "-o",
        "--out",
        type=Path,
        help="folder for scenarios, recordings and reference_fmus.json (default: temporary)",
    )
    args = parser.parse_args()
    if not (args.sources or args.fmus or args.fmi2_fmus or args.project_unit):
        parser.error(
            "give --sources SRC --build DIR (the Reference FMUs' sources), --fmus DIR "
            "(built ones), --fmi2-fmus DIR or --project-unit"
        )
    if args.sources is not None:
        if args.build is None:
            parser.error("--sources needs --build DIR (a folder outside this repository)")
        built = build_reference_fmus(args.sources, args.build)
        args.fmus, args.fmi2_fmus = args.fmus or built[3], args.fmi2_fmus or built[2]
    for folder in (args.fmus, args.fmi2_fmus):
        if folder is not None and not folder.is_dir():
            parser.error(f"{folder}: not a folder")
    out = args.out or Path(tempfile.mkdtemp(prefix="reference_fmus_"))
    out.mkdir(parents=True, exist_ok=True)
    fmus: dict[str, Path] = {}
    for folder, suffix in ((args.fmus, ""), (args.fmi2_fmus, " (FMI 2.0)")):
        for path in sorted(folder.glob("*.fmu")) if folder else ():
            if not args.only or path.stem in args.only:
                fmus[path.stem + suffix] = path
    fmus.update(_project_units(args.project_unit, out))
    print(machine_info())
    results = []
    for name, path in fmus.items():
        safe = name.replace(" (FMI 2.0)", "_fmi2")
        result = _run_one(safe, path, out, args.stop_time)
        result["fmu"] = name
        results.append(result)
        if not result["runs"]:
            print(f"{name:<24} not run: {result['reason']}")
            continue
        ended = f"; {result['ended']}" if result["ended"] else ""
        print(
            f"{name:<24} {result['outputs']:>3} outputs x {result['steps']:>4} steps "
            f"(step {result['step_s']:g} s, to {result['simulated_s']:g} s, "
            f"{'+'.join(result['units'])}): {result['values_compared']} values compared, "
            f"{result['values_differing']} differ{ended}"
        )
        for note in result["notes"]:
            print(f"    {note}")
        if result.get("replay_differing") is not None:
            print(
                f"    fmpy's FMU classes at the master's communication points: "
                f"{result['replay_differing']} values differ"
            )
    (out / "reference_fmus.json").write_text(json.dumps(results, indent=2) + "\n")
    print(f"-> {out / 'reference_fmus.json'}")
    project = {f"{n}_fmi3" for n in args.project_unit}
    return (
        1
        if any(
            r["runs"]
            and r["values_differing"]
            and r["fmu"] not in project
            and r["replay_differing"] != 0
            for r in results
        )
        else 0
    )


if __name__ == "__main__":
    run_main(main)
