"""A live run (``cosim run --live``): what a Foxglove WebSocket client receives while the run goes
is what the recording holds; a parameter set through the connection takes effect at the next
step, is recorded in /events, and ``--events-from`` repeats the run to the last bit.

The client (tests/foxglove_ws_client.py) is written from the protocol's specification on the
``websockets`` package, not the SDK's own client; it offers both subprotocol names.
"""

from __future__ import annotations

import base64
import json
import queue
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

sys.path.insert(0, str(Path(__file__).parent))
from foxglove_ws_client import SUBPROTOCOLS, connect_and_listen  # noqa: E402
from master.live import LiveServer  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
COSIM = [str(Path(sys.executable).with_name("cosim"))]  # the console script pip installed
NS = 1_000_000_000
STOP_S = 2.0
SET_AT_NS = 800_000_000  # the client sets the gain once it has seen this simulated time
KP_NEW = 400.0  # controller.kp[1]: 100 in paper_ctc_twin
UNIT_TOPICS = {"/controller", "/drives", "/drivetrain", "/mechanics"}


def cosim(*args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*COSIM, *args], cwd=ROOT, capture_output=True, text=True, timeout=300, **kwargs
    )


def live_run(recording: Path, *options: str) -> subprocess.Popen:
    """`cosim run paper_ctc_twin --live --port 0 <options> -o recording` started in the project
    folder, stdout and stderr piped (text)."""
    return subprocess.Popen(
        [*COSIM, "run", "paper_ctc_twin", "--live", "--port", "0", *options, "-o", str(recording)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def messages(path: Path) -> list[tuple[str, int, int, int, bytes]]:
    """(topic, log time, publish time, sequence, data) of every message, in file order."""
    with open(path, "rb") as stream:
        return [
            (c.topic, m.log_time, m.publish_time, m.sequence, m.data)
            for _, c, m in make_reader(stream).iter_messages(log_time_order=False)
        ]


def channels(path: Path) -> dict[str, tuple[str, str, str, bytes]]:
    """topic -> (message encoding, schema name, schema encoding, schema data)."""
    with open(path, "rb") as stream:
        summary = make_reader(stream).get_summary()
    return {
        c.topic: (
            c.message_encoding,
            summary.schemas[c.schema_id].name,
            summary.schemas[c.schema_id].encoding,
            summary.schemas[c.schema_id].data,
        )
        for c in summary.channels.values()
    }


def decoded(path: Path, topic: str) -> list[tuple[int, object]]:
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=[topic])]


def schema_bytes(advertised: dict) -> bytes:
    """An advertised schema as bytes: base64 for binary schema encodings (the spec)."""
    if advertised["schemaEncoding"] in ("protobuf", "flatbuffer"):
        return base64.b64decode(advertised["schema"])
    return advertised["schema"].encode()


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    """One live run of paper_ctc_twin (2 s), a client that subscribes to everything and sets
    controller.kp[1] mid-run (and, in the same request, mechanics.f_ext[1] to 1e12 N, beyond
    the table's 1e5 N); and the same scenario run unpaced without the change."""
    folder = tmp_path_factory.mktemp("live")
    recording = folder / "live.mcap"
    process = live_run(recording, "--stop-time", str(STOP_S))
    line = ""
    for _ in range(100):  # first lines: FMUs built before the run, if any were out of date
        line = process.stderr.readline()
        if (url := re.search(r"ws://\S+", line)) or not line:
            break
    assert url, line
    received = connect_and_listen(
        url.group(0),
        set_at_ns=SET_AT_NS,
        parameters=[
            {"name": "controller.kp[1]", "value": KP_NEW},
            {"name": "mechanics.f_ext[1]", "value": 1e12},
        ],
    )
    stdout, stderr = process.communicate(timeout=300)
    assert process.returncode == 0, stderr
    reference = folder / "reference.mcap"
    done = cosim("run", "paper_ctc_twin", "--stop-time", str(STOP_S), "-o", str(reference))
    assert done.returncode == 0, done.stderr
    return received, recording, reference, stdout, line + stderr


