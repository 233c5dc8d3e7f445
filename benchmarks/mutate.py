"""Mutation testing of one module with cosmic-ray: which small changes of the code does no
test notice? (A benchmark: not run by CI, not part of the README's test command.)

The tool is cosmic-ray (PyPI ``cosmic-ray``), chosen over mutmut because it mutates by
operators on the module's syntax tree and runs *any* test command per mutant, with a hard
timeout per run and its results in a session database: the project's tests run as they do
in CI (``python -m pytest`` on a chosen selection, building the FMUs from the mutated copy),
a run that hangs is ended and counted, and a run cut short by the time budget can be
continued. mutmut 3 instead imports the code from its own ``mutants/`` copy inside one
pytest process, which the project's editable install (an import finder before the path)
and its subprocess tests (``cosim`` runs, compiled FMUs) defeat.

The repository's files are copied once into a temporary folder (``benchmarks/mutations.py``
does the same); cosmic-ray mutates the module there, one mutant at a time, and runs the
module's test selection (below: chosen to run in seconds) with ``PYTHONPATH`` at the copy.
The selection must pass on the unmutated copy first. Printed: every surviving mutant (its
diff), those listed as equivalent (with the reason) apart, and the counts: generated, run,
killed, survived, equivalent, timed out, not run (sample or budget).

    python benchmarks/mutate.py master/recover.py
    python benchmarks/mutate.py master/steering.py --sample 80 --budget 900
    python benchmarks/mutate.py --list
    python benchmarks/mutate.py master/recover.py --report kept.sqlite   # print a kept session
    python benchmarks/mutate.py cosim/app/import_log.py --same-as kept.sqlite  # its mutants again

Needs ``pip install cosmic-ray`` (8.9 used). The machine is shared: one module at a time,
each mutant's tests capped at ``--timeout`` s, the whole run at ``--budget`` s.
Exit 0 when at most 10 % of the mutants run survive without being equivalent, 1 otherwise,
2 for bad arguments.
"""

from __future__ import annotations

import argparse
import ast
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mutations import ROOT, _env, copy_repository  # noqa: E402
from machine import run_main  # noqa: E402

