"""Other tools' masters on this project's SSP archives: each scenario is exported
(``cosim export-ssp``), run unmodified in OMSimulator and in libcosim (libcosimpy) and by
``cosim run`` of the same archive, and their recorded outputs are compared: the largest
difference per signal to ``cosim run``'s, on the times both recorded (docs/ssp.md, "Other
tools"). Beside them, the same units in two Jacobi masters of a few lines here, one that hands
every output over once after the steps (as libcosim does) and one that reads the outputs of
units with direct feedthrough again after their inputs were set (as OMSimulator does): they
tell what of a tool's difference is its master's scheme. Not part of the test suite: it needs
the tools, and a run takes seconds to minutes.

    python benchmarks/interop.py [--omsimulator PATH] [--scenario paper_ctc_model ...]
        [--stop-time T] [--timeout S] [--signals mechanics.q controller.err]
        [--tools omsimulator,libcosim,jacobi] [-o DIR]

``--omsimulator`` (or the environment's OMSIMULATOR): an OMSimulator executable, or the folder
of its Python package (``.../lib/x86_64-linux-gnu/OMSimulator``); without it OMSimulator is
skipped. libcosim is ``libcosimpy`` (``pip install -e ".[interop]"``); without it libcosim is
skipped. Each tool's run is a child process ended after ``--timeout`` seconds (a unit step
that never returns ends its run, reported as such, and the rest goes on). The OMSimulator
executable runs in an environment of its own (PATH, HOME and TMPDIR only): the units are native
and need nothing of this checkout or its Python.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
try:
    import cosim  # noqa: F401
except ImportError:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

from machine import machine_info, run_main  # noqa: E402

SCENARIOS = ("paper_ctc_model", "paper_ctc_twin")
SIGNALS = ("mechanics.q", "controller.err")
NS = 1_000_000_000


def _cosim() -> list[str]:
    return [sys.executable, "-c", "import sys; from cosim.app.entry import main; sys.exit(main())"]


def _base(name: str) -> str:
    return name.split("[", 1)[0]


def _wanted(names, patterns) -> list[str]:
    return [n for n in names if _base(n) in patterns]


class ToolRun:
    """What one tool recorded: times (ns) and signal -> values, how it ended, its messages."""

    def __init__(self, tool: str):
        self.tool = tool
        self.t_ns = np.zeros(0, dtype=np.int64)
        self.values: dict[str, np.ndarray] = {}
        self.status = "not run"
        self.wall_s = 0.0
        self.errors: list[str] = []

    def set_rows(self, t_s, columns: dict[str, list[float]]) -> None:
        """Rows in time order; of several rows at one time (an event iteration) the last."""
        t_ns = np.round(np.asarray(t_s, dtype=float) * NS).astype(np.int64)
        last = np.r_[t_ns[1:] != t_ns[:-1], True] if len(t_ns) else np.zeros(0, bool)
        self.t_ns = t_ns[last]
        self.values = {k: np.asarray(v, dtype=float)[last] for k, v in columns.items()}

    def summary(self) -> dict:
        reached = self.t_ns[-1] / NS if len(self.t_ns) else None
        return {
            "tool": self.tool,
            "status": self.status,
            "wall_s": round(self.wall_s, 3),
            "reached_s": reached,
            "errors": self.errors[:20],
            "n_errors": len(self.errors),
        }


def _child(cmd: list[str], timeout: float, log: Path, env=None, cwd=None) -> tuple[str, float]:
    """Run a child process with its output to ``log``; ('ok' | 'exit N' | 'timed out')."""
    start = time.perf_counter()
    with open(log, "w") as out:
        proc = subprocess.Popen(
            cmd, stdout=out, stderr=subprocess.STDOUT, env=env, cwd=cwd, start_new_session=True
        )
        try:
            code = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            proc.wait()
            return f"timed out after {timeout:g} s", time.perf_counter() - start
        except BaseException:  # Ctrl-C: the child goes too
            os.killpg(proc.pid, 9)
            proc.wait()
            raise
    return ("ok" if code == 0 else f"exit {code}"), time.perf_counter() - start


# ---- ours -------------------------------------------------------------------------------------


def run_ours(archive: Path, stop: float, work: Path, patterns, timeout: float) -> ToolRun:
    from master.compare import read_run, signal_names

    run = ToolRun("cosim run")
    out = work / f"{archive.stem}_cosim.mcap"
    run.status, run.wall_s = _child(
        [*_cosim(), "run", str(archive), "--stop-time", repr(stop), "-o", str(out)],
        timeout,
        work / f"{archive.stem}_cosim.log",
    )
    if out.exists():
        data = read_run(out)
        names = signal_names(data)
        columns, t = {}, None
        for name in _wanted(names, patterns):
            topic, field, k = names[name]
            channel = data.channels[topic]
            t = channel.t
            columns[name] = channel.column(field, k)
        run.set_rows(t if t is not None else [], columns)
    return run


# ---- OMSimulator ------------------------------------------------------------------------------


def _oms_env(work: Path) -> dict:
    """A bare environment: nothing of this checkout, its Python or its virtual environment."""
    return {"PATH": "/usr/bin:/bin", "HOME": str(work), "TMPDIR": str(work)}


def _oms_worker(package: str, archive: str, stop: str, result: str) -> int:
    """In a child process: OMSimulator's Python package runs the archive."""
    sys.path.insert(0, str(Path(package).parent))
    from OMSimulator import OMSimulator

    oms = OMSimulator()
    model, status = oms.importFile(archive)
    if status != oms.status_ok:
        print(f"error: importFile: status {status}")
        return 1
    for call, args in (
        ("setResultFile", (result,)),
        ("setStopTime", (float(stop),)),
        ("instantiate", ()),
        ("initialize", ()),
        ("simulate", ()),
        ("terminate", ()),
    ):
        status = getattr(oms, call)(model, *args)
        if status not in (oms.status_ok, oms.status_warning):
            print(f"error: {call}: status {status}")
            return 1
    oms.delete(model)
    return 0


