"""The master's commands: ``run``, ``validate``, ``inspect`` (wired into ``cosim`` by cosim.app.cli).

Exit codes: 0 ok, 1 the simulation failed, 2 bad usage or a bad scenario / file.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from master.fmu import FmuDescription, FmuLoadError
from master.scenario import ScenarioError, load_scenario
from master.schedule import SimulationError
from master.system import build_system, scenario_problems
from support.atomic import write_text

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


@dataclass(frozen=True)
class Application:
    """What the application that embeds these commands tells them (the master knows no twin).

    ``resolve_scenario(argument)``: the scenario file a command-line argument names (None: the
    default one); it raises ValueError with a message for an unknown one. ``fmu_search()``:
    the folders searched for FMUs. ``prepare_run(path)``: runs before a run (e.g. builds
    missing FMUs). ``summary_signals``: output base names whose max |value| a run reports;
    ``report(summary, console)``: the application's own lines of the run summary.
    ``default_scenario``: what runs without a scenario argument (for the help);
    ``examples``: command -> an example command line that ends its --help;
    ``check(scenario)``: the application's own problems of a scenario (validate and run report
    them with the master's).
    """

    resolve_scenario: Callable[[str | None], Path]
    fmu_search: Callable[[], list[Path]]
    prepare_run: Callable[[Path], object] | None = None
    summary_signals: tuple[str, ...] = ()
    report: Callable[[object, object], None] | None = None
    default_scenario: str = "none"
    examples: dict[str, str] = field(default_factory=dict)
    check: Callable[[object], list] | None = None

    def epilog(self, command: str) -> str | None:
        example = self.examples.get(command)
        return f"example: {example}" if example else None


def add_commands(commands, app: Application) -> None:
    """Add run/validate/inspect to an argparse subparsers object."""
    run = _scenario_command(commands, app, "run", _run, optional=True)
    run.add_argument("-o", "--output", help="MCAP file (default: runs/<scenario name>.mcap)")
    _add_overrides(run)
    run.add_argument("--stop-time", type=float, help="simulated seconds (overrides the file)")
    run.add_argument("--json", help="also write the run summary to this JSON file")
    run.add_argument(
        "--realtime",
        action="store_true",
        help="pace the run to the wall clock; report late samples",
    )
    run.add_argument(
        "--speed",
        type=float,
        metavar="X",
        help="pace at X times real time (implies --realtime; 0: as fast as it "
        "goes, also with --live)",
    )
    run.add_argument(
        "--live",
        action="store_true",
        help="serve the run over the Foxglove WebSocket protocol while it goes "
        "(implies --realtime unless --speed says otherwise)",
    )
    run.add_argument(
        "--host", default="127.0.0.1", help="--live: address to serve on (default 127.0.0.1)"
    )
    run.add_argument(
        "--port",
        type=port_number,
        default=8765,
        help="--live: port (default 8765; 0: any free port)",
    )
    run.add_argument(
        "--live-rate",
        type=float,
        metavar="HZ",
        help="--live: messages a second per channel to the viewers (default "
        "30; the recording keeps every sample)",
    )
    run.add_argument(
        "--wait-for-viewer",
        action="store_true",
        help="--live: start the clock when the first viewer subscribes",
    )
    run.add_argument(
        "--until-stopped",
        action="store_true",
        help="run on past the stop time until Ctrl-C (or SIGTERM), which ends the run normally",
    )
    run.add_argument(
        "--events-from",
        metavar="RUN.mcap",
        help="apply the changes recorded in a run's /events again",
    )
    run.add_argument(
        "--log-epoch",
        metavar="SECONDS|now",
        help="log times start at this Unix time instead of 0 (stamps too)",
    )

    validate = _scenario_command(commands, app, "validate", _validate)
    _add_overrides(validate)
    validate.add_argument(
        "--strict",
        action="store_true",
        help="treat notes (an unconnected input left at the FMU's start value) as problems",
    )

    inspect = _subcommand(commands, app, "inspect")
    inspect.add_argument("file", help="an .fmu or .mcap file")
    inspect.set_defaults(handler=_inspect)

    ssp = _scenario_command(commands, app, "export-ssp", _export_ssp)
    ssp.add_argument("-o", "--output", help="archive to write (default: <scenario name>.ssp)")
    _add_overrides(ssp)

    recover = _subcommand(commands, app, "recover")
    recover.add_argument("partial", help="the .mcap.part file a killed run left")
    recover.add_argument(
        "-o", "--output", help="recording to write (default: the name without .part)"
    )
    recover.set_defaults(handler=_recover)


SCENARIO_HELP = "scenario YAML file or the name of a shipped one"


# the commands' help (in the list of commands) and description (atop their --help)
_TEXTS = {
    "run": (
        "run a scenario, record every signal to MCAP",
        "Run a scenario. Exit codes: 0 ok, 1 the simulation "
        "failed (the MCAP is still written), 2 bad scenario.",
    ),
    "validate": (
        "check a scenario against its FMUs",
        "Report every problem of a scenario as "
        "file:line: key: problem. Exit 0 when none, 2 "
        "otherwise.",
    ),
    "inspect": (
        "describe an FMU or an MCAP recording",
        None,
    ),
    "export-ssp": (
        "a scenario as an SSP 1.0 archive (SystemStructure.ssd + FMUs)",
        "Write the scenario as an SSP 1.0 archive: SystemStructure.ssd with its "
        "components, connectors, connections and default experiment, parameter "
        "values as parameter sets (.ssv), the FMUs in resources/. `cosim run "
        "SYSTEM.ssp` runs it. Exit 0 ok, 2 bad scenario.",
    ),
    "recover": (
        "a readable recording from the .part file of a killed run",
        "Read the records of a killed run's <file>.mcap.part up to the first that "
        "is incomplete, and write them as a finished recording with status failed. "
        "Exit 0 ok, 2 nothing to recover.",
    ),
}


def _subcommand(commands, app: Application, name: str):
    """The parser of the command ``name``: its texts, its example line (``app.epilog``) at
    the end of its --help."""
    help_text, description = _TEXTS[name]
    return commands.add_parser(
        name, help=help_text, description=description, epilog=app.epilog(name)
    )


def _scenario_command(commands, app: Application, name: str, command, optional=False):
    """The parser of ``name``, a command on a scenario: its first argument (``optional``: it
    defaults to ``app.default_scenario``); ``command(args, app)`` handles it, inside
    :func:`archive_lifetime` when the scenario is an SSP archive (:func:`_on_archive`)."""
    parser = _subcommand(commands, app, name)
    if optional:
        default = f" (default: {app.default_scenario})"
        parser.add_argument("scenario", nargs="?", help=SCENARIO_HELP + default)
    else:
        parser.add_argument("scenario", help=SCENARIO_HELP)
    parser.set_defaults(handler=lambda args: _on_archive(args, app, command))
    return parser


def _add_overrides(parser) -> None:
    """--set UNIT.NAME=VALUE, repeatable, into ``args.overrides``."""
    parser.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="UNIT.NAME=VALUE",
        help="override a parameter (repeatable)",
    )


def _on_archive(args, app: Application, command) -> int:
    """``command(args, app)``, inside archive_lifetime when its scenario is an archive."""
    try:
        path = Path(app.resolve_scenario(args.scenario))
    except ValueError:
        path = None  # the command says why
    with archive_lifetime(path):
        return command(args, app)


def port_number(text: str) -> int:
    """A TCP port of the command line, 0 (any free one) .. 65535 (argparse's type)."""
    import argparse

    try:
        port = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a port number 0..65535, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise argparse.ArgumentTypeError(
            f"expected a port number 0..65535 (0: any free port), got {port}"
        )
    return port


def _scenario_path(args, app: Application) -> Path | None:
    """The scenario file of the command line, or None after printing why there is none."""
    try:
        return Path(app.resolve_scenario(args.scenario))
    except ValueError as exc:
        print(f"cosim {args.command}: {exc}", file=sys.stderr)
        return None


def _prepared_scenario(args, app: Application) -> Path | None:
    """:func:`_scenario_path`, made ready to run (``app.prepare_run``: e.g. its FMUs built)."""
    path = _scenario_path(args, app)
    if path is not None and app.prepare_run is not None:
        app.prepare_run(path)
    return path


def archive_lifetime(path: Path | None):
    """Around a command on an SSP archive: its unpacked folders are removed however the
    command ends, SIGTERM included (master.ssp_archive.temporary_folders)."""
    if path is not None and path.suffix == ".ssp":
        from master.ssp import temporary_folders

        return temporary_folders()
    return contextlib.nullcontext()


def _command_line_scenario(args, app: Application, path_of):
    """The scenario whose file ``path_of(args, app)`` gives (_scenario_path or
    _prepared_scenario), loaded with the command line's ``--set`` overrides, and no problems;
    or None and every problem of it (master.system.scenario_problems), none when there is no
    file (``path_of`` printed why)."""
    path = path_of(args, app)
    if path is None:
        return None, []
    try:
        return load_scenario(path, args.overrides), []
    except ScenarioError as exc:
        return None, scenario_problems(exc, app.fmu_search())


def _print_problems(problems) -> None:
    for problem in problems:
        print(problem, file=sys.stderr)


def _refuse_with_count(problems, scenario_name: str) -> int:
    """EXIT_USAGE after printing the problems and how many there are in ``scenario_name``
    (nothing when there are none: the reason was printed already)."""
    if problems:
        _print_problems(problems)
        print(f"{len(problems)} problem(s) in {scenario_name}", file=sys.stderr)
    return EXIT_USAGE


def _run(args, app: Application) -> int:
    from rich.console import Console

    from master.run import run_scenario

    path = _prepared_scenario(args, app)
    if path is None:
        return EXIT_USAGE
    console = Console(stderr=False)
    speed = _speed(args)
    if speed is not None and not speed >= 0:
        print(f"cosim run: --speed: expected a number >= 0, got {args.speed}", file=sys.stderr)
        return EXIT_USAGE
    try:
        log_epoch_ns = _epoch_ns(args.log_epoch)
    except ValueError as exc:
        print(f"cosim run: --log-epoch: {exc}", file=sys.stderr)
        return EXIT_USAGE
    for flag, given in (
        ("--live-rate", args.live_rate is not None),
        ("--wait-for-viewer", args.wait_for_viewer),
    ):
        if given and not args.live:
            print(f"cosim run: {flag} goes with --live", file=sys.stderr)
            return EXIT_USAGE
    live = None
    if args.live:
        from master.live import LiveServer, LiveServerError

        try:
            live = LiveServer(
                args.host,
                args.port,
                wait_for_viewer=args.wait_for_viewer,
                rate_hz=LiveServer.RATE_HZ if args.live_rate is None else args.live_rate,
            )
        except LiveServerError as exc:
            print(f"cosim run: --live: {exc}", file=sys.stderr)
            return EXIT_USAGE
        print(
            f"cosim run: serving {live.url} (Foxglove WebSocket protocol)",
            file=sys.stderr,
            flush=True,
        )
    try:
        summary = run_scenario(
            path,
            args.output,
            args.overrides,
            args.stop_time,
            app.fmu_search(),
            summary_signals=app.summary_signals,
            check=app.check,
            speed=speed or None,
            live=live,
            events_from=args.events_from,
            log_epoch_ns=log_epoch_ns,
            until_stopped=args.until_stopped,
        )
    except ScenarioError as exc:
        _print_problems(exc.problems)
        return EXIT_USAGE
    except SimulationError as exc:
        summary = getattr(exc, "summary", None)
        _print_log(summary)
        print(f"cosim run: the simulation failed: {exc}", file=sys.stderr)
        if summary is not None and Path(summary.output).exists():
            print(
                f"cosim run: wrote what ran until then to {summary.output} "
                f"({summary.simulated_s:.4f} s simulated)",
                file=sys.stderr,
            )
        elif summary is not None:  # it ended while the units were being loaded
            print(
                f"cosim run: no recording was written ({summary.output}): the run ended "
                "before it began",
                file=sys.stderr,
            )
        if getattr(exc, "abandoned", False):  # a unit still runs in the stepping thread:
            from master.ssp_archive import remove_folders

            remove_folders()  # os._exit skips archive_lifetime's clean-up
            sys.stdout.flush()  # end the process without waiting for it
            sys.stderr.flush()
            os._exit(EXIT_FAILED)
        return EXIT_FAILED
    finally:
        if live is not None:
            live.close()
    _print_log(summary)
    print_summary(summary, console)
    if app.report is not None:
        app.report(summary, console)
    if args.json:
        write_text(args.json, json.dumps(summary_dict(summary), indent=2))
    return EXIT_OK


def _print_log(summary) -> None:
    """The FMUs' log messages of a run (also stored on its /log channel)."""
    for line in getattr(summary, "log", None) or []:
        print(f"FMU log: {line}", file=sys.stderr)


def _epoch_ns(text: str | None) -> int:
    """--log-epoch as integer ns: 'now', or Unix seconds (decimal, read exactly)."""
    import decimal
    import time

    if text is None:
        return 0
    if text == "now":
        return time.time_ns()
    try:
        value = decimal.Decimal(text)
    except decimal.InvalidOperation:
        raise ValueError(
            f"expected Unix seconds (e.g. 1767225600) or 'now', got {text!r}"
        ) from None
    if not value.is_finite() or value < 0 or value * 10**9 >= 2**63 // 2:
        raise ValueError(f"expected Unix seconds >= 0 within the 64-bit time range, got {text}")
    return int(value * 10**9)


def _speed(args) -> float | None:
    """Times real time to pace at: --speed, else 1 with --realtime or --live, else None."""
    if args.speed is not None:
        return args.speed
    return 1.0 if args.realtime or args.live else None


def summary_dict(summary) -> dict:
    return {
        "scenario": summary.scenario,
        "output": str(summary.output),
        "simulated_s": summary.simulated_s,
        "wall_loop_s": summary.wall_loop_s,
        "wall_total_s": summary.wall_total_s,
        "real_time_factor": summary.real_time_factor,
        "per_unit_s": summary.per_unit_s,
        "do_step_s": summary.do_step_s,
        "master_s": summary.master_s,
        "steps": summary.steps,
        "fmi_calls": summary.fmi_calls,
        "max_abs": summary.max_abs,
        "realtime": summary.realtime,
        "ended": summary.ended,
        "external": summary.external,
        "stopped_by": summary.stopped_by,
    }


def print_summary(summary, console) -> None:
    from rich.table import Table

    if summary.stopped_by:
        console.print(
            f"stopped {summary.stopped_by} at t = {summary.simulated_s:.9g} s (--until-stopped)"
        )
    console.print(
        f"[bold]{summary.scenario}[/]: {summary.simulated_s:g} s simulated in "
        f"{summary.wall_loop_s:.3f} s (stepping loop; {summary.wall_total_s:.2f} s "
        f"with set-up) = {summary.real_time_factor:.2f}x real time, "
        f"{summary.fmi_calls} FMI calls -> {summary.output}"
    )
    if summary.ended:
        console.print(f"the run ended before its stop time: {summary.ended}")
    total = summary.wall_loop_s or 1.0
    table = Table(title="time per unit (wall: its set, doStep, get and refreshes)")
    for col in ("unit", "steps", "wall [s]", "doStep [s]", "share of loop"):
        table.add_column(col, justify="right")
    for unit, wall in summary.per_unit_s.items():
        table.add_row(
            unit,
            str(summary.steps.get(unit, 0)),
            f"{wall:.3f}",
            f"{summary.do_step_s.get(unit, 0.0):.3f}",
            f"{100 * wall / total:.0f} %",
        )
    console.print(table)
    if summary.realtime is not None:
        rt = summary.realtime
        console.print(
            f"realtime at {rt['speed']:g}x: {rt['late_samples']} of {rt['samples']} "
            f"samples late (every {rt['sample_s'] * 1e3:g} ms simulated); lateness "
            f"max {rt['lateness_max_s'] * 1e3:.3f} ms, p99 "
            f"{rt['lateness_p99_s'] * 1e3:.3f} ms; paced wall {rt['wall_s']:.3f} s"
        )
    for unit, ext in summary.external.items():
        console.print(external_line(unit, ext))
    base_steps = max(summary.steps.values(), default=0)
    if base_steps:
        paced = ", with the pacing's sleeps" if summary.realtime is not None else ""
        console.print(
            f"master (loop wall minus the units' doStep{paced}): "
            f"{summary.master_s:.3f} s, "
            f"{summary.master_s / base_steps * 1e6:.1f} us per step of the fastest "
            "unit"
        )


def _ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3f} ms"