def test_client_receives_every_channel_as_recorded(live):
    received, recording, _, _, _ = live
    assert received.subprotocol in SUBPROTOCOLS
    recorded = channels(recording)
    advertised = {
        c["topic"]: (c["encoding"], c["schemaName"], c["schemaEncoding"], schema_bytes(c))
        for c in received.channels.values()
    }
    assert advertised == recorded  # every channel, the same schemas and encodings
    topics = {m[0] for m in received.messages}
    assert {"/joint_states", "/tf", "/robot_description", "/events"} | UNIT_TOPICS <= topics
    in_file = {(topic, log_time, data) for topic, log_time, _, _, data in messages(recording)}
    assert all(
        (topic, log_time, data) in in_file for topic, log_time, data, _ in received.messages
    )  # same log times, same bytes
    for topic in UNIT_TOPICS:  # at the display rate to the end, the run's last state last
        times = np.array([m[1] for m in received.messages if m[0] == topic])
        walls = np.array([m[3] for m in received.messages if m[0] == topic])
        assert times[-1] == STOP_S * NS
        # at most RATE_HZ a second of log time and of wall time (the first message, and the
        # last one that the end of the run sends, come besides)
        assert np.diff(times[1:-1]).min() >= NS / LiveServer.RATE_HZ
        assert len(times) <= LiveServer.RATE_HZ * (walls[-2] - walls[1]) + 3
        assert len(times) >= LiveServer.RATE_HZ * STOP_S / 2  # a display rate, not a trickle


def test_simulated_time_arrives_at_wall_clock_pace(live):
    """2 s simulated arrive over 2 s +- 10 % of wall time (the issue's bound); the client
    joined within the first 0.25 s."""
    received = live[0]
    stream = [(t, wall) for topic, t, _, wall in received.messages if topic == "/mechanics"]
    (t0, wall0), (t1, wall1) = stream[0], stream[-1]
    assert t0 <= 0.25 * NS
    simulated = (t1 - t0) / NS
    assert abs((wall1 - wall0) - simulated) <= 0.1 * simulated


def test_parameter_set_mid_run_changes_the_run_from_that_step(live):
    received, recording, reference, _, _ = live
    assert received.sent_at, "the client never saw t >= 0.8 s"
    events = decoded(recording, "/events")
    assert len(events) == 1
    t_event, event = events[0]
    assert (event.target, float(event.value), event.number) == ("controller.kp[1]", KP_NEW, KP_NEW)
    seen_when_sent = received.sent_at[0][1]
    assert SET_AT_NS <= seen_when_sent <= t_event <= seen_when_sent + 0.2 * NS
    ours = {(m[0], m[1]): m[4] for m in messages(recording) if m[0] != "/events"}
    theirs = {(m[0], m[1]): m[4] for m in messages(reference)}
    assert ours.keys() == theirs.keys()
    same_until = [k for k in ours if k[1] <= t_event]
    assert all(ours[k] == theirs[k] for k in same_until)  # identical up to the change
    live_ctrl, ref_ctrl = (
        dict(decoded(recording, "/controller")),
        dict(decoded(reference, "/controller")),
    )
    first = t_event + 1_000_000  # the controller's next sample
    # the tracking error there is still the same (the arm has not moved differently yet) and
    # the torque differs by M(q)[:, 0] * dKp * e_1: on joint 1 with the sign of e_1 (M > 0)
    assert list(live_ctrl[first].err) == list(ref_ctrl[first].err)
    d_tau = np.array(live_ctrl[first].tau_ref) - np.array(ref_ctrl[first].tau_ref)
    e_1 = ref_ctrl[first].err[0]
    assert d_tau[0] * e_1 > 0
    later = [t for t in live_ctrl if t > first]
    assert all(live_ctrl[t].tau_ref != ref_ctrl[t].tau_ref for t in later[:10])