# module -> the tests that should notice a change of it (each selection runs in seconds)
TESTS = {
    "master/recover.py": ("tests/test_recover.py",),
    "master/rosbag2.py": (
        "tests/test_import.py::test_an_imported_log_exports_as_a_bag_that_rosbags_reads",
        "tests/test_rosbag.py",
    ),
    "master/steering.py": ("tests/test_steering.py", "tests/test_ranges.py"),
    "master/ssp_export.py": (
        "tests/test_ssp.py::test_every_connector_is_its_fmu_variable_with_causality_type_and_unit",
        "tests/test_ssp.py::test_parameter_values_are_the_scenario_values",
        "tests/test_ssp.py::test_enumeration_and_string_connectors_only_where_connected",
        "tests/test_ssp.py::test_integers_beyond_xs_int_go_to_the_annotation_not_the_parameter_set",
        "tests/test_ssp.py::test_every_xml_entry_of_the_archive_declares_itself",
        "tests/test_ssp.py::test_base_step_and_decimation_survive_the_round_trip",
        "tests/test_ssp.py::test_the_scenarios_events_survive_the_round_trip",
    ),
    "master/ssp_import.py": (
        "tests/test_ssp_values.py",
        "tests/test_ssp_input.py",
        "tests/test_ssp.py",
    ),
    "master/ssp_archive.py": ("tests/test_ssp_archive.py", "tests/test_ssp_input.py"),
    "master/system.py": (
        "tests/test_validation.py",
        "tests/test_any_fmu.py",
        "tests/test_fmi3_master.py::test_types_and_shapes_that_do_not_fit_are_reported_naming_both_ends",
        "tests/test_fmi3_master.py::test_a_value_that_does_not_fit_its_fmi3_type_is_refused",
    ),
    "master/recorder.py": (
        "tests/test_recorder.py",
        "tests/test_any_fmu.py",
        "tests/test_master_robot.py::test_native_loop_records_what_the_python_loop_records",
        "tests/test_recording_safety.py::test_a_second_recorder_on_the_same_file_is_refused",
        "tests/test_recording_safety.py::test_a_partial_file_left_by_a_killed_run_is_taken_over",
        "tests/test_fmi3_master.py::test_every_channel_of_a_mixed_recording_decodes",
    ),
    "cosim/app/import_log.py": ("tests/test_import.py",),
    "cosim/identification": (  # tests/test_identify.py's simulated runs take minutes
        "tests/test_identify_exact.py",
        "tests/test_identify.py::test_newey_west_gives_the_long_run_variance_of_correlated_scores",
        "tests/test_identify.py::test_inverse_dynamics_counts_the_rotor_inertia_once",
    ),
    "fmu_sources/user_unit.py": (  # not the tutorial's FMU (its build alone takes 12 s)
        "tests/test_user_unit_checks.py",
        "tests/test_user_unit.py::test_every_type_through_fmpy_simulate",
        "tests/test_user_unit.py::test_a_type_given_as_data_is_the_type_it_names",
        "tests/test_user_unit.py::test_an_error_in_the_step_stops_the_run_with_its_message",
        "tests/test_user_unit.py::test_a_non_finite_output_stops_the_run_naming_it",
        "tests/test_user_unit.py::test_a_bad_unit_file_is_refused_with_its_line",
        "tests/test_user_unit.py::test_direct_feedthrough_recomputes_outputs_on_a_get",
        "tests/test_user_unit.py::test_a_unit_subclassing_one_imported_from_another_module_is_the_one_unit",
        "tests/test_user_unit.py::test_reading_a_variable_the_unit_does_not_declare_stops_the_run_naming_it",
        "tests/test_user_unit.py::test_a_unit_file_compiles_with_its_own_future_statements_only",
        "tests/test_user_unit.py::test_import_called_without_a_level_works_in_the_fmu",
    ),
}