def _read_csv(path: Path, prefix: str, patterns) -> tuple[list[float], dict[str, list[float]]]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    header = [h.strip().strip('"') for h in rows[0]]
    picked = {
        i: h[len(prefix) :]
        for i, h in enumerate(header)
        if h.startswith(prefix) and _base(h[len(prefix) :]) in patterns
    }
    data = [r for r in rows[1:] if r]
    return [float(r[0]) for r in data], {
        name: [float(r[i]) for r in data] for i, name in picked.items()
    }


def run_omsimulator(
    tool: str, archive: Path, stop: float, work: Path, patterns, name: str, timeout: float
) -> ToolRun:
    run = ToolRun("OMSimulator")
    result = work / f"{archive.stem}_oms.csv"
    result.unlink(missing_ok=True)
    temp = work / "oms_tmp"
    temp.mkdir(exist_ok=True)
    env = _oms_env(work)
    if Path(tool).is_dir():
        env["LD_LIBRARY_PATH"] = os.pathsep.join(
            filter(None, [str(Path(tool).parent), os.environ.get("LD_LIBRARY_PATH")])
        )
        cmd = [
            sys.executable,
            __file__,
            "--oms-worker",
            tool,
            str(archive),
            repr(stop),
            str(result),
        ]
    else:
        cmd = [
            tool,
            str(archive),
            f"--stopTime={stop!r}",
            f"--resultFile={result}",
            f"--tempDir={temp}",
        ]
    log = work / f"{archive.stem}_oms.log"
    run.status, run.wall_s = _child(cmd, timeout, log, env=env, cwd=temp)
    run.errors = [
        line.strip()
        for line in log.read_text(errors="replace").splitlines()
        if line.startswith("error:")
    ]
    if result.exists() and result.stat().st_size:
        run.set_rows(*_read_csv(result, f"{name}.{name}.", patterns))
    shutil.rmtree(temp, ignore_errors=True)
    return run


# ---- libcosim ---------------------------------------------------------------------------------