def external_line(unit: str, ext: dict) -> str:
    """An external unit's line of the summary: misses, late replies, round trips."""
    mode = "paced" if ext["paced"] else "lock-step"
    line = (
        f"external {unit} ({ext['address']}, {mode}, timeout {_ms(ext['timeout_s'])}, "
        f"on_miss {ext['on_miss']}): {ext['misses']} of {ext['steps']} replies missed"
    )
    if ext["misses"]:
        line += f" (t = {ext['first_miss_t_s']:.9g} .. {ext['last_miss_t_s']:.9g} s)"
    return (
        line + f", {ext['late_replies']} late replies dropped; round trip median "
        f"{_ms(ext['round_trip_median_s'])}, p99 {_ms(ext['round_trip_p99_s'])}, max "
        f"{_ms(ext['round_trip_max_s'])}"
    )


def _validate(args, app: Application) -> int:
    scenario, problems = _command_line_scenario(args, app, _scenario_path)
    if scenario is None:
        return _refuse_with_count(problems, args.scenario)
    system, problems = build_system(scenario, app.fmu_search(), strict=args.strict)
    problems += app.check(scenario) if app.check is not None else []
    problems = list(dict.fromkeys(problems))  # the application's and the master's may meet
    for note in system.notes if system is not None else []:
        print(f"note: {note}", file=sys.stderr)
    if problems:
        return _refuse_with_count(problems, args.scenario)
    print(f"{args.scenario}: ok ({len(scenario.model.units)} units)")
    return EXIT_OK