# (module, the mutant's new line, stripped) -> why no test can tell it from the original
EQUIVALENT: dict[tuple[str, str], str] = {
    (
        "master/recover.py",
        "fcntl.flock(stream.fileno(), fcntl.LOCK_SH ^ fcntl.LOCK_NB)",
    ): "LOCK_SH and LOCK_NB are distinct bits (1, 4): | and ^ give the same flags",
    (
        "master/recover.py",
        "fcntl.flock(stream.fileno(), fcntl.LOCK_SH + fcntl.LOCK_NB)",
    ): "LOCK_SH and LOCK_NB are distinct bits (1, 4): | and + give the same flags",
    (
        "cosim/app/import_log.py",
        'writer = McapWriter(stream, compression="zstd", chunk_size=1 | 20)',
    ): "chunks of 21 bytes instead of 1 MiB: the same records and messages, in more chunks",
    (
        "cosim/app/import_log.py",
        'f"{MAX_SPAN_NS / 999999999.0:.6g} s (64-bit nanoseconds): is the time unit right?"',
    ): "the longest span as the message prints it, to 6 digits: 2**63 / 999999999 s and "
    "2**63 / 1e9 s are both 9.22337e+09 s",
    (
        "master/steering.py",
        'return pad + struct.pack("<I", len(data)) + data, offset + len(pad) % 4 + len(data)',
    ): "each string's end 4 bytes short: the next string's padding (mod 4) and, after the two "
    "strings, the number's (mod 8) are the same",
    (
        "master/steering.py",
        'start = 0.0 if var.type >= "Real" else ""',
    ): "a start of None is never reached: an input without a start value is refused at "
    "validate unless the scenario gives one, and parameters have start values",
    ("master/steering.py", "@dataclass(frozen=False)"): "no code changes or hashes a Settable",
    (
        "master/steering.py",
        'elif var.causality == "parameter" and var.variability >= "tunable":',
    ): "tunable sorts last of FMI's variabilities (constant, continuous, discrete, fixed, "
    "tunable): >= is ==",
    ("cosim/identification/data.py", "@dataclass(frozen=False)"): "no code assigns to a "
    "Measurements or a Samples, and none hashes one (their fields are numpy arrays: hashing "
    "fails either way)",
    (
        "master/steering.py",
        "topics=[EVENTS_TOPIC], log_time_order=True",
    ): "the replay applies each change at its own time; mcap's time order keeps the file's "
    "order among equal times, so the same changes are applied in the same order",
    (
        "master/ssp_export.py",
        'if type_ is "Enumeration":  # names an ssd:Enumerations entry (see _enumerations)',
    ): "type_ is one of SSP_TYPE's literal values, and equal string literals are one object",
    (
        "master/ssp_export.py",
        "{**unit.model_dump(exclude=IN_SSP_UNIT ^ unit.external_only_keys()), **extra}",
    ): "the two key sets are disjoint (fmu, parameters, inputs; external and its keys): "
    "^ is their union",
    (
        "master/ssp_import.py",
        "deepest, todo = -1, [(value, 1)]",
    ): "the depth starts as max(deepest, 1): every value is at least 1 deep, so a start of -1 "
    "or 0 gives the same depth",
    (
        "master/system.py",
        "if len(b.desc) is len(scenario.model.units):",
    ): "two unit counts: CPython keeps one object per int from -5 to 256, so `is` is `==`",
    (
        "master/system.py",
        "u: sum(1 for s, d in edges if d == u and s in remaining and s is not u)",
    ): "edges hold no unit's link to itself and d == u, so s != u always, and so is s is not u",
    (
        "master/system.py",
        "if p is not unit and (group[unit] is None or group[p] == group[unit])",
    ): "a unit that is itself a producer of v.name was passed over just before (continue), so "
    "p != unit always holds, and so does p is not unit (both are keys of self.desc)",
    (
        "master/system.py",
        "return (len(names),) if len(names) > 1 or name != names[ -1] else ()",
    ): "the second test is reached only with one name, which is both names[0] and names[-1]",
    (
        "master/system.py",
        "if var is not None and var.base == name and len(var.shape) > 0:",
    ): "a 1-D array named whole has the shape (its element count,), which the other branch "
    "gives too",
    (
        "master/ssp_export.py",
        "variable = next((v for v in desc.md.modelVariables if v.name is name), None)",
    ): "the name looked up is a Variable's fmi_name, which FmuDescription takes from the very "
    "fmpy variable of desc.md (v.name, an array's base v.name): `is` finds the same one",
    (
        "master/ssp_export.py",
        '_declared_type(desc, variable.fmi_name) if variable.type is not "Enumeration" else None',
    ): "a variable's type is fmpy's string read from the XML, never the literal's object: "
    "every declared type is looked up, and only an Enumeration's has items (FMI: a "
    "declaredType is of its variable's own type)",
    (
        "master/ssp_export.py",
        '_declared_type(desc, variable.fmi_name) if variable.type <= "Enumeration" else None',
    ): "the types before Enumeration (Binary, Boolean, Clock) have declared types too, but "
    "without items (FMI: a declaredType is of its variable's own type): none is entered",
    (
        "master/ssp_export.py",
        "attrs = {k: str(getattr(base, k)) for k in _BASE_UNITS if getattr(base, k, 1)}",
    ): "base is fmpy's BaseUnit, which has every one of the eight exponents (default 0): "
    "getattr's default is never taken",
    (
        "master/ssp_export.py",
        'if type_ <= "Real" and variable.unit:',
    ): "the types before Real (Binary, Boolean, Enumeration, Integer) have no unit: fmpy reads "
    "a variable's unit for Real, Float32 and Float64 only, and the FMI 2.0 and 3.0 schemas "
    "give no other type definition a unit attribute",
    (
        "master/ssp_export.py",
        'variable.causality <= "parameter" and variable.name in values',
    ): "the causalities before parameter (calculatedParameter, independent, input, local) "
    "have no value but an input's: a scenario's value for any causality but parameter, "
    "structuralParameter or input is refused (system.py's SETTABLE), and robot_file's are "
    "the robot parameters",
    (
        "master/ssp_archive.py",
        "chunk = src.read(min(2%20, left + 1))",
    ): "unpacked in chunks of 2 bytes, not 1 MiB: the same bytes written, and the declared "
    "size checked after each chunk as before",
    (
        "master/ssp_archive.py",
        "chunk = src.read(min(2**20, left + 2))",
    ): "up to two bytes past the declared size read instead of one: an entry that unpacks to "
    "more is refused the same, before that chunk is written",
    (
        "master/ssp_archive.py",
        "return f.read(limit ** 1)[:limit]",
    ): "limit bytes read instead of limit + 1, cut to limit: the entry's size is at most "
    "limit (checked before), zipfile's reader returns at most that size and checks the CRC "
    "once it has returned it, so the same bytes or the same error",
    (
        "master/ssp_archive.py",
        "chunk = src.read(min(2*20, left + 1))",
    ): "unpacked in chunks of 40 bytes, not 1 MiB: the same bytes written, and the declared "
    "size checked after each chunk as before",
    (
        "master/ssp_archive.py",
        "chunk = src.read(min( 1**20, left + 1))",
    ): "unpacked in chunks of 1 byte, not 1 MiB: the same bytes written, and the declared "
    "size checked after each chunk as before",
    (
        "master/ssp_archive.py",
        "chunk = src.read(min(2** 21, left + 1))",
    ): "unpacked in chunks of 2 MiB, not 1 MiB: the same bytes written, and the declared "
    "size checked after each chunk as before",
    (
        "master/ssp_archive.py",
        "chunk = src.read(min(2**20, left ** 1))",
    ): "the last read asks for the bytes left, not one more: zipfile's reader never returns "
    "more than the declared size (it cuts the stream there and checks the CRC: a longer "
    "stream is 'Bad CRC-32', tried on stored and deflated entries), so both end at the same "
    "byte with the same error",
    (
        "master/ssp_archive.py",
        "return f.read(limit // 1)[:limit]",
    ): "limit bytes read instead of limit + 1, cut to limit: the entry's size is at most "
    "limit (checked before), zipfile's reader returns at most that size and checks the CRC "
    "once it has returned it, so the same bytes or the same error",
    (
        "master/ssp_archive.py",
        "if info.flag_bits & 0:",
    ): "zipfile refuses an encrypted entry itself (RuntimeError 'is encrypted, password "
    "required for extraction'), which read and extract turn into a ValueError naming the "
    "encryption too (tests/test_ssp_archive.py's encrypted entry passes either way)",
    (
        "fmu_sources/user_unit.py",
        "first = elements[ -1] if elements else v",
    ): "every element kept has the kind of the array's first (a mismatch is refused at once): "
    "the last one's type, causality and variability are the first's",
    (
        "fmu_sources/user_unit.py",
        'if level >= 0 and (name == "fmu_sources" or name.startswith("fmu_sources.")):',
    ): "a unit's module is top-level (no package): a relative import (level > 0) fails with "
    "the same ImportError whatever name it is given",
    (
        "fmu_sources/user_unit.py",
        "if elements and previous != elements[-1]:",
    ): "a table's names are unique (a second is refused when the table is made) and Vars "
    "compare by their name among their fields: two are equal only when they are one",
    ("master/recorder.py", "if every != 1:"): "a decimation is an integer >= 1 (the "
    "scenario's schema: ge=1): != 1 is > 1",
    ("master/recorder.py", "if every > 0:"): "a decimation is an integer >= 1 (the "
    "scenario's schema: ge=1), and decimating by 1 keeps every row (k % 1 == 0)",
    (
        "master/recorder.py",
        "count, every = self._count[unit], self.decimation.get(unit, 0)",
    ): "a unit without a decimation keeps every row either way: neither 0 nor 1 is > 1",
    (
        "master/recorder.py",
        "self._queue.close(cancel=False)",
    ): "run.py discards a recording before its start (no writer thread) or after an OSError: "
    "from the thread's drain (its failed queue skips the jobs left anyway) or after it (none "
    "is left): no job is pending for cancel to skip",
    (
        "master/recorder.py",
        "except CosmicRayTestingException as exc:  # noqa: BLE001 - a bug in writing a batch: "
        "the run failed",
    ): "run.py's _finish drains the writer thread before any on_finish and takes a batch's "
    "error as the run's; the thread raises an error once, so this drain has none left "
    "(tests/test_recorder.py's broken hook: the run fails, its file readable and saying why)",
    (
        "master/recorder.py",
        '("B", (LOG_LEVELS.get(status, 19),)),',
    ): "the default is never taken: status is a value of STATUS_NAMES (or fmi2OK), each a key "
    "of LOG_LEVELS",
    ("master/recorder.py", "QUEUE_BATCHES = 1"): "the queue's bound only decides when the "
    "stepping waits for the writer: the same records in the same order",
    (
        "master/recorder.py",
        "regular = all(len(rows) > n_rows for rows in kept.values())",
    ): "every batch then takes _any_records, which writes the same records in the same order "
    "as _regular_records (its faster path when every unit has every row)",
    (
        "master/recorder.py",
        "flat, parts, done = memoryview(block.reshape(~1)), [], 0",
    ): "numpy takes any negative size as the one unknown: reshape(-2) is reshape(-1)",
    ("master/recorder.py", "chunk_size=1 >> 20,"): "chunks of one message (a chunk size of 0) "
    "instead of 1 MiB: the same records and messages, in more chunks",
    (
        "master/recorder.py",
        "fcntl.flock(fd, fcntl.LOCK_EX + fcntl.LOCK_NB)",
    ): "LOCK_EX and LOCK_NB are distinct bits (2, 4): | and + give the same flags",
    (
        "master/recorder.py",
        "keys.append(2 * (rows * n_units + position) // 1)",
    ): "a unit's message gets its hook messages' key 2 k instead of 2 k + 1: the stable sort "
    "keeps the hook's first, as they come first in the concatenated keys",
    (
        "master/recorder.py",
        "keys.append(2 * (rows * n_units + position) ** 1)",
    ): "x ** 1 is x: as // 1, a unit's message gets its hook messages' key 2 k, and the "
    "stable sort keeps the hook's first",
}


