"""The zip reader of SSP archives (master/ssp_archive.py) against what the zip format and the
documented limits say, and its temporary folders in a program that uses it directly (not
through the ``cosim`` command, which handles SIGTERM itself)."""

from __future__ import annotations

import io
import signal
import struct
import subprocess
import sys
import threading
import tracemalloc
import zipfile
from pathlib import Path

import pytest

from master.ssp_archive import Archive, member_name, new_folder, temporary_folders
from master.ssp_names import SspError

ROOT = Path(__file__).resolve().parents[1]


class _Unseekable(io.RawIOBase):
    """A write-only stream without seek or tell: zipfile then writes each entry's sizes
    and CRC after its data (general purpose bit 3, a data descriptor)."""

    def __init__(self, sink: io.BytesIO):
        self.sink = sink

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:
        return self.sink.write(data)


def _zip(path: Path, entries: dict[str, bytes], unseekable: bool = False) -> Path:
    sink = io.BytesIO()
    with zipfile.ZipFile(_Unseekable(sink) if unseekable else sink, "w") as zf:
        for name, data in entries.items():
            zf.writestr(name, data)
    path.write_bytes(sink.getvalue())
    return path


def test_an_entry_with_a_data_descriptor_is_read(tmp_path):
    """APPNOTE.TXT 4.4.4: bit 3 of the general purpose flags says the sizes and CRC follow the
    data; only bit 0 says the entry is encrypted. Such an entry reads and unpacks in full."""
    data = b"<a/>" + bytes(range(256)) * 4
    path = _zip(tmp_path / "dd.ssp", {"x/doc.bin": data}, unseekable=True)
    with zipfile.ZipFile(path) as zf:
        assert zf.getinfo("x/doc.bin").flag_bits & 0x8  # the stream made it one
    archive = Archive(path)
    try:
        assert archive.read("x/doc.bin") == data
        assert archive.extract("x/doc.bin", tmp_path / "out").read_bytes() == data
    finally:
        archive.close()


def test_an_encrypted_entry_is_refused_as_encrypted(tmp_path):
    """Bit 0 of the general purpose flags (APPNOTE.TXT 4.4.4: offset 6 of the local header, 8
    of the central one): encrypted."""
    data = bytearray(_zip(tmp_path / "enc.ssp", {"doc.ssd": b"<a/>"}).read_bytes())
    for signature, offset in ((b"PK\x03\x04", 6), (b"PK\x01\x02", 8)):
        data[data.index(signature) + offset] |= 0x1
    (tmp_path / "enc.ssp").write_bytes(bytes(data))
    archive = Archive(tmp_path / "enc.ssp")
    try:
        with pytest.raises(ValueError, match="encrypted"):
            archive.read("doc.ssd")
    finally:
        archive.close()