def _export_ssp(args, app: Application) -> int:
    from master.ssp import export_ssp
    from master.system import require_system

    scenario, problems = _command_line_scenario(args, app, _prepared_scenario)
    if scenario is None:
        _print_problems(problems)
        return EXIT_USAGE
    try:
        problems = app.check(scenario) if app.check is not None else []
        problems += [
            scenario.problem(
                ("units", name, "external"),
                "an external unit cannot go into an SSP archive (its components are FMUs)",
            )
            for name, unit in scenario.model.units.items()
            if unit.is_external
        ]
        system = require_system(scenario, app.fmu_search(), problems)
    except ScenarioError as exc:
        _print_problems(exc.problems)
        return EXIT_USAGE
    output = Path(args.output or f"{scenario.model.name}.ssp")
    try:
        export_ssp(system, output)
    except OSError as exc:
        print(f"cosim export-ssp: {output}: cannot write: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    print(
        f"{output}: {len(system.descriptions)} components, {len(system.links)} "
        f"connections (SSP 1.0)"
    )
    return EXIT_OK


def _recover(args) -> int:
    from master.recover import RecoverError, recover

    try:
        done = recover(args.partial, args.output)
    except RecoverError as exc:
        print(f"cosim recover: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(
        f"{done.output}: {done.messages} messages up to t = {done.last_time_s:.9g} s, "
        f"status failed (reading stopped at: {done.stopped_at})"
    )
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
        desc = FmuDescription(path, runnable=False)
    except FmuLoadError as exc:
        print(f"cosim inspect: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if (problem := desc.archive_problem()) is not None:
        print(f"cosim inspect: {path}: cannot run here: {problem}", file=sys.stderr)
    md = desc.md
    print(f"{path}: {desc.model_name} (FMI {md.fmiVersion} Co-Simulation, GUID {desc.guid})")
    print(f"  {md.description or ''}")
    print(
        f"  generated by {md.generationTool}; default step "
        f"{desc.default_step if desc.default_step else '-'} s; sha256 {desc.sha256[:16]}..."
    )
    cs = md.coSimulation
    print(
        f"  variable step: {cs.canHandleVariableCommunicationStepSize}; get/set state: "
        f"{cs.canGetAndSetFMUstate}"
    )
    rows = [
        (
            v.name,
            v.causality,
            v.variability,
            v.type,
            v.unit or "",
            v.start or "",
            ",".join(sorted(desc.direct.get(v.name, ()))) if v.causality == "output" else "",
        )
        for v in desc.variables.values()
    ]
    widths = [
        max(
            len(str(r[i]))
            for r in rows
            + [("name", "causality", "variability", "type", "unit", "start", "depends on")]
        )
        for i in range(7)
    ]
    header = ("name", "causality", "variability", "type", "unit", "start", "depends on")
    for row in [header] + rows:
        print("  " + "  ".join(str(c)[:60].ljust(min(w, 60)) for c, w in zip(row, widths)))
    return EXIT_OK