def _libcosim_worker(archive: str, stop: str, result: str, *patterns: str) -> int:
    """In a child process: libcosim runs the archive at its own algorithm's step (the SSD's
    com.opensimulationplatform annotation), one row per step, flushed as it goes."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_ssp_file(archive)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    picked = []  # (slave index, reference, "unit.variable")
    for slave in execution.slave_infos():
        unit = slave.name.decode()
        for variable in execution.slave_variables(slave.index):
            name = f"{unit}.{variable.name.decode()}"
            if _base(name) in patterns and variable.type == 0:  # Real
                picked.append((slave.index, variable.reference, name))
    stop_ns = int(round(float(stop) * NS))
    with open(result, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["time", *[p[2] for p in picked]])
        while execution.status().current_time < stop_ns:
            if not execution.step(1):
                print("error: a step failed", flush=True)
                return 1
            row = [execution.status().current_time / NS]
            for index, reference, _ in picked:
                row.extend(observer.last_real_values(index, [reference]))
            out.writerow(row)
            f.flush()
    return 0


def run_libcosim(archive: Path, stop: float, work: Path, patterns, timeout: float) -> ToolRun:
    run = ToolRun("libcosim")
    result = work / f"{archive.stem}_libcosim.csv"
    result.unlink(missing_ok=True)
    temp = work / "libcosim_tmp"
    temp.mkdir(exist_ok=True)
    env = dict(os.environ, TMPDIR=str(temp))
    log = work / f"{archive.stem}_libcosim.log"
    run.status, run.wall_s = _child(
        [
            sys.executable,
            __file__,
            "--libcosim-worker",
            str(archive),
            repr(stop),
            str(result),
            *patterns,
        ],
        timeout,
        log,
        env=env,
    )
    run.errors = [
        line.strip()
        for line in log.read_text(errors="replace").splitlines()
        if "error" in line.lower()
    ]
    if result.exists() and result.stat().st_size:
        run.set_rows(*_read_csv(result, "", patterns))
    shutil.rmtree(temp, ignore_errors=True)
    return run


# ---- a Jacobi master of our own ---------------------------------------------------------------


def _jacobi_worker(archive: str, stop: str, result: str, refresh: str, *patterns: str) -> int:
    """In a child process: the archive's units stepped Jacobi-wise by a few lines of this
    script (every unit from the outputs of the previous point, at the base step), then the
    outputs handed to the inputs: all at once (``refresh`` "0", as libcosim does), or first those
    of the units without direct feedthrough and then those of the others, read again after
    their inputs were set (``refresh`` "1", as OMSimulator's dependency graph does)."""
    from master.fmu import FmuUnit
    from master.scenario import base_step_ns, load_scenario
    from master.ssp import temporary_folders
    from master.system import require_system

    with temporary_folders():
        system = require_system(load_scenario(archive), [])
        model = system.scenario.model
        units = {name: FmuUnit(system.descriptions[name], name) for name in model.units}
        for name, unit in units.items():
            unit.instantiate()
            unit.setup_experiment(0.0, float(stop))
            for var, value in system.parameters[name].items():
                unit.set_value(var, value)
            unit.enter_initialization_mode()
            for var, value in system.input_values[name].items():
                unit.set_value(var, value)
            unit.prepare_io([], [])
        for unit in units.values():
            unit.exit_initialization_mode()
        feedthrough = {n for n in units if system.descriptions[n].has_feedthrough}
        links = [link for link in system.links if link.src_unit not in feedthrough] + [
            link for link in system.links if link.src_unit in feedthrough
        ]

        def transfer(again: bool) -> None:
            if again:  # in order, each source read after its own inputs were set
                for link in links:
                    units[link.dst_unit].set_value(
                        link.dst_var, units[link.src_unit].get_value(link.src_var)
                    )
                return
            values = [(link, units[link.src_unit].get_value(link.src_var)) for link in links]
            for link, value in values:
                units[link.dst_unit].set_value(link.dst_var, value)

        for _ in units:  # the initial values through every unit
            transfer(True)
        h_ns = base_step_ns(model)
        picked = [
            (name, var)
            for name, desc in system.descriptions.items()
            for var in desc.variables
            if _base(f"{name}.{var}") in patterns
        ]
        with open(result, "w", newline="") as f:
            out = csv.writer(f)
            out.writerow(["time", *[f"{n}.{v}" for n, v in picked]])
            for k in range(int(round(float(stop) * NS)) // h_ns):
                for unit in units.values():
                    unit.do_step(k * h_ns / NS, h_ns / NS)
                transfer(refresh == "1")
                out.writerow([(k + 1) * h_ns / NS, *[units[n].get_value(v) for n, v in picked]])
                f.flush()
        for unit in units.values():
            unit.free()
    return 0


def run_jacobi(
    archive: Path, stop: float, work: Path, patterns, timeout: float, refresh: bool
) -> ToolRun:
    run = ToolRun("Jacobi, feedthrough read again" if refresh else "Jacobi, outputs once")
    tag = "jacobi_refresh" if refresh else "jacobi_once"
    result = work / f"{archive.stem}_{tag}.csv"
    result.unlink(missing_ok=True)
    temp = work / f"{tag}_tmp"
    temp.mkdir(exist_ok=True)
    run.status, run.wall_s = _child(
        [
            sys.executable,
            __file__,
            "--jacobi-worker",
            str(archive),
            repr(stop),
            str(result),
            "1" if refresh else "0",
            *patterns,
        ],
        timeout,
        work / f"{archive.stem}_{tag}.log",
        env=dict(os.environ, TMPDIR=str(temp)),
    )
    if result.exists() and result.stat().st_size:
        run.set_rows(*_read_csv(result, "", patterns))
    shutil.rmtree(temp, ignore_errors=True)
    return run


# ---- comparison -------------------------------------------------------------------------------


def differences(ours: ToolRun, theirs: ToolRun) -> dict[str, dict]:
    """Per signal: the largest |theirs - ours| on the times both recorded, and where."""
    common, i_ours, i_theirs = np.intersect1d(ours.t_ns, theirs.t_ns, return_indices=True)
    out = {}
    for name, values in ours.values.items():
        if name not in theirs.values or not len(common):
            continue
        diff = np.abs(theirs.values[name][i_theirs] - values[i_ours])
        k = int(np.nanargmax(diff)) if np.isfinite(diff).any() else 0
        out[name] = {
            "max_abs_diff": float(np.nanmax(diff)) if np.isfinite(diff).any() else float("nan"),
            "at_s": common[k] / NS,
            "max_abs_ours": float(np.max(np.abs(values[i_ours]))),
            "points": len(common),
        }
    return out


def _print_tool(run: ToolRun, diffs: dict) -> None:
    reached = f"{run.t_ns[-1] / NS:.4g} s" if len(run.t_ns) else "nothing"
    print(
        f"  {run.tool}: {run.status} in {run.wall_s:.1f} s, recorded up to {reached}"
        + (f", {len(run.errors)} error message(s), first: {run.errors[0]}" if run.errors else "")
    )
    for name, d in diffs.items():
        print(
            f"    {name:24s} max |diff| {d['max_abs_diff']:.3e} at t = {d['at_s']:.4g} s "
            f"(max |{name}| {d['max_abs_ours']:.3e}, {d['points']} points)"
        )


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--oms-worker"]:
        return _oms_worker(*argv[1:])
    if argv[:1] == ["--libcosim-worker"]:
        return _libcosim_worker(*argv[1:])
    if argv[:1] == ["--jacobi-worker"]:
        return _jacobi_worker(*argv[1:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--omsimulator",
        default=os.environ.get("OMSIMULATOR"),
        help="OMSimulator executable or its Python package's folder",
    )
    parser.add_argument("--scenario", nargs="+", default=list(SCENARIOS))
    parser.add_argument("--stop-time", type=float, default=2.5)
    parser.add_argument("--timeout", type=float, default=600.0, help="per tool run, s")
    parser.add_argument("--signals", nargs="+", default=list(SIGNALS))
    parser.add_argument(
        "--tools",
        default="omsimulator,libcosim,jacobi",
        help="which of omsimulator, libcosim, jacobi (this script's own two "
        "Jacobi masters) to run, comma-separated (default: all)",
    )
    parser.add_argument("-o", "--output", default="runs/interop")
    args = parser.parse_args(argv)
    if not args.stop_time > 0 or not args.timeout > 0:
        print("interop.py: --stop-time and --timeout must be > 0", file=sys.stderr)
        return 2
    chosen = {t.strip() for t in args.tools.split(",") if t.strip()}
    if chosen - {"omsimulator", "libcosim", "jacobi"}:
        print(
            f"interop.py: --tools: unknown {sorted(chosen - {'omsimulator', 'libcosim', 'jacobi'})}"
            " (expected omsimulator, libcosim, jacobi)",
            file=sys.stderr,
        )
        return 2
    try:
        import libcosimpy  # noqa: F401

        has_libcosim = True
    except ImportError:
        has_libcosim = False
    work = Path(args.output).resolve()
    work.mkdir(parents=True, exist_ok=True)
    print(machine_info())
    report = {}
    for scenario in args.scenario:
        archive = work / f"{scenario}.ssp"
        status, _ = _child(
            [*_cosim(), "export-ssp", scenario, "-o", str(archive)],
            600,
            work / f"{scenario}_export.log",
        )
        if status != "ok":
            print(
                f"interop.py: cosim export-ssp {scenario}: {status} (see "
                f"{work / f'{scenario}_export.log'})",
                file=sys.stderr,
            )
            return 2
        print(f"{scenario}: {archive} to {args.stop_time:g} s")
        ours = run_ours(archive, args.stop_time, work, args.signals, args.timeout)
        _print_tool(ours, {})
        entry = {"cosim run": ours.summary()}
        tools = []
        if "omsimulator" not in chosen:
            pass
        elif args.omsimulator:
            tools.append(
                lambda: run_omsimulator(
                    args.omsimulator,
                    archive,
                    args.stop_time,
                    work,
                    args.signals,
                    scenario,
                    args.timeout,
                )
            )
        else:
            print("  OMSimulator: skipped (no --omsimulator or OMSIMULATOR)")
        if "libcosim" not in chosen:
            pass
        elif has_libcosim:
            tools.append(
                lambda: run_libcosim(archive, args.stop_time, work, args.signals, args.timeout)
            )
        else:
            print("  libcosim: skipped (libcosimpy is not installed)")
        for refresh in (True, False) if "jacobi" in chosen else ():
            tools.append(
                lambda refresh=refresh: run_jacobi(
                    archive, args.stop_time, work, args.signals, args.timeout, refresh
                )
            )
        for make in tools:
            run = make()
            diffs = differences(ours, run)
            _print_tool(run, diffs)
            entry[run.tool] = {**run.summary(), "differences": diffs}
        report[scenario] = entry
    (work / "interop.json").write_text(json.dumps(report, indent=2))
    print(f"wrote {work / 'interop.json'}")
    return 0


if __name__ == "__main__":
    run_main(main)
