"""SSP archives under bad input (master/ssp_import.py, master/ssp_archive.py): each damage ends
as a one-line error naming the archive, the entry (.ssd/.ssv), the line and the element or
attribute, exit 2 from ``validate`` and ``run`` before any work, no traceback, and no
temporary folder or recording left behind. A SIGTERM during ``cosim run X.ssp`` ends the run
as Ctrl-C does and leaves no temporary folder."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import time
import zipfile
import zlib
from pathlib import Path
from unittest import mock

import pytest
from lxml import etree

from cosim.app.cli import main
from cosim.app.locations import SCENARIO_DIR
from master.scenario import load_scenario
from master.ssp import export_ssp, translate
from master.ssp_archive import MAX_ENTRY_BYTES, TEMP_PREFIX, temporary_folders
from master.system import require_system

ROOT = Path(__file__).resolve().parents[1]
SSD = "SystemStructure.ssd"


@pytest.fixture(scope="module")
def archive(fmu_dir, tmp_path_factory) -> Path:
    """paper_id's archive (4 units, 1 ms steps), with armature, a Boolean, in mechanics.ssv."""
    scenario = load_scenario(SCENARIO_DIR / "paper_id.yaml", ["mechanics.armature=true"])
    system = require_system(scenario, [fmu_dir])
    return export_ssp(system, tmp_path_factory.mktemp("ssp") / "id.ssp")