def _run(cmd: list[str], copy: Path, timeout: float | None = None, **kw):
    return subprocess.run(
        cmd, cwd=copy, env=_env(copy), text=True, capture_output=True, timeout=timeout, **kw
    )


def _config(module: str, tests: tuple[str, ...], timeout_s: float) -> str:
    command = f"{sys.executable} -m pytest -x -q --tb=no -p no:cacheprovider " + " ".join(tests)
    return (
        "[cosmic-ray]\n"
        f'module-path = "{module}"\n'
        f"timeout = {timeout_s}\n"
        "excluded-modules = []\n"
        f'test-command = "{command}"\n'
        "[cosmic-ray.distributor]\n"
        'name = "local"\n'
    )


def equivalent(module: str, operator: str, diff: str) -> str | None:
    """Why a surviving mutant cannot be told from the original, or None: listed in EQUIVALENT,
    or an operator swapped for the ``|`` of a type annotation (``str | Path`` of a signature,
    ``self.x: int | None = ...``): every module has ``from __future__ import annotations``, so
    they are never evaluated."""
    new, old = _changed_line(diff, "+"), _changed_line(diff, "-")
    if (module, new) in EQUIVALENT:
        return EQUIVALENT[(module, new)]
    if operator.startswith("core/ReplaceBinaryOperator_BitOr_") and _bit_ors_all_annotations(old):
        return "an annotation's | (annotations are not evaluated)"
    return None


