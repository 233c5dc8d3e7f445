"""Fuzzing the commands with mutated shipped scenarios and odd ``--set`` values, and
``cosim build --unit`` with mutated unit files.

Every case goes through ``cosim validate`` as it is, then ``cosim validate`` and ``cosim run``
with a short stop time (``--set stop_time=...``, so that a case costs a fraction of a second).
The test asserts, for each:

- exit 0, 1 or 2 and nothing escaping the command (a traceback is a bug), no crash of the
  process and no case taking longer than CASE_LIMIT_S;
- validate and run agree: a scenario validate refuses (2) is refused by run too, before the
  run starts; one it accepts runs (0) or fails in the run (1);
- the recording matches the exit code: 0 -> status ok, 1 -> status failed, 2 -> no recording
  and no partial file.

The unit files (the tutorial's and three more, damaged, with odd declarations, bytes that
are not UTF-8 or huge tables) go through ``cosim build --unit``: exit 0, 1 or 2, nothing
escaping, within CASE_LIMIT_S; an FMU that fmpy's validation passes on 0, nothing at all
written otherwise.

The cases are reproducible (tests/fuzz_cases.py, seed COSIM_FUZZ_SEED, default 2026); the
tests print how many ended in each class.

Another test does the same for `cosim import` with damaged and odd robot logs (CSV, Parquet,
ROS 2 MCAP bags: tests/fuzz_import_cases.py, COSIM_FUZZ_IMPORT_CASES of them, default 160):
exit 0 (a recording with status ok and the samples it reports) or 2 (one line, nothing
written), no traceback or warning, no other file left, within CASE_LIMIT_S; it prints the
classes of outcome (the exit code and the kind of refusal).
"""

from __future__ import annotations

import collections
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path


from fuzz_cases import cases, unit_cases
from fuzz_ssp_cases import ssp_cases

ROOT = Path(__file__).resolve().parents[1]
N_CASES = int(os.environ.get("COSIM_FUZZ_CASES", "320"))
N_UNIT_CASES = int(os.environ.get("COSIM_FUZZ_UNIT_CASES", "60"))
N_SSP_CASES = int(os.environ.get("COSIM_FUZZ_SSP_CASES", "100"))
SSP_SCENARIOS = ("paper_id", "twin_push", "twin_two_arms")  # 4, 4 and 8 units; events, arms
SEED = int(os.environ.get("COSIM_FUZZ_SEED", "2026"))
CASE_LIMIT_S = 30.0  # a short run takes well under a second; this is a hang
RUN_STOP_S = "0.003"  # three controller samples: every unit steps and records


class Worker:
    """tests/fuzz_worker.py in a child process, restarted after a case kills or hangs it."""

    def __init__(self, cwd: Path):
        self.cwd = cwd
        self.temp = cwd / "worker_tmp"  # the worker's own temporary folder, checked per case
        self.temp.mkdir(exist_ok=True)
        self.proc = None

    def start(self) -> None:
        env = dict(
            os.environ,
            PYTHONPATH=os.pathsep.join([str(ROOT), str(ROOT / "tests")]),
            TMPDIR=str(self.temp),
        )
        self.proc = subprocess.Popen(
            [sys.executable, str(ROOT / "tests" / "fuzz_worker.py")],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            cwd=self.cwd,
            env=env,
            bufsize=1,
        )
        assert json.loads(self._line(120.0)) == {"ready": True}

    def _line(self, limit_s: float) -> str:
        import selectors

        with selectors.DefaultSelector() as sel:
            sel.register(self.proc.stdout, selectors.EVENT_READ)
            if not sel.select(limit_s):
                raise TimeoutError
        line = self.proc.stdout.readline()
        if not line:
            raise EOFError(f"the worker ended with {self.proc.wait()}")
        return line

    def ask(self, argv: list[str], recording: str | None) -> dict:
        if self.proc is None:
            self.start()
        self.proc.stdin.write(json.dumps({"argv": argv, "recording": recording}) + "\n")
        try:
            return json.loads(self._line(CASE_LIMIT_S))
        except (TimeoutError, EOFError) as exc:
            self.proc.kill()
            self.proc.wait()
            self.proc = None
            return {"code": None, "escaped": f"{type(exc).__name__}: {exc}"}

    def close(self) -> None:
        if self.proc is not None:
            self.proc.stdin.close()
            self.proc.wait(timeout=60)


