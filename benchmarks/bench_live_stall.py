"""A live run with a viewer that connects and never reads (docs/live.md): the real-time factor of
an unpaced run and the process's memory over a long session.

    python benchmarks/bench_live_stall.py [--seconds 60] [--rounds 1] [--scenario paper_ctc_twin]

Rounds of three runs of ``cosim run SCENARIO --speed 0 --until-stopped`` (as fast as they go,
stopped by SIGINT after ``--seconds`` of stepping), in turn: without ``--live``; with ``--live``
and no viewer; with ``--live`` and a viewer that subscribes to every channel and then stops
reading (its process stopped with SIGSTOP, its socket's receive buffer 4 KiB, so the server's
queue for it fills at once). For each: the real-time factor (simulated s / stepping-loop wall
s); the simulated seconds per CPU second of the process (all its threads, the live server's too;
other jobs on the machine change the wall time, hardly the CPU time) and its voluntary context
switches (waits) per simulated second; the resident memory (VmRSS) after 10 s, at the end and
its largest, its growth over the second half (MB a minute: the least-squares slope of the
samples, one a second), and how long the process took to end after SIGINT. The recordings are
written to a temporary folder and removed.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402
from machine import machine_info, run_main  # noqa: E402

COSIM = str(Path(sys.executable).with_name("cosim"))


def stall(url: str) -> None:
    """The viewer that never reads: connect with a 4 KiB receive buffer, subscribe to every
    channel, then stop this process (SIGSTOP) with the socket open."""
    from websockets.sync.client import connect

    port = int(url.rsplit(":", 1)[1])
    for _ in range(600):
        try:
            sock = socket.socket()
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before the window
            sock.connect(("127.0.0.1", port))
            break
        except OSError:
            sock.close()
            time.sleep(0.05)
    with connect(url, sock=sock, subprotocols=["foxglove.sdk.v1"], max_size=None) as ws:
        while True:
            message = ws.recv()
            if isinstance(message, str) and json.loads(message).get("op") == "advertise":
                channels = json.loads(message)["channels"]
                ws.send(
                    json.dumps(
                        {
                            "op": "subscribe",
                            "subscriptions": [
                                {"id": k + 1, "channelId": c["id"]} for k, c in enumerate(channels)
                            ],
                        }
                    )
                )
                break
        print("subscribed", flush=True)
        os.kill(os.getpid(), signal.SIGSTOP)  # killed by the benchmark when it is done


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as status:
        for line in status:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def one_run(scenario: str, seconds: float, live: bool, viewer: bool, folder: Path) -> dict:
    out, summary = folder / "run.mcap", folder / "run.json"
    command = [
        COSIM,
        "run",
        scenario,
        "--speed",
        "0",
        "--until-stopped",
        "-o",
        str(out),
        "--json",
        str(summary),
    ] + (["--live", "--port", "0"] if live else [])
    run = subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(run.stderr), daemon=True)
    reader.start()
    part = out.with_name(out.name + ".part")
    while not part.exists() or (live and not any("listening" in line for line in lines)):
        if run.poll() is not None:
            raise RuntimeError("".join(lines))
        time.sleep(0.05)
    client = None
    if viewer:
        url = re.search(r"ws://\S+", "".join(lines)).group(0)
        client = subprocess.Popen(
            [sys.executable, __file__, "--stall-client", url], stdout=subprocess.PIPE, text=True
        )
        client.stdout.readline()
    started, samples = time.monotonic(), []
    while time.monotonic() - started < seconds:
        samples.append((time.monotonic() - started, rss_mb(run.pid)))
        time.sleep(1.0)
    sent = time.monotonic()
    run.send_signal(signal.SIGINT)
    _, status, usage = os.wait4(run.pid, 0)  # its CPU time: what other jobs do not change
    run.returncode = os.waitstatus_to_exitcode(status)
    ended_s = time.monotonic() - sent
    if client is not None:
        client.kill()
        client.wait()
    result = json.loads(summary.read_text())
    out.unlink(missing_ok=True)
    half = np.array([(t, m) for t, m in samples if t >= seconds / 2])
    # the least-squares slope of the second half: a trend, not two samples' noise
    growth = float(np.polyfit(half[:, 0], half[:, 1], 1)[0]) * 60 if len(half) > 2 else 0.0
    at_10 = next((m for t, m in samples if t >= 10), samples[-1][1])
    return {
        "rtf": result["real_time_factor"],
        "simulated_s": result["simulated_s"],
        "per_cpu": result["simulated_s"] / (usage.ru_utime + usage.ru_stime),
        "waits": usage.ru_nvcsw / result["simulated_s"],
        "rss_10": at_10,
        "rss_end": samples[-1][1],
        "rss_max": max(m for _, m in samples),
        "growth": growth,
        "ended_s": ended_s,
        "code": run.returncode,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--scenario", default="paper_ctc_twin")
    parser.add_argument("--rounds", type=int, default=1, help="rounds of the three runs")
    parser.add_argument("--stall-client", metavar="URL", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.stall_client:
        stall(args.stall_client)
        return 0
    print(machine_info(f"load average {os.getloadavg()[0]:.2f}"))
    print(
        f"{args.scenario}, --speed 0 --until-stopped, SIGINT after {args.seconds:g} s of stepping"
    )
    print(
        f"{'run':34s} {'x real time':>11s} {'sim s/CPU s':>11s} {'waits/sim s':>11s} "
        f"{'simulated s':>11s} {'RSS 10 s':>9s} "
        f"{'RSS end':>8s} {'RSS max':>8s} {'MB/min':>7s} {'exit after':>10s}"
    )
    with tempfile.TemporaryDirectory(prefix="bench_live_stall_") as folder:
        for _ in range(args.rounds):  # alternating: the machine's drift hits each alike
            for label, live, viewer in (
                ("without --live", False, False),
                ("--live, no viewer", True, False),
                ("--live, a viewer that never reads", True, True),
            ):
                r = one_run(args.scenario, args.seconds, live, viewer, Path(folder))
                print(
                    f"{label:34s} {r['rtf']:11.2f} {r['per_cpu']:11.2f} {r['waits']:11.0f} "
                    f"{r['simulated_s']:11.1f} "
                    f"{r['rss_10']:9.1f} {r['rss_end']:8.1f} {r['rss_max']:8.1f} "
                    f"{r['growth']:7.2f} {r['ended_s']:8.2f} s"
                    + ("" if r["code"] == 0 else f" (exit {r['code']})"),
                    flush=True,
                )
    return 0


if __name__ == "__main__":
    run_main(main)