def _bit_ors_all_annotations(line: str) -> bool:
    """Whether a line of code has a ``|`` and every one is inside a type annotation. The line
    is read alone (an annotated assignment), as a signature's parameters, as a ``def`` line or
    as the end of a signature (``) -> A | B:``)."""
    for text in (
        line,
        f"def f({line.rstrip(',')}): pass",
        f"{line}\n    pass",
        f"def f(\n{line}\n    pass",
    ):
        try:
            tree = ast.parse(text)
        except SyntaxError:
            continue
        annotations = []
        for node in ast.walk(tree):
            if isinstance(node, (ast.arg, ast.AnnAssign)) and node.annotation is not None:
                annotations.append(node.annotation)
            elif isinstance(node, ast.FunctionDef) and node.returns is not None:
                annotations.append(node.returns)
        inside = {id(n) for a in annotations for n in ast.walk(a) if _is_bit_or(n)}
        every = {id(n) for n in ast.walk(tree) if _is_bit_or(n)}
        return bool(every) and every == inside
    return False


def _is_bit_or(node) -> bool:
    return isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitOr)


def _changed_line(diff: str, sign: str) -> str:
    """The first line the diff adds (``+``) or removes (``-``), stripped."""
    lines = [
        line[1:].strip()
        for line in (diff or "").splitlines()
        if line.startswith(sign) and not line.startswith(sign * 3)
    ]
    return lines[0] if lines else ""