@pytest.fixture
def work(tmp_path, monkeypatch, fmu_dir):
    """A working folder whose ./fmus holds the project's FMUs (so that a source outside the
    archive would be found there) and a private temporary folder to check."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "fmus").symlink_to(fmu_dir)
    monkeypatch.setattr("cosim.app.locations.build_stale_fmus", lambda *a: [])
    temp = tmp_path / "tmp"
    temp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(temp))
    return tmp_path


def _rewrite(archive: Path, out: Path, name: str, edit, extra=None) -> Path:
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.namelist():
            data = src.read(item)
            dst.writestr(item, edit(data) if item == name else data)
        if extra is not None:
            extra(dst)
    return out


def _replace(old: bytes, new: bytes):
    def edit(data: bytes) -> bytes:
        assert old in data, old
        return data.replace(old, new, 1)

    return edit


def _refused(work: Path, damaged: Path, where: str, what: str, capsys) -> None:
    """validate and run both: exit 2, one line (validate adds its count) naming the archive
    and ``where`` and saying ``what``, no traceback, nothing left."""
    out = work / "run.mcap"
    for argv in (["validate", str(damaged)], ["run", str(damaged), "-o", str(out)]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        lines = err.splitlines()
        assert lines[0].startswith(f"{damaged}:{where}"), lines[0]
        assert what in lines[0], lines[0]
        assert len(lines) == (2 if argv[0] == "validate" else 1), err
        assert "Traceback" not in err and "scenario.yaml" not in err
        assert not out.exists() and not out.with_name("run.mcap.part").exists()
        assert os.listdir(tempfile.tempdir) == []


def test_bad_json_in_the_annotation(archive, work, capsys):
    damaged = _rewrite(archive, work / "json.ssp", SSD, _replace(b'step="0.001"', b'step="0.0{01"'))
    _refused(
        work, damaged, f"{SSD}:", "cosim:Unit 'controller' @step: expected a JSON value", capsys
    )


def test_a_stop_time_that_is_no_number(archive, work, capsys):
    damaged = _rewrite(
        archive, work / "stop.ssp", SSD, _replace(b'stopTime="2.0"', b'stopTime="abc"')
    )
    _refused(
        work,
        damaged,
        f"{SSD}:",
        "DefaultExperiment @stopTime: expected a number (xs:double), got 'abc'",
        capsys,
    )


class _ZeroBlocks:
    """A deflate compressor for chunks of zeros: each chunk as one block compressed once
    (after a full flush each block is independent, so the stream is the same)."""

    def __init__(self, chunk: bytes):
        compressor = zlib.compressobj(9, zlib.DEFLATED, -15)
        self.block = compressor.compress(chunk) + compressor.flush(zlib.Z_FULL_FLUSH)
        self.end = compressor.flush()

    def compress(self, data: bytes) -> bytes:
        return self.block

    def flush(self) -> bytes:
        return self.end


def test_an_entry_of_2_gib_of_zeros_is_refused_before_anything_is_unpacked(archive, work, capsys):
    """A real 2 GiB entry (deflated to 2 MB; written in 0.6 s with its true CRC): today's
    reader would unpack it into the temporary folder and say ok."""
    chunk = bytes(2**24)

    def zeros(dst: zipfile.ZipFile) -> None:
        info = zipfile.ZipInfo("padding/zeros.bin")
        info.compress_type = zipfile.ZIP_DEFLATED
        with (
            mock.patch("zipfile._get_compressor", lambda *a: _ZeroBlocks(chunk)),
            dst.open(info, "w", force_zip64=True) as f,
        ):
            for _ in range(128):
                f.write(chunk)

    damaged = _rewrite(archive, work / "zeros.ssp", "", lambda d: d, zeros)
    with zipfile.ZipFile(damaged) as zf:
        entry = zf.getinfo("padding/zeros.bin")
        assert entry.file_size == 2**31 > MAX_ENTRY_BYTES
        assert entry.compress_size < 3 * 2**20  # the entry itself (the FMUs add 1.6 MB)
    _refused(
        work,
        damaged,
        "padding/zeros.bin:",
        f"unpacks to 2147483648 bytes, more than the {MAX_ENTRY_BYTES}",
        capsys,
    )


@pytest.mark.parametrize(
    "source, why",
    [
        ("{fmus}/drives.fmu", "expected a relative path inside the archive"),
        ("../../elsewhere/drives.fmu", "'../../elsewhere/drives.fmu' leads outside the archive"),
        ("drives.fmu", "no file 'drives.fmu' in the archive"),
        ("file:///tmp/drives.fmu", "expected a path inside the archive, got the URI"),
    ],
    ids=["absolute", "up", "bare", "uri"],
)
def test_a_component_source_outside_the_archive(archive, work, capsys, source, why):
    """The bare name and the absolute path name FMUs that exist (./fmus/drives.fmu): the
    reader used to run them."""
    source = source.format(fmus=work / "fmus")
    (work / "elsewhere").mkdir()
    (work / "elsewhere" / "drives.fmu").symlink_to(work / "fmus" / "drives.fmu")
    damaged = _rewrite(
        archive,
        work / "source.ssp",
        SSD,
        _replace(b'source="resources/drives.fmu"', f'source="{source}"'.encode()),
    )
    _refused(work, damaged, f"{SSD}:", f"Component 'drives' @source: {why}", capsys)


def test_a_boolean_that_is_not_one(archive, work, capsys):
    damaged = _rewrite(
        archive,
        work / "maybe.ssp",
        "resources/mechanics.ssv",
        _replace(b'<ssv:Boolean value="true"', b'<ssv:Boolean value="maybe"'),
    )
    _refused(
        work,
        damaged,
        "resources/mechanics.ssv:",
        "Parameter 'armature' ssv:Boolean "
        "@value: expected true, false, 1 or 0 (xs:boolean), got 'maybe'",
        capsys,
    )


def _line_of(archive: Path, name: str, text: bytes) -> int:
    with zipfile.ZipFile(archive) as zf:
        data = zf.read(name)
    return data[: data.index(text)].count(b"\n") + 1


def test_the_scenario_checks_name_the_archive_entry_and_element(archive, work, capsys):
    """Problems the translated scenario's checks find (the schema, the FMUs) are said at the
    archive's element and its line, not at the temporary scenario.yaml."""
    damaged = _rewrite(
        archive, work / "step.ssp", SSD, _replace(b'step="0.001"', b'step="&quot;fast&quot;"')
    )
    line = _line_of(damaged, SSD, b'step="&quot;fast&quot;"')
    _refused(work, damaged, f"{SSD}:{line}: cosim:Unit 'controller' @step:", "got 'fast'", capsys)
    damaged = _rewrite(
        archive,
        work / "conn.ssp",
        SSD,
        _replace(b'endConnector="q_meas[1]"', b'endConnector="q_nothing"'),
    )
    line = _line_of(damaged, SSD, b'endConnector="q_nothing"')
    _refused(
        work,
        damaged,
        f"{SSD}:{line}: Connection mechanics.q[1] -> controller.q_nothing:",
        "no variable 'q_nothing' in controller",
        capsys,
    )
    damaged = _rewrite(
        archive,
        work / "value.ssp",
        "resources/mechanics.ssv",
        _replace(b'<ssv:Boolean value="true"', b'<ssv:Real value="2.5"'),
    )
    line = _line_of(damaged, "resources/mechanics.ssv", b'name="armature"')
    _refused(
        work,
        damaged,
        f"resources/mechanics.ssv:{line}: Parameter 'armature':",
        "expected a Boolean value, got 2.5",
        capsys,
    )


def test_only_the_referenced_fmus_are_unpacked(archive, work):
    """Not the parameter sets (read from the archive) nor an entry nobody references."""
    padded = _rewrite(
        archive,
        work / "padded.ssp",
        "",
        lambda d: d,
        lambda dst: dst.writestr("notes/readme.txt", "x" * 1000),
    )
    with temporary_folders():
        translation = translate(padded)
        folder = translation.path.parent
        found = sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file())
        assert found == [
            "resources/controller.fmu",
            "resources/drives.fmu",
            "resources/drivetrain.fmu",
            "resources/mechanics.fmu",
            "scenario.yaml",
        ]
    assert not folder.exists()