def test_a_live_change_beyond_the_tables_range_is_refused_and_the_run_goes_on(live):
    """Issue 29: a live f_ext[1] of 1e12 N was taken and the mechanics' step, and the stream,
    stalled. Refused by the mechanics' table bound (1e5 N) with one line; the kp change of the
    same request is applied (the only event), and the stream runs to the end
    (test_client_receives_every_channel_as_recorded)."""
    _, recording, _, _, stderr = live
    assert (
        "live: refused: mechanics.f_ext[1]: 1000000000000.0 is above its maximum 100000"
        in stderr.splitlines()
    ), stderr
    assert [e.target for _, e in decoded(recording, "/events")] == ["controller.kp[1]"]
    assert "Traceback" not in stderr


def test_events_from_repeats_the_live_run_to_the_last_bit(live, tmp_path):
    _, recording, reference, _, _ = live
    replay = tmp_path / "replay.mcap"
    done = cosim(
        "run",
        "paper_ctc_twin",
        "--stop-time",
        str(STOP_S),
        "--events-from",
        str(recording),
        "-o",
        str(replay),
    )
    assert done.returncode == 0, done.stderr
    assert messages(replay) == messages(recording)
    assert messages(replay) != messages(reference)


def test_live_output_says_where_it_serves_and_the_pacing(live):
    _, recording, _, stdout, stderr = live
    assert re.search(r"serving ws://127\.0\.0\.1:\d+", stderr)
    assert re.search(r"realtime at 1x: \d+ of 2000 samples late", stdout.replace("\n", " "))


def _connected(port: int) -> socket.socket:
    """A TCP connection to the live server with a 4 KiB receive buffer, retried while the
    server comes up (it listens from the run loop's first step)."""
    for _ in range(100):
        client = socket.socket()
        client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        try:
            client.connect(("127.0.0.1", port))
            return client
        except OSError:
            client.close()
            time.sleep(0.1)
    raise AssertionError(f"nothing listens on port {port}")


def test_a_client_that_stops_reading_does_not_keep_the_run_alive(tmp_path):
    """A real WebSocket client (the ``websockets`` package's) subscribes to every channel and
    then reads nothing more, its socket open and its receive buffer 4 KiB: the SDK's stop
    would wait for it for ever (issue 29: not exited 45 s after a 5 s run). The run ends
    within the server's bounded stop of its end, its recording finished with status ok."""
    from websockets.sync.client import connect

    from master.mcap_info import read_summary

    recording = tmp_path / "stalled.mcap"
    started = time.monotonic()
    process = live_run(recording, "--stop-time", str(STOP_S))
    try:
        url = None
        for _ in range(100):  # FMUs built before the run, if any were out of date
            line = process.stderr.readline()
            if (url := re.search(r"ws://127.0.0.1:(\d+)", line)) or not line:
                break
        assert url, line
        client = _connected(int(url.group(1)))
        with connect(
            url.group(0),
            sock=client,
            subprotocols=SUBPROTOCOLS,
            max_queue=1,
            max_size=None,
            ping_interval=None,
            close_timeout=0,
        ) as ws:
            while (message := json.loads(ws.recv(timeout=30)))["op"] != "advertise":
                pass
            ws.send(
                json.dumps(
                    {
                        "op": "subscribe",
                        "subscriptions": [
                            {"id": k, "channelId": c["id"]}
                            for k, c in enumerate(message["channels"], 1)
                        ],
                    }
                )
            )
            subscribed = time.monotonic()
            stdout, stderr = process.communicate(timeout=60)  # not reading from here on
            ended = time.monotonic()
            client.shutdown(socket.SHUT_RDWR)
    finally:
        process.kill()
        process.wait()
    assert process.returncode == 0, stderr
    # the run's 2 s paced, the linger, then 1 s of waiting for the server's close (with a 2 s
    # wait this took 4.6-6.5 s in 20 runs); 12 s leaves room for a loaded machine, and
    # without the bound it never ends
    assert ended - subscribed < 12.0, ended - subscribed
    assert "Traceback" not in stderr, stderr  # (the server's close is waited for 1 s at most,
    # then "live: a viewer did not take the server's close ..."; this client may take it)
    assert read_summary(recording)[1]["run"]["status"] == "ok"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stalled.mcap"]
    print(
        f"stalled client: exit {ended - subscribed:.2f} s after subscribing, "
        f"{ended - started:.2f} s after start"
    )


