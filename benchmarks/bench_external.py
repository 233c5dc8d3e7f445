"""External units (docs/external.md): what a controller in another process costs, in lock-step
and at real time.

    python benchmarks/bench_external.py [--stop-time 2.5] [--repeats 3] [--realtime-runs 1]

- lock-step: paper_ctc_twin with controller.fmu, and tests/scenarios/paper_ctc_external.yaml
  with ``python -m cosim.ctc_client`` in its own process, in the compiled loop (the external
  unit through its callback) and in the Python loop; the stepping loop's wall time (medians
  of ``--repeats`` alternating rounds), the round trips, and whether /mechanics is the same
  bytes as controller.fmu's;
- real time: the same at ``--realtime`` (1x) with ``on_miss: hold`` and the default timeout
  (the step, 1 ms): the misses and the round trips (median, p99, max), ``--realtime-runs``
  runs, and the same with the C clients of docs/external.md: the one serving controller.fmu's
  binary (the same law), the PD one (its own law, tau_m_ref only);
- the floor: the C client alone, no simulation: STEP datagrams of the twin's size sent at 1 kHz
  on the wall clock (a sleep between them, as the paced loop sleeps) and their replies, to tell
  what the loopback and the scheduler of this machine cost from what the run adds.

Prints the machine and its load first.
"""

from __future__ import annotations

import argparse
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from machine import machine_info, run_main  # noqa: E402
from mcap.reader import make_reader  # noqa: E402

from cosim.app.cli import twin_application  # noqa: E402
from master.run import run_scenario  # noqa: E402

SCENARIO = ROOT / "tests" / "scenarios" / "paper_ctc_external.yaml"
APP = twin_application()


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def mechanics(path: Path) -> list[bytes]:
    with open(path, "rb") as stream:
        return [m.data for _, c, m in make_reader(stream).iter_messages(topics=["/mechanics"])]


def with_client(command: list[str], scenario: Path, out: Path, overrides: list[str], **kwargs):
    """A run of ``scenario`` against a client process started by ``command`` (its address
    the last override); the summary."""
    client = subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        return run_scenario(
            scenario,
            out,
            overrides=overrides,
            fmu_search=APP.fmu_search(),
            progress=False,
            **kwargs,
        )
    finally:
        try:
            client.wait(timeout=10)
        except subprocess.TimeoutExpired:
            client.kill()


def python_client(port: int) -> list[str]:
    return [sys.executable, "-m", "cosim.ctc_client", "--address", f"udp://127.0.0.1:{port}"]


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:.3f}"


def lock_step(folder: Path, stop: float, repeats: int) -> None:
    walls = {
        "controller.fmu, compiled loop": [],
        "external, compiled loop": [],
        "external, Python loop": [],
    }
    trips, same = [], True
    reference = folder / "fmu.mcap"
    for _ in range(repeats):
        summary = run_scenario(
            APP.resolve_scenario("paper_ctc_twin"),
            reference,
            stop_time=stop,
            fmu_search=APP.fmu_search(),
            progress=False,
        )
        walls["controller.fmu, compiled loop"].append(summary.wall_loop_s)
        for engine, label in (
            ("native", "external, compiled loop"),
            ("python", "external, Python loop"),
        ):
            port = free_port()
            out = folder / f"external_{engine}.mcap"
            summary = with_client(
                python_client(port),
                SCENARIO,
                out,
                [f"controller.external=udp://127.0.0.1:{port}"],
                stop_time=stop,
                engine=engine,
            )
            walls[label].append(summary.wall_loop_s)
            trips.append(summary.external["controller"])
            same &= mechanics(out) == mechanics(reference)
    print(f"\nlock-step, {stop:g} s simulated, python -m cosim.ctc_client (medians of {repeats}):")
    print(f"{'loop':36s} {'wall [s]':>9s} {'x real time':>12s} {'us per step':>12s}")
    for label, values in walls.items():
        wall = statistics.median(values)
        print(f"{label:36s} {wall:9.3f} {stop / wall:12.1f} {wall / stop * 1e3:12.1f}")
    print(
        f"round trip: median {ms(statistics.median(t['round_trip_median_s'] for t in trips))}"
        f" ms, p99 {ms(statistics.median(t['round_trip_p99_s'] for t in trips))} ms; "
        f"misses {sum(t['misses'] for t in trips)}; /mechanics the same bytes as "
        f"controller.fmu's: {same}"
    )


def c_client(folder: Path) -> tuple[list[str], Path]:
    """The docs' C client, compiled; and a scenario declaring only its tau_m_ref."""
    from support.toolchain import c_compiler
    from test_external import c_example

    source = folder / "pd_client.c"
    source.write_text(c_example())
    binary = folder / "pd_client"
    subprocess.run([c_compiler(), "-std=c11", "-O2", str(source), "-o", str(binary)], check=True)
    text = SCENARIO.read_text()
    text = (
        text.split("        tau_ref:", 1)[0]
        + "    on_miss: stop\n"
        + text.split("    on_miss: stop\n", 1)[1]
    )
    scenario = folder / "pd.yaml"
    scenario.write_text(text)
    return [str(binary)], scenario