def _key(item) -> tuple:
    spec = item.mutations[0]
    return str(spec.module_path), spec.operator_name, spec.occurrence


def _run_keys(session: Path) -> set[tuple]:
    """The mutants a kept session ran (not skipped)."""
    from cosmic_ray.work_item import WorkerOutcome

    _, done = _results(session)
    return {_key(i) for i, r in done if r.worker_outcome != WorkerOutcome.SKIPPED}


def _skip_all_but(session: Path, keep: int | None, seed: int, same_as: Path | None) -> int:
    """Mark as skipped all mutants but ``keep`` drawn at random (seeded, in a fixed order)
    or, with ``same_as``, all but those that kept session ran; returns how many skipped."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkResult, WorkerOutcome

    wanted = _run_keys(same_as) if same_as else None
    with use_db(str(session), WorkDB.Mode.open) as db:
        items = sorted(db.pending_work_items, key=_key)
        if wanted is not None:
            skipped = [i.job_id for i in items if _key(i) not in wanted]
        else:
            random.Random(seed).shuffle(items)
            skipped = [i.job_id for i in items[keep:]]
        if skipped:
            db.set_multiple_results(skipped, WorkResult(worker_outcome=WorkerOutcome.SKIPPED))
    return len(skipped)


def _results(session: Path):
    from cosmic_ray.work_db import WorkDB, use_db

    with use_db(str(session), WorkDB.Mode.open) as db:
        return db.num_work_items, list(db.completed_work_items)


def report(module: str, session: Path) -> tuple[dict, list]:
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome

    generated, done = _results(session)
    counts = dict.fromkeys(
        ("generated", "run", "killed", "survived", "equivalent", "timed out", "not run"), 0
    )
    counts["generated"] = generated
    survivors = []
    for item, result in done:
        if result.worker_outcome == WorkerOutcome.SKIPPED:
            continue
        counts["run"] += 1
        if result.test_outcome == TestOutcome.SURVIVED:
            operator = item.mutations[0].operator_name
            reason = equivalent(str(item.mutations[0].module_path), operator, result.diff)
            if reason:
                counts["equivalent"] += 1
            else:
                counts["survived"] += 1
            survivors.append((item, result, reason))
        else:
            counts["killed"] += 1
            if result.output == "timeout":
                counts["timed out"] += 1
    counts["not run"] = generated - counts["run"]
    return counts, survivors


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("module", nargs="?", help="a module (or package folder) of TESTS")
    parser.add_argument("--list", action="store_true", help="the modules and their tests")
    parser.add_argument("--sample", type=int, help="run only this many mutants, drawn at random")
    parser.add_argument("--seed", type=int, default=31, help="of the sample (default 31)")
    parser.add_argument("--timeout", type=float, default=60.0, help="s per mutant's tests")
    parser.add_argument("--budget", type=float, default=1800.0, help="s for all the mutants")
    parser.add_argument("--keep", type=Path, help="copy the session database here")
    parser.add_argument("--report", type=Path, help="print a kept session of MODULE, run nothing")
    parser.add_argument("--same-as", type=Path, help="run the mutants a kept session ran")
    args = parser.parse_args(argv)
    if args.list:
        for module, tests in TESTS.items():
            print(f"{module:28s} {' '.join(tests)}")
        missing = [
            path
            for module, tests in TESTS.items()
            for path in (module, *(t.split("::")[0] for t in tests))
            if not (ROOT / path).exists()
        ]
        if missing:
            print(f"no such file: {', '.join(missing)}", file=sys.stderr)
        return 2 if missing else 0
    if args.module not in TESTS:
        parser.error(f"module {args.module!r}: expected one of {', '.join(TESTS)} (see --list)")
    if args.report:
        if not args.report.is_file():
            parser.error(f"--report {args.report}: no such file")
        return _print(args.module, args.report)
    tests = TESTS[args.module]
    try:
        import cosmic_ray  # noqa: F401
    except ImportError:
        parser.error("cosmic-ray is not installed: pip install cosmic-ray")

    with tempfile.TemporaryDirectory(prefix="cosim_mutate_") as tmp:
        copy = Path(tmp) / "repo"
        copy_repository(ROOT, copy)
        started = time.monotonic()
        base = _run([sys.executable, "-m", "pytest", "-x", "-q", "--tb=short", *tests], copy)
        print(
            f"baseline: {' '.join(tests)}: exit {base.returncode} "
            f"({time.monotonic() - started:.0f} s)",
            flush=True,
        )
        if base.returncode != 0:
            print(base.stdout[-3000:])
            return 1
        config, session = Path(tmp) / "cr.toml", Path(tmp) / "session.sqlite"
        config.write_text(_config(args.module, tests, args.timeout))
        init = _run(
            [sys.executable, "-m", "cosmic_ray.cli", "init", str(config), str(session)], copy
        )
        if init.returncode != 0:
            print(init.stdout, init.stderr)
            return 1
        if args.sample is not None or args.same_as:
            _skip_all_but(session, args.sample, args.seed, args.same_as)
        _execute(config, session, copy, args.budget)
        if args.keep:
            shutil.copy(session, args.keep)
        return _print(args.module, session)


def _execute(config: Path, session: Path, copy: Path, budget_s: float) -> None:
    """cosmic-ray's exec in its own process group, ended with its tests at the budget."""
    cmd = [sys.executable, "-m", "cosmic_ray.cli", "exec", str(config), str(session)]
    proc = subprocess.Popen(
        cmd, cwd=copy, env=_env(copy), stdout=subprocess.DEVNULL, start_new_session=True
    )
    try:
        proc.wait(timeout=budget_s)
    except subprocess.TimeoutExpired:
        _end(proc)
        print(f"budget of {budget_s:.0f} s spent: the rest not run", flush=True)
    except KeyboardInterrupt:  # its own session did not see the Ctrl-C: end it before the
        _end(proc)  # copy it works in is removed
        raise


def _end(proc: subprocess.Popen) -> None:
    """cosmic-ray's process group ended (SIGTERM), and waited for."""
    os.killpg(proc.pid, signal.SIGTERM)
    proc.wait()


def _print(module: str, session: Path) -> int:
    counts, survivors = report(module, session)
    for item, result, reason in survivors:
        spec = item.mutations[0]
        print(
            f"\n{'EQUIVALENT' if reason else 'SURVIVED'} {spec.module_path}:"
            f"{spec.start_pos[0]} {spec.operator_name} #{spec.occurrence}"
            + (f" - {reason}" if reason else "")
        )
        print(
            "\n".join(
                line
                for line in (result.diff or "").splitlines()
                if line[:1] in "+-" and line[:3] not in ("+++", "---")
            )
        )
    print(f"\n{module}: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
    share = counts["survived"] / counts["run"] if counts["run"] else 0.0
    print(f"surviving, not equivalent: {100 * share:.1f} % of the mutants run")
    return 0 if share <= 0.10 else 1


if __name__ == "__main__":
    run_main(main)