def test_live_rate_sets_each_channels_display_rate(tmp_path):
    """--live-rate 5: a viewer gets each unit's channel at most 5 times a second of log time
    (besides the first message and the last), the recording every sample (1 kHz)."""
    recording = tmp_path / "slow.mcap"
    process = live_run(recording, "--stop-time", "1", "--live-rate", "5")
    url = re.search(r"ws://\S+", _stderr_until(process, "serving ws://")).group(0)
    received = connect_and_listen(url, timeout_s=60)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 0, stderr
    in_file = [(topic, t) for topic, t, _, _, _ in messages(recording)]
    for topic in UNIT_TOPICS:
        times = np.array([m[1] for m in received.messages if m[0] == topic])
        assert np.diff(times[1:-1]).min() >= NS / 5, topic
        assert 3 <= len(times) <= 5 * 1 + 3, (topic, len(times))
        assert sum(1 for t, _ in in_file if t == topic) == 1001, topic


@pytest.mark.parametrize(
    "args, says",
    [
        (["--live", "--live-rate", "0"], "--live: the display rate (--live-rate) must be > 0 Hz"),
        (["--live-rate", "10"], "--live-rate goes with --live"),
        (["--wait-for-viewer"], "--wait-for-viewer goes with --live"),
    ],
)
def test_live_options_without_sense_are_refused_before_the_run(tmp_path, args, says):
    done = cosim("run", "paper_ctc_twin", "--port", "0", *args, "-o", str(tmp_path / "x.mcap"))
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert says in done.stderr and len(done.stderr.splitlines()) == 1, done.stderr
    assert not list(tmp_path.iterdir())