def test_sigterm_during_a_run_of_an_archive_leaves_no_temporary_folder(archive, tmp_path):
    """SIGTERM once the run has begun (its .part recording has its header: the units are
    loaded): the run ends as after Ctrl-C - exit 1, a finished recording with status
    failed - and removes the unpacked
    archive (its own temporary folder, which the test watches, ends empty)."""
    from master.mcap_info import read_summary

    temp = tmp_path / "tmp"
    temp.mkdir()
    out = tmp_path / "run.mcap"
    env = dict(os.environ, TMPDIR=str(temp), PYTHONPATH=str(ROOT))
    cosim = Path(sys.executable).with_name("cosim")
    proc = subprocess.Popen(
        [str(cosim), "run", str(archive), "--stop-time", "60", "-o", str(out)],
        cwd=tmp_path,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    partial = out.with_name("run.mcap.part")
    while not (partial.exists() and partial.stat().st_size) and proc.poll() is None:
        assert time.monotonic() < deadline, "the run did not start"
        time.sleep(0.02)
    assert any(p.name.startswith(TEMP_PREFIX) for p in temp.iterdir())
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1, err
    assert re.search(
        r"the simulation failed: interrupted by SIGTERM (at t = |during "
        r"initialization)",
        err,
    ), err
    assert "Traceback" not in err
    assert os.listdir(temp) == []
    assert out.exists(), err
    assert read_summary(out)[1]["run"]["status"] == "failed"


def test_a_unit_interrupted_while_it_loads_leaves_no_folder(fmu_dir, work, monkeypatch):
    """Ctrl-C (or SIGTERM as Ctrl-C) while an FMU is unpacked and loaded: the unit never
    reaches the run, which frees only the units it got; its folder goes with the error."""
    from master.fmu import FmuDescription, FmuUnit

    def interrupted(**kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("master.fmi2.FMU2Slave", interrupted)
    with pytest.raises(KeyboardInterrupt):
        FmuUnit(FmuDescription(fmu_dir / "drives.fmu"), "drives")
    assert os.listdir(tempfile.tempdir) == []


def test_parameter_bindings_inline_or_of_the_standard_type(archive, work, capsys):
    """Inline ssd:ParameterValues are read like the .ssv file they replace; a binding of
    another type than application/x-ssp-parameter-set is refused at its place."""
    from ruamel.yaml import YAML

    with zipfile.ZipFile(archive) as zf:
        ssv = zf.read("resources/mechanics.ssv").split(b"?>", 1)[1]
    binding = (
        b'<ssd:ParameterBinding type="application/x-ssp-parameter-set" '
        b'source="resources/mechanics.ssv" />'
    )
    inline = _rewrite(
        archive,
        work / "inline.ssp",
        SSD,
        _replace(
            binding,
            b"<ssd:ParameterBinding><ssd:ParameterValues>"
            + ssv
            + b"</ssd:ParameterValues></ssd:ParameterBinding>",
        ),
    )
    with temporary_folders():
        as_file = YAML().load(translate(archive).path.read_text())["units"]["mechanics"]
        as_inline = YAML().load(translate(inline).path.read_text())["units"]["mechanics"]
    assert as_inline["parameters"] == as_file["parameters"]
    assert as_inline["parameters"]["armature"] is True
    assert as_inline["inputs"] == as_file["inputs"] == {f"f_ext[{k}]": 0.0 for k in range(1, 7)}
    other = _rewrite(
        archive,
        work / "other.ssp",
        SSD,
        _replace(binding, binding.replace(b"application/x-ssp-parameter-set", b"text/csv")),
    )
    _refused(
        work,
        other,
        f"{SSD}:",
        "Component 'mechanics' ParameterBinding @type: expected "
        "application/x-ssp-parameter-set, got 'text/csv'",
        capsys,
    )


def _bindings(archive: Path, out: Path, bindings: bytes) -> Path:
    """The archive with mechanics' ParameterBinding replaced by ``bindings``."""
    binding = (
        b'<ssd:ParameterBinding type="application/x-ssp-parameter-set" '
        b'source="resources/mechanics.ssv" />'
    )
    return _rewrite(archive, out, SSD, _replace(binding, bindings))


def test_parameter_bindings_written_as_the_standard_allows(archive, work):
    """SSP 1.0 (SystemStructureDescription.xsd, ParameterBinding): of several bindings the
    later one takes priority for a parameter in both; ``prefix`` is prepended to every name of
    its parameter set; the type attribute may be left out (its default is
    application/x-ssp-parameter-set); source is a relative URI (xs:anyURI) resolved against
    the SSD, ``./resources/...`` included; values in any lexical form of their XML Schema type
    (xs:double ``2.5E1``, ``+.5``; xs:boolean ``0``; surrounding blanks collapsed)."""
    from ruamel.yaml import YAML

    later = (
        b"<ssd:ParameterBinding prefix='f_'><ssd:ParameterValues>"
        b"<ssv:ParameterSet xmlns:ssv='http://ssp-standard.org/SSP1/SystemStructureParameterValues' version='1.0' name='more'><ssv:Parameters>"
        b"<ssv:Parameter name='ext[1]'><ssv:Real value=' 2.5E1 '/></ssv:Parameter>"
        b"<ssv:Parameter name='ext[2]'><ssv:Real value='+.5'/></ssv:Parameter>"
        b"</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>"
        b"<ssd:ParameterBinding><ssd:ParameterValues>"
        b"<ssv:ParameterSet xmlns:ssv='http://ssp-standard.org/SSP1/SystemStructureParameterValues' version='1.0' name='last'><ssv:Parameters>"
        b"<ssv:Parameter name='armature'><ssv:Boolean value='0'/></ssv:Parameter>"
        b"</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>"
    )
    three = _bindings(
        archive,
        work / "three.ssp",
        b'<ssd:ParameterBinding source="./resources/mechanics.ssv" />' + later,
    )
    with zipfile.ZipFile(three) as zf:
        ssd = etree.fromstring(zf.read(SSD))
    schema = etree.XMLSchema(
        etree.parse(str(ROOT / "tests/ssp1_schema/SystemStructureDescription.xsd"))
    )
    assert schema.validate(ssd), schema.error_log  # the standard's schema takes it
    with temporary_folders():
        first = YAML().load(translate(archive).path.read_text())["units"]["mechanics"]
        mine = YAML().load(translate(three).path.read_text())["units"]["mechanics"]
    assert first["parameters"]["armature"] is True
    assert mine["parameters"] == {**first["parameters"], "armature": False}
    assert mine["inputs"] == {**first["inputs"], "f_ext[1]": 25.0, "f_ext[2]": 0.5}


def test_the_archives_connections_are_all_it_has(archive, work):
    """SSP 1.0: the SSD's Connections are the system's signal flow; none is inferred (the
    scenario's auto_connect does not apply to an archive). A Connection taken out leaves its
    input unconnected at its start value, though an output of the same name is there."""
    from master.ssp_archive import temporary_folders
    from master.system import Link, build_system

    with zipfile.ZipFile(archive) as zf:
        ssd = etree.fromstring(zf.read(SSD))
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    connections = ssd.findall(".//ssd:Connections/ssd:Connection", ns)
    ends = ("startElement", "startConnector", "endElement", "endConnector")
    removed = next(c for c in connections if c.get("startConnector") == c.get("endConnector"))
    removed.getparent().remove(removed)
    text = etree.tostring(ssd, xml_declaration=True, encoding="UTF-8")
    damaged = _rewrite(archive, work / "fewer.ssp", SSD, lambda data: text)
    with temporary_folders():
        system, problems = build_system(load_scenario(damaged), [])
    assert problems == []
    kept = [Link(*(c.get(k) for k in ends)) for c in connections if c is not removed]
    assert system.links == kept
    input_name = removed.get("endConnector")
    assert any(f"input {input_name} is not connected" in note.message for note in system.notes)


# the SSP 1.0 standard's namespace URIs of .ssd and .ssv files
SSD_NAMESPACE = b"http://ssp-standard.org/SSP1/SystemStructureDescription"
SSV_NAMESPACE = b"http://ssp-standard.org/SSP1/SystemStructureParameterValues"


def test_a_system_structure_in_another_namespace_is_refused(archive, work, capsys):
    """The .ssd's elements in an SSP2 namespace (version still 1.0): not SSP 1.0."""
    other = SSD_NAMESPACE.replace(b"SSP1", b"SSP2")
    damaged = _rewrite(archive, work / "ns.ssp", SSD, _replace(SSD_NAMESPACE, other))
    _refused(work, damaged, f"{SSD}:", "expected an SSP 1.0 SystemStructureDescription", capsys)


def test_a_parameter_set_in_another_namespace_is_refused(archive, work, capsys):
    """controller.ssv's elements in an SSP2 namespace (it sorts after SSP1's): refused."""
    entry = "resources/controller.ssv"
    other = SSV_NAMESPACE.replace(b"SSP1", b"SSP2")
    damaged = _rewrite(archive, work / "ssv_ns.ssp", entry, _replace(SSV_NAMESPACE, other))
    _refused(work, damaged, f"{entry}:", "expected an ssv:ParameterSet", capsys)
