"""``cosim export``: one table per unit, time in seconds, the FMUs' output names as columns, and
values equal to the MCAP's messages (decoded here from the raw CDR bytes, not through the
master's reader)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from cosim.app.export import export_mcap
from master.fmu import FmuDescription
from master.run import run_scenario
from cosim.app.locations import SCENARIO_DIR

ROOT = Path(__file__).resolve().parents[1]
STEP, STOP, DECIMATION = 1e-3, 0.02, 2


@pytest.fixture(scope="module")
def run(tmp_path_factory, fmu_dir):
    """A short Figure 16 run (ideal drives), the mechanics recorded at every 2nd step."""
    text = (SCENARIO_DIR / "paper_ctc_twin.yaml").read_text()
    text = text.replace("fmu: drives.fmu", "fmu: ideal_drives.fmu").replace(
        "    parameters: {fidelity: averaged}\n", ""
    )
    folder = tmp_path_factory.mktemp("run")
    scenario = folder / "twin.yaml"
    scenario.write_text(text)
    mcap = folder / "run.mcap"
    run_scenario(
        scenario,
        mcap,
        [f"mechanics.decimation={DECIMATION}"],
        stop_time=STOP,
        fmu_search=[fmu_dir],
        progress=False,
    )
    return mcap


def _raw_channels(mcap: Path) -> dict[str, tuple[list[str], np.ndarray, np.ndarray]]:
    """topic -> (FMI names in message order, log times [ns], values (N, k)) from the CDR bytes."""
    from mcap.reader import make_reader

    out = {}
    with mcap.open("rb") as handle:
        reader = make_reader(handle)
        for channel in reader.get_summary().channels.values():
            if "fields" not in channel.metadata:
                continue
            names = [
                n for members in json.loads(channel.metadata["fields"]).values() for n in members
            ]
            times, rows = [], []
            for _, _, message in reader.iter_messages(topics=[channel.topic]):
                assert message.data[:4] == b"\x00\x01\x00\x00"  # CDR little endian
                times.append(message.log_time)
                rows.append(np.frombuffer(message.data[4:], "<f8"))
            out[channel.topic.lstrip("/")] = (names, np.array(times), np.array(rows))
    return out


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    return rows[0], np.array([[float(x) for x in row] for row in rows[1:]])


def test_csv_has_one_table_per_unit_with_time_in_seconds_and_fmi_names(run, fmu_dir, tmp_path):
    written = export_mcap(run, "csv", out_dir=tmp_path)
    raw = _raw_channels(run)
    assert sorted(p.name for p in written) == sorted(f"{u}.csv" for u in raw)
    assert sorted(raw) == ["controller", "drives", "drivetrain", "mechanics"]
    fmu_of = {"drives": "ideal_drives"}
    for unit, (names, log_ns, values) in raw.items():
        columns, table = _read_csv(tmp_path / f"{unit}.csv")
        outputs = [
            v.name
            for v in FmuDescription(fmu_dir / f"{fmu_of.get(unit, unit)}.fmu").variables.values()
            if v.causality == "output" and v.type == "Real"
        ]
        assert columns[0] == "time" and sorted(columns[1:]) == sorted(outputs)
        # time in seconds: the recorded steps, every DECIMATION-th for the mechanics
        every = DECIMATION if unit == "mechanics" else 1
        expected_t = np.arange(round(STOP / (STEP * every)) + 1) * STEP * every
        assert np.allclose(table[:, 0], expected_t, rtol=0, atol=1e-12)
        assert np.array_equal(table[:, 0], log_ns / 1e9)
        order = [names.index(c) for c in columns[1:]]
        assert np.array_equal(table[:, 1:], values[:, order])  # every bit


def test_parquet_equals_csv_and_signal_patterns_select_columns(run, tmp_path):
    import pyarrow.parquet as pq

    export_mcap(run, "csv", out_dir=tmp_path / "csv")
    export_mcap(run, "parquet", out_dir=tmp_path / "pq")
    for path in (tmp_path / "csv").iterdir():
        columns, table = _read_csv(path)
        parquet = pq.read_table(tmp_path / "pq" / f"{path.stem}.parquet")
        assert parquet.column_names == columns
        assert np.array_equal(np.column_stack([parquet[c].to_numpy() for c in columns]), table)
    picked = export_mcap(run, "csv", signals="q, drives.i_q*", out_dir=tmp_path / "some")
    assert sorted(p.name for p in picked) == ["drives.csv", "mechanics.csv"]
    assert _read_csv(tmp_path / "some" / "mechanics.csv")[0] == ["time"] + [
        f"q[{j}]" for j in range(1, 7)
    ]
    assert _read_csv(tmp_path / "some" / "drives.csv")[0] == ["time"] + [
        f"i_q[{j}]" for j in range(1, 7)
    ]
    literal = export_mcap(run, "csv", signals="mechanics.q[3]", out_dir=tmp_path / "one")
    assert _read_csv(literal[0])[0] == ["time", "q[3]"]


def test_cli_export_exit_codes(run, tmp_path, capsys):
    from cosim.app.cli import EXIT_OK, EXIT_USAGE, main

    out = tmp_path / "cli"
    assert (
        main(["export", str(run), "--format", "csv", "--signals", "err", "-o", str(out)]) == EXIT_OK
    )
    assert [p.name for p in out.iterdir()] == ["controller.csv"]
    assert main(["export", str(run), "--signals", "no_such_signal", "-o", str(out)]) == EXIT_USAGE
    assert "no recorded signal matches" in capsys.readouterr().err
    not_mcap = tmp_path / "x.mcap"
    not_mcap.write_bytes(b"not an mcap")
    assert main(["export", str(not_mcap), "-o", str(out)]) == EXIT_USAGE