def floor(command: list[str], steps: int) -> dict:
    """Round trips of the C client alone: HELLO, INIT, then ``steps`` STEPs (12 inputs) at
    1 kHz of wall time, each waited for up to 1 s; the round trips (s) and how many took longer
    than the step (1 ms)."""
    from support.external_protocol import HEADER, INIT, MAGIC, STEP, VERSION, bye, hello

    port = free_port()
    client = subprocess.Popen(command + [str(port)], stdout=subprocess.DEVNULL)
    trips = []
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            sock.connect(("127.0.0.1", port))
            sock.settimeout(1.0)
            names = [f"q_meas[{i}]" for i in range(1, 7)] + [f"qd_meas[{i}]" for i in range(1, 7)]
            layout = hello(
                1,
                0,
                1_000_000,
                [(n, "Real", "rad") for n in names],
                [(f"tau_m_ref[{i}]", "Real", "N.m") for i in range(1, 7)],
            )
            for _ in range(100):  # the client may not listen yet
                try:
                    sock.send(layout)
                    sock.recv(65536)
                    break
                except (socket.timeout, ConnectionRefusedError):
                    time.sleep(0.05)
            values = bytes(8 * 12)
            sock.send(HEADER.pack(MAGIC, VERSION, INIT, 0, 0) + values)
            sock.recv(65536)
            due = time.perf_counter()
            for seq in range(1, steps + 1):
                due += 1e-3
                time.sleep(max(due - time.perf_counter(), 0.0))
                sent = time.perf_counter()
                sock.send(HEADER.pack(MAGIC, VERSION, STEP, seq, seq * 1_000_000) + values)
                sock.recv(65536)
                trips.append(time.perf_counter() - sent)
            sock.send(bye(1, steps * 1_000_000, "done"))
    finally:
        try:
            client.wait(timeout=10)
        except subprocess.TimeoutExpired:
            client.kill()
    trips.sort()
    return {
        "median": statistics.median(trips),
        "p99": trips[int(0.99 * (len(trips) - 1))],
        "max": trips[-1],
        "over_step": sum(t > 1e-3 for t in trips),
        "steps": len(trips),
    }


def real_time(folder: Path, stop: float, runs: int) -> None:
    print(f"\nat --realtime (1x), {stop:g} s simulated, on_miss hold, timeout = the step (1 ms):")
    print(
        f"{'client':28s} {'missed':>8s} {'late':>6s} {'median [ms]':>12s} {'p99 [ms]':>9s} "
        f"{'max [ms]':>9s} {'late samples':>13s}"
    )
    from test_external import fmu_client

    c_command, c_scenario = c_client(folder)
    c_ctc = fmu_client(folder)
    clients = (
        ("python -m cosim.ctc_client", python_client, SCENARIO),
        (
            "C client, controller.fmu",
            lambda port: [a.replace("{port}", str(port)) for a in c_ctc],
            SCENARIO,
        ),
        ("C PD client (docs)", lambda port: c_command + [str(port)], c_scenario),
    )
    for label, command, scenario in clients:
        for _ in range(runs):
            port = free_port()
            summary = with_client(
                command(port),
                scenario,
                folder / "rt.mcap",
                [f"controller.external=udp://127.0.0.1:{port}", "controller.on_miss=hold"],
                stop_time=stop,
                speed=1.0,
            )
            ext, rt = summary.external["controller"], summary.realtime
            print(
                f"{label:28s} {ext['misses']:>4d}/{ext['steps']:<4d}{ext['late_replies']:>6d}"
                f" {ms(ext['round_trip_median_s']):>12s} {ms(ext['round_trip_p99_s']):>9s} "
                f"{ms(ext['round_trip_max_s']):>9s} {rt['late_samples']:>8d}/{rt['samples']}"
            )
    steps = round(stop * 1e3)
    for _ in range(runs):
        f = floor(c_command, steps)
        print(
            f"{'C client alone (floor)':28s} {f['over_step']:>4d}/{f['steps']:<4d}{'-':>6s}"
            f" {ms(f['median']):>12s} {ms(f['p99']):>9s} {ms(f['max']):>9s} {'-':>13s}"
        )
    print("(missed: replies not within the timeout; for the floor: round trips over 1 ms)")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stop-time", type=float, default=2.5)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--realtime-runs", type=int, default=1)
    args = parser.parse_args()
    print(machine_info(f"load average {os.getloadavg()[0]:.2f}"))
    APP.prepare_run(SCENARIO)
    with tempfile.TemporaryDirectory(prefix="bench_external_") as folder:
        lock_step(Path(folder), args.stop_time, args.repeats)
        real_time(Path(folder), args.stop_time, args.realtime_runs)
    return 0


if __name__ == "__main__":
    run_main(main)
