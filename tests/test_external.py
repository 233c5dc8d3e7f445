"""External units (docs/external.md, master/external.py): a scenario unit that is a process
behind a UDP socket. The protocol's datagrams; the scenario's checks of an external unit; a
client that answers each step closes the loop in lock-step in both stepping loops, its every
output recorded as the answer to that step's inputs and time; the controller unit's law in an
external process (cosim.ctc_client in Python, and the C client of docs/external.md serving
controller.fmu's binary) records paper_ctc_twin to the last bit; the C PD client of
docs/external.md, compiled here, closes the loop of the twin.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from cosim.app.cli import twin_application
from master.run import run_scenario
from master.scenario import ScenarioError, load_scenario
from master.schedule import SimulationError
from master.system import build_system
from support import external_protocol as protocol
from support.toolchain import c_compiler

sys.path.insert(0, str(Path(__file__).parent))
from external_clients import echo, started  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
COSIM = [str(Path(sys.executable).with_name("cosim"))]
SCENARIOS = Path(__file__).parent / "scenarios"
APP = twin_application()
NS = 1_000_000_000
STEP_NS = 1_000_000

ECHO = """\
name: external_echo
stop_time: 0.2
units:
  ext:
    external: {address}
    step: 1.0e-3
    interface:
      inputs: {{u: {{size: 2, unit: m}}}}
      outputs: {{y: {{size: 2, unit: m, safe: [-1.0, -2.0]}}, k: {{type: Integer}}}}
    inputs: {{u: [1.0, 2.0]}}
    timeout: {timeout}
    connect_timeout: {connect_timeout}
    on_miss: {policy}
events:
  - {{time: 0.1, set: "ext.u[1]", value: 5.0}}