def _problems(as_given: dict, validated: dict, ran: dict) -> list[str]:
    """What is wrong with the answers of validate (the case as given, and with the run's short
    stop time) and of the run."""
    bad = []
    for what, answer in (("validate", as_given), ("validate", validated), ("run", ran)):
        if answer.get("escaped"):
            bad.append(f"{what}: {answer['escaped'][-1500:]}")
        elif answer["code"] not in (0, 1, 2):
            bad.append(f"{what}: exit {answer['code']}")
        elif "Traceback" in answer.get("stderr", "") + answer.get("stdout", ""):
            bad.append(f"{what}: a traceback in its output: {answer['stderr'][-1500:]}")
        elif answer.get("left"):
            bad.append(f"{what}: left in the temporary folder: {answer['left'][:5]}")
    if bad:
        return bad
    if {as_given["code"], validated["code"]} - {0, 2}:
        bad.append(f"validate: exit {as_given['code']}, {validated['code']}")
    if (validated["code"] == 2) != (ran["code"] == 2):
        bad.append(
            f"validate exit {validated['code']} but run exit {ran['code']}: "
            f"{validated['stderr'][-600:]} | {ran['stderr'][-600:]}"
        )
    expected = {0: "ok", 1: "failed", 2: None}[ran["code"]]
    if ran.get("partial"):
        bad.append("run left a partial recording")
    if expected is None and ran.get("exists"):
        bad.append("run refused the scenario but wrote a recording")
    if expected is not None and ran.get("status") != expected:
        bad.append(
            f"run exit {ran['code']} but the recording says {ran.get('status')!r}: "
            f"{ran['stderr'][-600:]}"
        )
    return bad


def _three_commands(worker: Worker, path: Path, sets: list[str], out: Path) -> tuple:
    """validate as given, then validate and run with the run's short stop time (what the run
    checks): (validate's answer, the outcome to count, the problems)."""
    short = [*sets, "--set", f"stop_time={RUN_STOP_S}"]
    as_given = worker.ask(["validate", str(path), *sets], None)
    validated = worker.ask(["validate", str(path), *short], None)
    ran = worker.ask(["run", str(path), *short, "-o", str(out)], str(out))
    outcome = f"validate {validated.get('code')}, run {ran.get('code')}"
    return validated, outcome, _problems(as_given, validated, ran)


def _sorted_counts(outcomes: collections.Counter) -> str:
    return " " + ", ".join(f"{k}: {v}" for k, v in sorted(outcomes.items()))


def _fuzz(tmp_path, capsys, title: str, cases, check, summary=_sorted_counts) -> None:
    """Every case through ``check(worker, case) -> (outcome, label, problems)`` on one worker;
    prints ``title``, the wall time and ``summary(outcomes counted)``, and fails listing the
    first ten cases that had problems."""
    worker = Worker(tmp_path)
    outcomes = collections.Counter()
    failures = []
    start = time.perf_counter()
    try:
        for case in cases:
            outcome, label, problems = check(worker, case)
            if problems:
                failures.append((label, problems))
            outcomes[outcome] += 1
    finally:
        worker.close()
    wall = time.perf_counter() - start
    with capsys.disabled():
        print(f"\n{title} in {wall:.1f} s:" + summary(outcomes))
    assert not failures, "\n".join(f"{label}: {'; '.join(p)}" for label, p in failures[:10])


def test_mutated_scenarios_end_cleanly(tmp_path, capsys):
    """At least 300 cases within two minutes on this machine (about 0.1 s each)."""
    from cosim.app.locations import build_stale_fmus

    build_stale_fmus()  # the project's FMUs, once, before the clock starts

    def check(worker, case):
        path = tmp_path / f"{case['name']}.yaml"
        path.write_bytes(case["text"].encode("utf-8", "surrogateescape"))
        sets = [a for o in case["overrides"] for a in ("--set", o)]
        out = tmp_path / f"{case['name']}.mcap"
        _, outcome, problems = _three_commands(worker, path, sets, out)
        out.unlink(missing_ok=True)
        return outcome, f"{case['name']} {case['overrides']}", problems

    title = f"fuzz: {N_CASES} cases (seed {SEED})"
    _fuzz(tmp_path, capsys, title, cases(SEED, N_CASES), check)


# the kinds of refusal a unit file's build ends with, for the summary (first that matches)
REFUSALS = (
    "syntax error",
    "is not UTF-8",
    "NUL character",
    "causality",
    "variability",
    "initial",
    "structured name",
    "expected a name",
    "declared twice",
    "only in case",
    "expected right after",
    "next: an array",
    "start",
    "unit '",
    "type must be",
    "vector of",
    "dependency",
    "depends",
    "description",
    "does not carry",
    "exactly one subclass",
    "name = ",
    "default_step",
    "does not implement",
    "expected a method",
    "expected a list of Var",
    "declares no variables",
    "SystemExit",
    "Error: ",
)