def test_sigterm_inside_temporary_folders_acts_as_ctrl_c_in_a_program_of_its_own(tmp_path):
    """A program (not ``cosim``) that reads archives inside temporary_folders(): SIGTERM
    raises KeyboardInterrupt there, as Ctrl-C would, and the folders made go with it."""
    program = (
        "import os, signal, sys, time\n"
        "from pathlib import Path\n"
        "from master.ssp_archive import new_folder, temporary_folders\n"
        "try:\n"
        "    with temporary_folders():\n"
        "        print(new_folder(Path('a.ssp')), flush=True)\n"
        "        os.kill(os.getpid(), signal.SIGTERM)\n"
        "        time.sleep(30)\n"
        "except KeyboardInterrupt:\n"
        "    sys.exit(7)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", program],
        cwd=tmp_path,
        env={"PYTHONPATH": str(ROOT), "TMPDIR": str(tmp_path), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 7, (proc.returncode, proc.stderr)
    folder = Path(proc.stdout.strip())
    assert folder.parent == tmp_path and not folder.exists()


def test_temporary_folders_in_a_thread_remove_theirs_and_leave_signals_alone(tmp_path):
    """Signal handlers can be set in the main thread only (Python's signal module): in another
    thread the block still removes its folders and leaves SIGTERM's handler as it was."""
    before = signal.getsignal(signal.SIGTERM)
    made, errors = [], []

    def work():
        try:
            with temporary_folders():
                made.append(new_folder(tmp_path / "t.ssp"))
                assert made[0].is_dir()
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    thread = threading.Thread(target=work)
    thread.start()
    thread.join(30)
    assert errors == [] and len(made) == 1
    assert not made[0].exists()
    assert signal.getsignal(signal.SIGTERM) is before


def test_sigterm_handler_is_restored_after_the_block():
    before = signal.getsignal(signal.SIGTERM)
    with temporary_folders():
        assert signal.getsignal(signal.SIGTERM) is not before
    assert signal.getsignal(signal.SIGTERM) is before


def test_a_folder_already_removed_leaves_the_block_ending_cleanly():
    """The block's clean-up removes what is left: a folder the command removed itself (or
    that vanished) is no error, and the folders after it are removed as well."""
    import shutil

    with temporary_folders():
        gone, kept = new_folder(Path("gone.ssp")), new_folder(Path("kept.ssp"))
        shutil.rmtree(gone)
    assert not gone.exists() and not kept.exists()


def test_a_zip_that_is_not_one_is_an_ssp_error(tmp_path):
    path = tmp_path / "no.ssp"
    path.write_bytes(b"PK\x03\x04 but nothing more")
    with pytest.raises(SspError, match="not a readable SSP archive"):
        Archive(path)


MIB = 2**20


def _declaring(path: Path, sizes: dict[str, int]) -> Path:
    """An archive of empty stored entries whose central directory declares each entry's
    uncompressed size as ``sizes`` says (APPNOTE.TXT 4.3.12: offset 24 of each central file
    header): the directory the limits are checked on, without the gigabytes."""
    data = bytearray(_zip(path, dict.fromkeys(sizes, b"")).read_bytes())
    at = 0
    for name, size in sizes.items():
        at = data.index(b"PK\x01\x02", at)
        length = struct.unpack_from("<H", data, at + 28)[0]
        assert data[at + 46 : at + 46 + length].decode() == name
        struct.pack_into("<I", data, at + 24, size)
        at += 46
    path.write_bytes(bytes(data))
    return path


def _opens(path: Path) -> str:
    """'' when the archive opens, else its problem's message."""
    try:
        Archive(path).close()
    except SspError as exc:
        return str(exc)
    return ""


def test_the_limits_are_those_docs_ssp_md_gives(tmp_path):
    """docs/ssp.md: at most 10,000 entries, none unpacking to more than 256 MiB, all together
    to at most 1 GiB; each limit met exactly is allowed, one more is refused."""
    one = _declaring(tmp_path / "one.ssp", {"a.bin": 256 * MIB})
    assert _opens(one) == ""
    over = _opens(_declaring(tmp_path / "over.ssp", {"a.bin": 256 * MIB + 1}))
    assert "a.bin" in over and f"unpacks to {256 * MIB + 1} bytes" in over
    gib = {f"{k}.bin": 256 * MIB for k in range(4)}
    assert _opens(_declaring(tmp_path / "gib.ssp", gib)) == ""
    more = _opens(_declaring(tmp_path / "more.ssp", {**gib, "e.bin": 1}))
    assert f"unpacks to {2**30 + 1} bytes" in more
    names = {f"{k}": b"" for k in range(10_000)}
    assert _opens(_zip(tmp_path / "many.ssp", names)) == ""
    assert "10001 entries" in _opens(_zip(tmp_path / "more.ssp", {**names, "x": b""}))


def test_a_document_of_16_mib_is_read_and_one_byte_more_refused(tmp_path):
    """docs/ssp.md: an XML document (.ssd, .ssv) at most 16 MiB."""
    exact = b"<a>" + b" " * (16 * MIB - 7) + b"</a>"
    assert len(exact) == 16 * MIB
    archive = Archive(_zip(tmp_path / "doc.ssp", {"a.ssd": exact, "b.ssd": exact + b" "}))
    try:
        assert archive.document("a.ssd").root.tag == "a"
        with pytest.raises(ValueError, match=f"{16 * MIB + 1} bytes, more than"):
            archive.read("b.ssd")
    finally:
        archive.close()


@pytest.mark.parametrize("reference", ["resources\\drives.fmu", "resources/drives.fmu\0"])
def test_a_backslash_or_a_nul_names_no_entry(reference):
    """A zip entry's name uses forward slashes only (APPNOTE.TXT 4.4.17.1), and neither a
    backslash nor a NUL may stand in a URI (RFC 3986, section 2)."""
    name, why = member_name(reference)
    assert name is None and "expected a relative path inside the archive" in why


@pytest.mark.parametrize(
    "reference",
    ["resources/drives.fmu?version=2", "//example.com/resources/drives.fmu", "//example.com"],
)
def test_a_query_or_an_authority_alone_makes_the_reference_a_uri_not_an_entry(reference):
    """RFC 3986: a query (section 3.4, after "?") is no part of the path, and a reference
    that starts with "//" is a network-path reference naming an authority (section 4.2):
    either alone makes the reference name something outside the archive."""
    name, why = member_name(reference)
    assert name is None and why == f"expected a path inside the archive, got the URI {reference!r}"


def _with_bad_crc(path: Path, data: bytes) -> Path:
    """A one-entry archive whose stored CRC-32 (APPNOTE.TXT 4.4.7: offset 14 of the local
    header, 16 of the central one) is not that of its data."""
    raw = bytearray(_zip(path, {"resources/a.bin": data}).read_bytes())
    for signature, offset in ((b"PK\x03\x04", 14), (b"PK\x01\x02", 16)):
        raw[raw.index(signature) + offset] ^= 0xFF
    path.write_bytes(bytes(raw))
    return path


def test_an_entry_whose_crc_is_wrong_is_a_clear_error_when_unpacked_or_read(tmp_path):
    """APPNOTE.TXT 4.4.7: the CRC-32 is that of the uncompressed data; an entry whose data
    does not have it is damaged, and says so as the archive's ValueError, not a zipfile one."""
    archive = Archive(_with_bad_crc(tmp_path / "crc.ssp", b"x" * 1000))
    try:
        with pytest.raises(ValueError, match="cannot be unpacked: Bad CRC-32"):
            archive.extract("resources/a.bin", tmp_path / "out")
        with pytest.raises(ValueError, match="cannot be read: Bad CRC-32"):
            archive.read("resources/a.bin")
    finally:
        archive.close()


def test_sigterm_inside_the_block_calls_the_programs_own_ctrl_c_handler():
    """Python's signal module: Ctrl-C calls the SIGINT handler; inside temporary_folders()
    SIGTERM does the same, with SIGINT, so a program's own Ctrl-C handler runs. With SIGINT
    ignored SIGTERM still ends the block (KeyboardInterrupt)."""
    calls = []
    before = signal.signal(signal.SIGINT, lambda signum, frame: calls.append(signum))
    try:
        try:
            with temporary_folders():
                signal.raise_signal(signal.SIGTERM)
        except KeyboardInterrupt:
            pytest.fail("SIGTERM raised KeyboardInterrupt instead of calling the SIGINT handler")
        assert calls == [signal.SIGINT]
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        with pytest.raises(KeyboardInterrupt):
            with temporary_folders():
                signal.raise_signal(signal.SIGTERM)
    finally:
        signal.signal(signal.SIGINT, before)


def test_an_entry_is_unpacked_in_chunks_not_held_in_memory_whole(tmp_path):
    """extract streams an entry to its file: 32 MiB of zeros (deflated to 32 KiB) unpack
    with a peak of Python memory (tracemalloc) far below the entry's size, which an archive
    may declare up to MAX_ENTRY_BYTES."""
    size = 32 << 20
    path = tmp_path / "big.ssp"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("big.bin", bytes(size))
    archive = Archive(path)
    tracemalloc.start()
    try:
        out = archive.extract("big.bin", tmp_path / "out")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
        archive.close()
    assert out.stat().st_size == size
    assert peak < size // 4, peak