"""


def echo_scenario(
    folder: Path,
    address: str,
    timeout: float = 2.0,
    policy: str = "stop",
    connect_timeout: float = 5.0,
    name: str = "echo.yaml",
) -> Path:
    path = folder / name
    path.write_text(
        ECHO.format(
            address=address, timeout=timeout, policy=policy, connect_timeout=connect_timeout
        )
    )
    return path


def decoded(path: Path, topic: str) -> list[tuple[int, object]]:
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=[topic])]


def metadata(path: Path) -> dict[str, dict[str, str]]:
    with open(path, "rb") as stream:
        return {m.name: m.metadata for m in make_reader(stream).iter_metadata()}


def expected_echo(t_ns: int) -> tuple[list[float], int]:
    """What the echo client answered for the output recorded at t_ns: the reply to INIT
    (t = 0) or to the STEP from t_ns - 1 ms, whose inputs were u, ext.u[1] = 5 from 0.1 s."""
    start = max(t_ns - STEP_NS, 0)
    seq = t_ns // STEP_NS
    u = np.array([5.0 if start >= 100 * STEP_NS else 1.0, 2.0])
    return list(echo(seq, start, u, 3)[:2]), seq


# ---- the protocol -------------------------------------------------------------------------


def test_hello_carries_the_layout_and_reads_back():
    inputs = [("q[1]", "Real", "rad"), ("on", "Boolean", None)]
    outputs = [("tau", "Real", "N.m"), ("n", "Integer", None)]
    data = protocol.hello(77, 5, 1_000_000, inputs, outputs)
    assert protocol.read_header(data) == (protocol.HELLO, 77, 5)
    assert protocol.read_hello(data) == (1_000_000, inputs, outputs)


@pytest.mark.parametrize(
    "data, says",
    [
        (b"COSX", "shorter than the 24-byte header"),
        (b"XXXX" + bytes(20), "does not start with b'COSX'"),
        (protocol.HEADER.pack(b"COSX", 2, protocol.STEP, 1, 0), "protocol version 2"),
        (protocol.HEADER.pack(b"COSX", 1, 99, 1, 0), "unknown kind 99"),
    ],
)
def test_a_datagram_that_is_not_the_protocol_is_refused_saying_why(data, says):
    with pytest.raises(protocol.ProtocolError, match=re.escape(says)):
        protocol.read_header(data)


@pytest.mark.parametrize(
    "text",
    [
        "tcp://127.0.0.1:5",
        "udp://127.0.0.1",
        "udp://:5",
        "udp://127.0.0.1:0",
        "udp://127.0.0.1:70000",
        "udp://127.0.0.1:5/x",
    ],
)
def test_an_address_that_is_not_udp_host_port_is_refused(text):
    with pytest.raises(ValueError, match="expected udp://HOST:PORT"):
        protocol.parse_address(text)


# ---- the scenario's checks ------------------------------------------------------------------


@pytest.mark.parametrize(
    "edit, key, says",
    [
        (
            (
                "    external: udp://127.0.0.1:1\n",
                "    fmu: x.fmu\n    external: udp://127.0.0.1:1\n",
            ),
            "units.ext",
            "not both",
        ),
        (
            ("    external: udp://127.0.0.1:1\n", "    external: tcp://127.0.0.1:1\n"),
            "units.ext.external",
            "expected udp://HOST:PORT",
        ),
        (
            ("{y: {size: 2", "{missed: {size: 2"),
            "units.ext.interface.outputs",
            "the output the master adds",
        ),
        (
            ("    on_miss: stop\n", "    on_miss: stop\n    parameters: {gain: 2}\n"),
            "units.ext",
            "an external unit has no parameters",
        ),
        (
            ("size: 2, unit: m, safe: [-1.0, -2.0]", "size: 2, unit: m, safe: [-1.0]"),
            "units.ext.interface.outputs",
            "2 elements, got a list of 1",
        ),
        (("    on_miss: stop\n", "    on_miss: retry\n"), "units.ext.on_miss", "hold"),
    ],
)
def test_a_wrong_external_unit_is_refused_with_its_line(tmp_path, edit, key, says):
    text = echo_scenario(tmp_path, "udp://127.0.0.1:1").read_text().replace(*edit)
    assert text.count(edit[1].splitlines()[0])
    with pytest.raises(ScenarioError) as info:
        load_scenario(tmp_path / "echo.yaml", text=text)
    problem = next(p for p in info.value.problems if p.key.startswith(key))
    assert says in problem.message and problem.line is not None, info.value


def test_connections_to_an_external_unit_are_checked_like_an_fmus(tmp_path):
    """Its declared units of measure and sizes meet the FMUs' (paper_ctc_external's
    controller takes q_meas in rad; declared in deg it is refused, naming both ends)."""
    text = (SCENARIOS / "paper_ctc_external.yaml").read_text()
    assert (
        build_system(load_scenario(SCENARIOS / "paper_ctc_external.yaml"), APP.fmu_search())[1]
        == []
    )
    wrong = text.replace("q_meas: {size: 6, unit: rad}", "q_meas: {size: 6, unit: deg}")
    (tmp_path / "wrong.yaml").write_text(wrong)
    _, problems = build_system(load_scenario(tmp_path / "wrong.yaml"), APP.fmu_search())
    assert any(
        "unit mismatch: mechanics.q[1] is in rad, controller.q_meas[1] expects deg" in p.message
        for p in problems
    ), problems


# ---- lock-step with a client that answers ---------------------------------------------------


@pytest.mark.parametrize("engine", ["native", "python"])
def test_each_recorded_output_is_the_clients_answer_to_that_step(tmp_path, engine):
    client = started("echo")
    out = tmp_path / "echo.mcap"
    summary = run_scenario(
        echo_scenario(tmp_path, client.address), out, engine=engine, progress=False
    )
    client.join(5)
    records = decoded(out, "/ext")
    assert [t for t, _ in records] == list(range(0, 201 * STEP_NS, STEP_NS))
    for t_ns, message in records:
        y, seq = expected_echo(t_ns)
        assert (list(message.y), message.k, message.missed) == (y, seq, False), t_ns
    stats = summary.external["ext"]
    assert (stats["steps"], stats["misses"], stats["late_replies"]) == (200, 0, 0)
    assert stats["round_trips"] == 201  # INIT and every step
    assert client.byes == ["the run ended at t = 0.2 s"]  # a clean end
    assert '"misses": 0' in metadata(out)["external"]["ext"]


def test_a_run_without_its_client_fails_naming_the_address(tmp_path):
    """Nothing listens at the address: after connect_timeout the run fails (exit 1) with a
    finished recording that says why, and no traceback."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as free:
        free.bind(("127.0.0.1", 0))
        address = f"udp://127.0.0.1:{free.getsockname()[1]}"
    out = tmp_path / "none.mcap"
    started_at = time.monotonic()
    done = subprocess.run(
        [*COSIM, "run", str(echo_scenario(tmp_path, address, connect_timeout=0.5)), "-o", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 1 and "Traceback" not in done.stderr
    assert f"ext (external, {address})" in done.stderr
    assert "no client answered within connect_timeout = 0.5 s" in done.stderr
    assert time.monotonic() - started_at < 60
    run = metadata(out)["run"]
    assert run["status"] == "failed" and run["failed_unit"] == "ext"


def test_the_master_waits_for_its_client_connect_timeout_long(tmp_path):
    """HELLO goes out every 0.1 s until connect_timeout (0.5 s), not longer: the run fails
    between 0.5 s and 0.5 s plus what a loaded machine adds (1 s) after it started."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as free:
        free.bind(("127.0.0.1", 0))
        address = f"udp://127.0.0.1:{free.getsockname()[1]}"
    scenario = echo_scenario(tmp_path, address, connect_timeout=0.5)
    started_at = time.monotonic()
    with pytest.raises(SimulationError, match="no client answered"):
        run_scenario(scenario, tmp_path / "none.mcap", progress=False)
    assert 0.5 <= time.monotonic() - started_at < 1.5


# ---- the controller's law outside the twin ---------------------------------------------------


def _messages(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list] = {}
    with open(path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=False):
            out.setdefault(channel.topic, []).append((message.log_time, message.data))
    return out


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def _client_process(command: list[str]) -> subprocess.Popen:
    return subprocess.Popen(
        command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


@pytest.fixture(scope="module")
def fmu_twin(tmp_path_factory) -> Path:
    """paper_ctc_twin with controller.fmu, recorded."""
    out = tmp_path_factory.mktemp("fmu_twin") / "fmu.mcap"
    APP.prepare_run(SCENARIOS / "paper_ctc_external.yaml")
    run_scenario(
        APP.resolve_scenario("paper_ctc_twin"), out, fmu_search=APP.fmu_search(), progress=False
    )
    return out


def _closes_the_twin_to_the_bit(fmu_run: Path, command: list[str], port: int, folder: Path):
    """paper_ctc_external with ``command`` (a client listening at ``port``) in lock-step
    records what paper_ctc_twin with controller.fmu recorded: every message of the mechanics,
    drives, drivetrain and viewer channels the same bytes, every controller output the same
    doubles, no reply missed; the client ends with 0 after the run's BYE."""
    ext_run = folder / "external.mcap"
    address = f"udp://127.0.0.1:{port}"
    client = _client_process(command)
    try:
        summary = run_scenario(
            SCENARIOS / "paper_ctc_external.yaml",
            ext_run,
            overrides=[f"controller.external={address}"],
            fmu_search=APP.fmu_search(),
            progress=False,
        )
        _, err = client.communicate(timeout=30)
    finally:
        client.kill()
    assert client.returncode == 0, err
    ours, theirs = _messages(ext_run), _messages(fmu_run)
    assert set(ours) == set(theirs)
    for topic in set(theirs) - {"/controller"}:
        assert ours[topic] == theirs[topic], topic
    fmu_ctl, ext_ctl = decoded(fmu_run, "/controller"), decoded(ext_run, "/controller")
    assert [t for t, _ in fmu_ctl] == [t for t, _ in ext_ctl]
    for field in ("tau_m_ref", "tau_ref", "q_ref", "qd_ref", "qdd_ref", "err", "qd_est"):
        a = np.array([getattr(m, field) for _, m in fmu_ctl])
        b = np.array([getattr(m, field) for _, m in ext_ctl])
        assert a.tobytes() == b.tobytes(), field
    assert not any(m.missed for _, m in ext_ctl)
    assert summary.external["controller"]["misses"] == 0


def test_the_controllers_law_in_another_process_records_the_twin_to_the_bit(fmu_twin, tmp_path):
    """python -m cosim.ctc_client: the same law, written again in Python against the
    protocol (cosim.client)."""
    port = _free_udp_port()
    _closes_the_twin_to_the_bit(
        fmu_twin,
        [sys.executable, "-m", "cosim.ctc_client", "--address", f"udp://127.0.0.1:{port}"],
        port,
        tmp_path,
    )


def fmu_client(folder: Path) -> list[str]:
    """The C client of docs/external.md that serves an FMU's binary, compiled as the docs say,
    and its command for controller.fmu and paper_ctc_external's layout (the port to append)."""
    from fmpy import extract, read_model_description

    source = folder / "fmu_client.c"
    source.write_text(c_example("c-fmu-client"))
    binary = folder / "fmu_client"
    subprocess.run(
        [
            c_compiler(),
            "-std=c11",
            "-O2",
            "-Wall",
            "-Werror",
            str(source),
            "-o",
            str(binary),
            "-ldl",
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    APP.prepare_run(APP.resolve_scenario("paper_ctc_twin"))  # controller.fmu built
    fmu = next(
        place / "controller.fmu"
        for place in APP.fmu_search()
        if (place / "controller.fmu").is_file()
    )  # the one a scenario would take
    unzipped = Path(extract(str(fmu), unzipdir=str(folder / "controller")))
    description = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in description.modelVariables}
    interface = (
        load_scenario(SCENARIOS / "paper_ctc_external.yaml").model.units["controller"].interface
    )
    inputs, outputs = (
        [
            n if s.size == 1 else f"{n}[{i}]"
            for n, s in signals.items()
            for i in range(1, s.size + 1)
        ]
        for signals in (interface.inputs, interface.outputs)
    )
    library = unzipped / "binaries" / "linux64" / "controller.so"
    return [
        str(binary),
        "{port}",
        str(library),
        description.guid,
        ",".join(str(vr[n]) for n in inputs),
        ",".join(str(vr[n]) for n in outputs),
    ]


def test_the_c_client_hosting_controller_fmu_records_the_twin_to_the_bit(fmu_twin, tmp_path):
    """The C client of docs/external.md that serves an FMU's binary, with controller.fmu's
    library: the unit's own law in a C process of its own."""
    port = _free_udp_port()
    command = [part.replace("{port}", str(port)) for part in fmu_client(tmp_path)]
    _closes_the_twin_to_the_bit(fmu_twin, command, port, tmp_path)


# ---- the C client of docs/external.md --------------------------------------------------------


def c_example(marker: str = "c-client") -> str:
    """A C client in docs/external.md (the code block after its marker)."""
    text = (ROOT / "docs" / "external.md").read_text()
    block = text.split(f"<!-- test:{marker} -->", 1)[1]
    return block.split("```c\n", 1)[1].split("```", 1)[0]


def test_the_c_client_of_the_docs_closes_the_loop_of_the_twin(tmp_path):
    """Compiled as the docs say, it holds the arm where it started with its PD law: each
    recorded motor torque command is that law of the joint angles and speeds the mechanics
    recorded at the step's start, to the bit (the C doubles and numpy's agree: -std=c11
    contracts no multiply-add), and no reply is missed."""
    source = tmp_path / "pd_client.c"
    source.write_text(c_example())
    binary = tmp_path / "pd_client"
    subprocess.run(
        [c_compiler(), "-std=c11", "-O2", "-Wall", "-Werror", str(source), "-o", str(binary)],
        check=True,
        capture_output=True,
        text=True,
    )
    port = _free_udp_port()
    scenario = (SCENARIOS / "paper_ctc_external.yaml").read_text()
    scenario = (
        scenario.split("        tau_ref:", 1)[0]
        + "    on_miss: stop\n"
        + scenario.split("    on_miss: stop\n", 1)[1]
    )
    (tmp_path / "hold.yaml").write_text(scenario.replace("stop_time: 2.5", "stop_time: 0.5"))
    out = tmp_path / "hold.mcap"
    client = _client_process([str(binary), str(port)])
    try:
        summary = run_scenario(
            tmp_path / "hold.yaml",
            out,
            fmu_search=APP.fmu_search(),
            overrides=[f"controller.external=udp://127.0.0.1:{port}"],
            progress=False,
        )
        _, err = client.communicate(timeout=30)
    finally:
        client.kill()
    assert client.returncode == 0, err
    mechanics = dict(decoded(out, "/mechanics"))
    commands = decoded(out, "/controller")
    q0 = np.array(mechanics[0].q)
    kp, kd = _pd_gains(c_example())
    for t_ns, message in commands:
        state = mechanics[max(t_ns - STEP_NS, 0)]
        law = kp * (q0 - np.array(state.q)) - kd * np.array(state.qd)
        assert np.array(message.tau_m_ref).tobytes() == law.tobytes(), t_ns
    assert summary.external["controller"]["misses"] == 0
    assert len(commands) == 501


def _pd_gains(source: str) -> tuple[float, float]:
    kp = float(re.search(r"#define KP ([0-9.e+-]+)", source).group(1))
    kd = float(re.search(r"#define KD ([0-9.e+-]+)", source).group(1))
    return kp, kd


@pytest.mark.parametrize("command", ["export-ssp", "sweep", "verify"])
def test_what_cannot_take_an_external_unit_says_so_in_one_line(tmp_path, command):
    """An SSP archive holds FMUs only; a sweep runs variants side by side, which one client
    cannot serve; the monolithic reference models the project's units: each refuses the
    external unit (exit 2), naming it, and writes nothing."""
    scenario = SCENARIOS / "paper_ctc_external.yaml"
    says = f"{scenario}:10: units.controller.external: "
    if command == "sweep":
        sweep = tmp_path / "sweep.yaml"
        sweep.write_text(
            f"name: s\nscenario: {scenario}\nstop_time: 0.1\naxes:\n"
            "  drives.fidelity: [averaged, ideal]\n"
        )
        args = ["sweep", str(sweep), "-o", str(tmp_path / "out")]
    elif command == "verify":
        args = ["verify", "--scenario", str(scenario), "--json", str(tmp_path / "out")]
        says = f"{scenario}: unit controller is external (udp://127.0.0.1:47000)"
    else:
        args = ["export-ssp", str(scenario), "-o", str(tmp_path / "x.ssp")]
    done = subprocess.run([*COSIM, *args], capture_output=True, text=True, timeout=300)
    assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
    assert says in done.stderr, done.stderr
    assert not (tmp_path / "x.ssp").exists() and not (tmp_path / "out").exists()