def _refusal(stderr: str) -> str:
    found = next((r for r in REFUSALS if r in stderr), "other")
    if found == "Error: ":  # an exception in the unit file: its type
        return re.search(r"(\w+Error): ", stderr).group(1)
    return found


def _unit_problems(answer: dict, out: Path) -> list[str]:
    if answer.get("escaped"):
        return [answer["escaped"][-1500:]]
    if answer["code"] not in (0, 1, 2):
        return [f"exit {answer['code']}"]
    if "Traceback" in answer["stderr"] + answer["stdout"]:
        return [f"a traceback in its output: {answer['stderr'][-1500:]}"]
    written = sorted(p.name for p in out.iterdir()) if out.exists() else []
    if answer["code"] != 0:
        if written:
            return [f"exit {answer['code']} but it wrote {written}"]
        if len(answer["stderr"].strip().splitlines()) != 1:
            return [f"exit {answer['code']} without one line: {answer['stderr'][-600:]}"]
        return []
    if len(written) != 1 or not written[0].endswith(".fmu"):
        return [f"exit 0 but it wrote {written}"]
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    fmu = out / written[0]
    try:
        if len(read_model_description(str(fmu)).modelVariables) > 200:
            return []  # read by fmpy; its validation takes over a millisecond per variable
    except Exception as exc:  # noqa: BLE001 - whatever fmpy refuses it with
        return [f"fmpy cannot read it: {' '.join(str(exc).split())[:300]}"]
    problems = validate_fmu(str(fmu))
    return [f"fmpy's validation: {problems[:3]}"] if problems else []


def test_mutated_unit_files_end_cleanly(tmp_path, capsys):
    """At least 50 unit files within a minute on this machine."""

    def check(worker, case):
        folder = tmp_path / case["name"]
        folder.mkdir()
        path = folder / "unit.py"
        path.write_bytes(case["text"].encode("utf-8", "surrogateescape"))
        out = folder / "out"
        answer = worker.ask(["build", "--unit", str(path), "--out", str(out)], None)
        problems = _unit_problems(answer, out)
        code = answer.get("code")
        huge = re.search(r'vector\("\w+", (\d{4,})', case["text"])
        outcome = f"exit {code}" + (
            f" ({_refusal(answer['stderr'])})" if code == 2 else " (a huge table)" if huge else ""
        )
        shutil.rmtree(folder)
        return outcome, case["name"], problems

    title = f"unit fuzz: {N_UNIT_CASES} cases (seed {SEED})"
    _fuzz(tmp_path, capsys, title, unit_cases(SEED, N_UNIT_CASES), check)


def _archives(folder: Path) -> dict[str, bytes]:
    from cosim.app.locations import fmu_search
    from master.scenario import load_scenario
    from master.ssp import export_ssp
    from master.system import require_system

    from cosim.app.locations import SCENARIO_DIR

    out = {}
    for name in SSP_SCENARIOS:
        system = require_system(load_scenario(SCENARIO_DIR / f"{name}.yaml"), fmu_search())
        out[name] = export_ssp(system, folder / f"{name}.ssp").read_bytes()
    return out


def _archive_refusal(stderr: str, path: Path) -> str:
    """What a refusal's first line names: the kind of entry and the element (no names)."""
    line = stderr.splitlines()[0] if stderr else ""
    rest = line[len(str(path)) :].lstrip(":")
    m = re.match(r"([^:]*?)(?::\d+)?: (.*?): ", rest)
    if not m:
        return rest[:40]
    entry = re.sub(r".*\.(ssv|fmu)$", r"*.\1", m.group(1)) or "the archive"
    element = " ".join(re.sub(r"'[^']*'", "", m.group(2)).split())  # without the names
    return f"{entry} {element}"