def test_port_in_use_is_an_error_before_the_run(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        started = time.monotonic()
        done = cosim(
            "run", "paper_ctc_twin", "--live", "--port", str(port), "-o", str(tmp_path / "x.mcap")
        )
    assert done.returncode == 2
    assert f"127.0.0.1:{port}" in done.stderr and "in use" in done.stderr
    assert "Traceback" not in done.stderr
    assert not list(tmp_path.iterdir())  # nothing ran, nothing was written
    assert time.monotonic() - started < 30


def test_events_from_a_file_without_a_recording_is_a_usage_error(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    done = cosim(
        "run",
        "paper_ctc_twin",
        "--stop-time",
        "0.01",
        "--events-from",
        str(bad),
        "-o",
        str(tmp_path / "x.mcap"),
    )
    assert done.returncode == 2
    assert "--events-from" in done.stderr and "bad.mcap" in done.stderr
    assert "Traceback" not in done.stderr


def test_live_layout_shows_the_robot_recorded_signals_and_the_parameters(live):
    """foxglove/twin_live_layout.json: the 3D robot with transform preloading, plots of
    recorded fields (tracking errors, motor currents) titled with foxglovePanelTitle (the key
    Foxglove reads) and lichtblickPanelTitle (Lichtblick's), and the Parameters panel."""
    from cosim.app.locations import FOXGLOVE_LIVE_LAYOUT
    from master.mcap_info import read_summary

    layout = json.loads(FOXGLOVE_LIVE_LAYOUT.read_text())
    panels = layout["configById"]
    three_d = panels["3D!robot"]
    assert three_d["topics"]["/robot_description"]["visible"] is True
    assert three_d["scene"]["transforms"]["enablePreloading"] is True
    assert any(p.startswith("Parameters!") for p in panels)
    fields = {
        c.topic: json.loads(c.metadata["fields"])
        for c in read_summary(live[1])[0]
        if "fields" in c.metadata
    }
    plotted = set()
    for config in panels.values():
        assert config["foxglovePanelTitle"] == config["lichtblickPanelTitle"] != ""
        for path in config.get("paths", []):
            topic, _, rest = path["value"].partition(".")
            field, _, index = rest.partition("[")
            assert int(index.rstrip("]")) < len(fields[topic][field]), path["value"]
            plotted.add(f"{topic}.{field}")
    assert {"/controller.err", "/drives.i_q"} <= plotted

    def leaves(node):
        return [node] if isinstance(node, str) else leaves(node["first"]) + leaves(node["second"])

    assert sorted(leaves(layout["layout"])) == sorted(panels)


def _metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as stream:
        return {m.name: m.metadata for m in make_reader(stream).iter_metadata()}


def _stderr_until(process, marker: str, timeout_s: float = 120.0) -> str:
    """The process's stderr up to the line with ``marker``; the process is killed and the
    test fails when it does not come within ``timeout_s`` (FMUs may be built first)."""
    lines: queue.SimpleQueue = queue.SimpleQueue()
    threading.Thread(
        target=lambda: [lines.put(line) for line in process.stderr], daemon=True
    ).start()
    seen, deadline = [], time.monotonic() + timeout_s
    while not any(marker in line for line in seen):
        try:
            seen.append(lines.get(timeout=max(deadline - time.monotonic(), 0.01)))
        except queue.Empty:
            process.kill()
            pytest.fail(f"no {marker!r} within {timeout_s:g} s; stderr: {''.join(seen)}")
    return "".join(seen)


def test_wait_for_viewer_then_run_until_stopped(tmp_path):
    """--wait-for-viewer: no step before a client subscribes (the run's simulated time is at
    most the wall time from the client's connection to Ctrl-C, though the server listened
    1.5 s before); the client gets every unit's t = 0 message; --until-stopped: the run goes
    past its stop time (paper_ctc_twin: 2.5 s) until SIGINT, which ends it normally: exit 0,
    a finished recording with status ok and who stopped it."""
    recording = tmp_path / "until.mcap"
    process = live_run(recording, "--wait-for-viewer", "--until-stopped")
    text = _stderr_until(process, "the clock starts when a viewer subscribes")
    url = re.search(r"ws://\S+", text).group(0)
    time.sleep(1.5)  # listening, no viewer: the clock must not run
    connected = time.monotonic()
    stopper = threading.Timer(3.5, process.send_signal, (signal.SIGINT,))
    stopper.start()
    received = connect_and_listen(url, timeout_s=60)
    stopped = stopper.interval + connected
    stdout, _ = process.communicate(timeout=60)
    assert process.returncode == 0, stdout
    assert recording.is_file() and not recording.with_name(recording.name + ".part").exists()
    meta = _metadata(recording)
    assert meta["run"]["status"] == "ok"
    assert meta["stopped"]["by"] == "by the user"
    simulated = float(meta["run"]["simulated_s"])
    assert 2.5 < simulated <= stopped - connected  # past the stop time; none before the client
    first = {
        topic: min(t for m_topic, t, _, _ in received.messages if m_topic == topic)
        for topic in UNIT_TOPICS
    }
    assert set(first.values()) == {0}
    assert "/robot_description" in {m[0] for m in received.messages}
    assert f"stopped by the user at t = {simulated:.9g} s" in stdout.replace("\n", " ")


class _StuckServer:
    """The SDK's server as a client that never reads leaves it: stop() does not return."""

    def __init__(self):
        self.stopping = threading.Event()

    def stop(self):
        self.stopping.set()
        threading.Event().wait()


def test_the_run_does_not_wait_for_a_viewer_that_never_takes_the_close():
    """The SDK's stop waits for every client to take its close frame; LiveServer.close
    returns after LINGER_S + STOP_WAIT_S all the same and says why."""
    lines = []
    server = LiveServer(port=0, log=lines.append)
    server._claim.close()
    server.server = _StuckServer()
    started = time.monotonic()
    server.on_finish(None, None)
    server.close()
    waited = time.monotonic() - started
    assert server.server.stopping.is_set()  # it was asked to stop
    assert waited <= LiveServer.LINGER_S + LiveServer.STOP_WAIT_S + 0.5
    assert any("did not take the server's close" in line for line in lines)
