"""The master's commands: ``run``, ``validate``, ``inspect`` (wired into ``cosim`` by cosim.cli).

Exit codes: 0 ok, 1 the simulation failed, 2 bad usage or a bad scenario / file.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from master.fmu import FmuDescription, FmuLoadError
from master.scenario import ScenarioError, load_scenario
from master.schedule import SimulationError
from master.system import build_system

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


def add_commands(commands, default_scenario, fmu_search, prepare_run=None) -> None:
    """Add run/validate/inspect to an argparse subparsers object.

    ``default_scenario()`` gives the scenario run when none is named; ``fmu_search()`` the
    folders searched for FMUs; ``prepare_run(scenario_path)`` runs before a run (e.g. to
    build missing FMUs).
    """
    run = commands.add_parser("run", help="run a scenario, record every signal to MCAP",
                              description="Run a scenario. Exit codes: 0 ok, 1 the simulation "
                                          "failed (the MCAP is still written), 2 bad scenario.")
    run.add_argument("scenario", nargs="?", help="scenario YAML (default: the full-twin "
                                                 "computed-torque experiment)")
    run.add_argument("-o", "--output", help="MCAP file (default: runs/<scenario name>.mcap)")
    run.add_argument("--set", dest="overrides", action="append", default=[],
                     metavar="UNIT.NAME=VALUE", help="override a parameter (repeatable)")
    run.add_argument("--stop-time", type=float, help="simulated seconds (overrides the file)")
    run.add_argument("--json", help="also write the run summary to this JSON file")
    run.set_defaults(handler=lambda a: _run(a, default_scenario, fmu_search, prepare_run))

    validate = commands.add_parser("validate", help="check a scenario against its FMUs",
                                   description="Report every problem of a scenario as "
                                               "file:line: key: problem. Exit 0 when none, 2 "
                                               "otherwise.")
    validate.add_argument("scenario")
    validate.add_argument("--set", dest="overrides", action="append", default=[],
                          metavar="UNIT.NAME=VALUE")
    validate.set_defaults(handler=lambda a: _validate(a, fmu_search))

    inspect = commands.add_parser("inspect", help="describe an FMU or an MCAP recording")
    inspect.add_argument("file", help="an .fmu or .mcap file")
    inspect.set_defaults(handler=_inspect)


def _scenario_path(args, default_scenario) -> Path:
    return Path(args.scenario) if args.scenario else Path(default_scenario())


def _print_problems(problems) -> None:
    for problem in problems:
        print(problem, file=sys.stderr)


def _run(args, default_scenario, fmu_search, prepare_run) -> int:
    from rich.console import Console

    from master.run import run_scenario

    path = _scenario_path(args, default_scenario)
    if prepare_run is not None:
        prepare_run(path)
    console = Console(stderr=False)
    try:
        summary = run_scenario(path, args.output, args.overrides, args.stop_time, fmu_search())
    except ScenarioError as exc:
        _print_problems(exc.problems)
        return EXIT_USAGE
    except SimulationError as exc:
        print(f"cosim run: the simulation failed: {exc}", file=sys.stderr)
        summary = getattr(exc, "summary", None)
        if summary is not None:
            print(f"cosim run: wrote what ran until then to {summary.output} "
                  f"({summary.simulated_s:.4f} s simulated)", file=sys.stderr)
        return EXIT_FAILED
    print_summary(summary, console)
    if args.json:
        Path(args.json).write_text(json.dumps(summary_dict(summary), indent=2))
    return EXIT_OK


def summary_dict(summary) -> dict:
    return {"scenario": summary.scenario, "output": str(summary.output),
            "simulated_s": summary.simulated_s, "wall_loop_s": summary.wall_loop_s,
            "wall_total_s": summary.wall_total_s, "real_time_factor": summary.real_time_factor,
            "per_unit_s": summary.per_unit_s, "do_step_s": summary.do_step_s,
            "master_s": summary.master_s, "steps": summary.steps,
            "fmi_calls": summary.fmi_calls, "max_abs": summary.max_abs}


def print_summary(summary, console) -> None:
    from rich.table import Table

    console.print(f"[bold]{summary.scenario}[/]: {summary.simulated_s:g} s simulated in "
                  f"{summary.wall_loop_s:.3f} s (stepping loop; {summary.wall_total_s:.2f} s "
                  f"with set-up) = {summary.real_time_factor:.2f}x real time, "
                  f"{summary.fmi_calls} FMI calls -> {summary.output}")
    total = summary.wall_loop_s or 1.0
    table = Table(title="time per unit (wall: its set, doStep, get and refreshes)")
    for col in ("unit", "steps", "wall [s]", "doStep [s]", "share of loop"):
        table.add_column(col, justify="right")
    for unit, wall in summary.per_unit_s.items():
        table.add_row(unit, str(summary.steps.get(unit, 0)), f"{wall:.3f}",
                      f"{summary.do_step_s.get(unit, 0.0):.3f}", f"{100 * wall / total:.0f} %")
    console.print(table)
    base_steps = max(summary.steps.values(), default=0)
    if base_steps:
        console.print(f"master (loop wall minus the units' doStep): {summary.master_s:.3f} s, "
                      f"{summary.master_s / base_steps * 1e6:.1f} us per step of the fastest "
                      "unit")
    err = _array_max(summary.max_abs, "err")
    if err is not None:
        console.print("max |err| per joint [rad]: " + "  ".join(f"{e:.3e}" for e in err))
    for unit, signals in summary.max_abs.items():
        if "e_dc" in signals:
            console.print(f"energy drawn from the DC bus ({unit}): {signals['e_dc']:.2f} J")


def _array_max(max_abs: dict, base: str):
    for signals in max_abs.values():
        values = [v for k, v in signals.items() if k.startswith(base + "[")]
        if values:
            return values
    return None


def _validate(args, fmu_search) -> int:
    try:
        scenario = load_scenario(args.scenario, args.overrides)
    except ScenarioError as exc:
        _print_problems(exc.problems)
        return EXIT_USAGE
    _, problems = build_system(scenario, fmu_search())
    if problems:
        _print_problems(problems)
        print(f"{len(problems)} problem(s) in {args.scenario}", file=sys.stderr)
        return EXIT_USAGE
    print(f"{args.scenario}: ok ({len(scenario.model.units)} units)")
    return EXIT_OK


def _inspect(args) -> int:
    path = Path(args.file)
    if path.suffix == ".fmu":
        return _inspect_fmu(path)
    if path.suffix == ".mcap":
        from master.mcap_info import McapReadError, describe_mcap

        try:
            print(describe_mcap(path))
        except McapReadError as exc:
            print(f"cosim inspect: {exc}", file=sys.stderr)
            return EXIT_USAGE
        return EXIT_OK
    print(f"cosim inspect: {path}: expected an .fmu or .mcap file", file=sys.stderr)
    return EXIT_USAGE


def _inspect_fmu(path: Path) -> int:
    try:
        desc = FmuDescription(path)
    except FmuLoadError as exc:
        print(f"cosim inspect: {exc}", file=sys.stderr)
        return EXIT_USAGE
    md = desc.md
    print(f"{path}: {desc.model_name} (FMI {md.fmiVersion} Co-Simulation, GUID {desc.guid})")
    print(f"  {md.description or ''}")
    print(f"  generated by {md.generationTool}; default step "
          f"{desc.default_step if desc.default_step else '-'} s; sha256 {desc.sha256[:16]}...")
    cs = md.coSimulation
    print(f"  variable step: {cs.canHandleVariableCommunicationStepSize}; get/set state: "
          f"{cs.canGetAndSetFMUstate}")
    rows = [(v.name, v.causality, v.variability, v.type, v.unit or "", v.start or "",
             ",".join(sorted(desc.direct.get(v.name, ()))) if v.causality == "output" else "")
            for v in desc.variables.values()]
    widths = [max(len(str(r[i])) for r in rows + [("name", "causality", "variability", "type",
                                                    "unit", "start", "depends on")])
              for i in range(7)]
    header = ("name", "causality", "variability", "type", "unit", "start", "depends on")
    for row in [header] + rows:
        print("  " + "  ".join(str(c)[:60].ljust(min(w, 60)) for c, w in zip(row, widths)))
    return EXIT_OK