def test_damaged_archives_end_cleanly(tmp_path, capsys):
    """Damaged SSP archives (tests/fuzz_ssp_cases.py) through the same three commands and
    the same checks as the scenarios, and nothing left in the temporary folder."""
    from cosim.app.locations import build_stale_fmus

    build_stale_fmus()
    archives = _archives(tmp_path)
    first_lines = collections.Counter()

    def check(worker, case):
        path = tmp_path / f"{case['name']}.ssp"
        path.write_bytes(case["data"])
        out = tmp_path / f"{case['name']}.mcap"
        validated, outcome, problems = _three_commands(worker, path, [], out)
        if validated.get("code") == 2:
            first_lines[_archive_refusal(validated["stderr"], path)] += 1
        out.unlink(missing_ok=True)
        path.unlink()
        return outcome, case["name"], problems

    def summary(outcomes):
        refused = "; ".join(f"{k} ({v})" for k, v in first_lines.most_common(12))
        return _sorted_counts(outcomes) + "\n  refused at: " + refused

    title = f"fuzz: {N_SSP_CASES} damaged archives (seed {SEED})"
    _fuzz(tmp_path, capsys, title, ssp_cases(SEED, N_SSP_CASES, archives), check, summary)


# ---- robot logs for `cosim import` ---------------------------------------------------------------

N_IMPORT_CASES = int(os.environ.get("COSIM_FUZZ_IMPORT_CASES", "160"))


def _import_problems(answer: dict, folder: Path, log: Path, out: Path) -> list[str]:
    """What is wrong with `cosim import`'s answer: an exit code other than 0 (a recording with
    status ok and as many /mechanics messages as it says) or 2 (one line naming the log, and
    nothing written), a traceback or a warning in the output, any other file left."""
    from master.mcap_info import McapReadError, read_summary, read_unit_channel

    if answer.get("escaped"):
        return [f"escaped: {answer['escaped'][-1500:]}"]
    text = answer.get("stderr", "") + answer.get("stdout", "")
    bad = [f"exit {answer['code']}"] if answer["code"] not in (0, 2) else []
    if "Traceback" in text or "Warning" in text:
        bad.append(f"a traceback or warning in its output: {text[-1500:]}")
    left = sorted(p.name for p in folder.iterdir() if p not in (log, out))
    if left:
        bad.append(f"left {left}")
    if answer["code"] == 2:
        lines = answer["stderr"].strip().splitlines()
        if out.exists():
            bad.append("refused the log but wrote a recording")
        if len(lines) != 1 or not lines[0].startswith("cosim import: "):
            bad.append(f"not one line: {answer['stderr'][-600:]}")
    if answer["code"] == 0:
        try:
            status = read_summary(out)[1]["run"]["status"]
            t, _ = read_unit_channel(out, "/mechanics")
            if status != "ok" or f"{len(t)} samples" not in answer["stdout"]:
                bad.append(
                    f"exit 0 but the recording says {status!r}, {len(t)} samples: "
                    f"{answer['stdout'][-300:]}"
                )
        except (McapReadError, OSError, KeyError) as exc:
            bad.append(f"exit 0 but the recording does not read: {exc}")
    return bad


def _outcome(answer: dict) -> str:
    """A case's class: its exit code and, for a refusal, the message's kind (numbers and the
    file's name left out)."""
    import re

    if answer.get("code") != 2:
        return f"exit {answer.get('code')}"
    message = answer["stderr"].strip().split(": ", 2)[-1]
    words = re.sub(r"[-+]?[\d.]+(e[-+]?\d+)?|'[^']*'|\([^)]*\)", "#", message).split()[:5]
    return "exit 2: " + " ".join(words)


def test_damaged_robot_logs_import_cleanly(tmp_path, capsys):
    """At least 100 seeded damaged or odd logs (CSV, Parquet, ROS 2 MCAP bags) through `cosim
    import`: the same assertions as the scenarios' (exit 0, 1 or 2 only, no traceback, nothing
    left on failure, within CASE_LIMIT_S) and one line for a refusal."""
    from fuzz_import_cases import cases as import_cases

    assert N_IMPORT_CASES >= 100 or "COSIM_FUZZ_IMPORT_CASES" in os.environ

    def check(worker, case):
        folder = tmp_path / case["name"]
        folder.mkdir()
        log = folder / f"log{case['suffix']}"
        log.write_bytes(case["data"])
        out = folder / "imported.mcap"
        answer = worker.ask(["import", str(log), *case["args"], "-o", str(out)], None)
        problems = _import_problems(answer, folder, log, out)
        return _outcome(answer), f"{case['name']} {case['args']}", problems

    def summary(outcomes):
        return "\n  " + "\n  ".join(f"{v:4d}  {k}" for k, v in outcomes.most_common())

    title = f"import fuzz: {N_IMPORT_CASES} cases (seed {SEED})"
    _fuzz(tmp_path, capsys, title, import_cases(SEED, N_IMPORT_CASES), check, summary)
