"""Reading an SSP archive so that a hostile one cannot hurt: limits on what it unpacks to, its
documents parsed without DTDs, component and parameter sources only inside it, only the entries
its SSD references unpacked, into temporary folders that are removed however the command ends.

The limits (docs/ssp.md): at most MAX_ENTRIES entries, none unpacking to more than
MAX_ENTRY_BYTES, all together to at most MAX_TOTAL_BYTES, an XML document (.ssd, .ssv) at most
MAX_DOCUMENT_BYTES. They are checked on the archive's directory before anything is read; the
zip reader stops at each entry's declared size, so an entry cannot unpack to more.
"""

from __future__ import annotations

import atexit
import contextlib
import shutil
import signal
import tempfile
import threading
import urllib.parse
import zipfile
import zlib
from pathlib import Path
from xml.etree import ElementTree as ET
from xml.parsers import expat

from master.ssp_names import SspError
from support.yamlsource import Problem

MAX_ENTRIES = 10_000
MAX_ENTRY_BYTES = 256 * 2**20
MAX_TOTAL_BYTES = 2**30
MAX_DOCUMENT_BYTES = 16 * 2**20
TEMP_PREFIX = "cosim_ssp_"
_ZIP_ERRORS = (
    zipfile.BadZipFile,
    zipfile.LargeZipFile,
    zlib.error,
    OSError,
    EOFError,
    ValueError,
    NotImplementedError,
    RuntimeError,
)  # RuntimeError: encrypted


class Document:
    """A parsed XML document of the archive: its root and the line of each element."""

    def __init__(self, name: str, root: ET.Element, lines: dict[int, int]):
        self.name, self.root, self._lines = name, root, lines

    def line(self, element: ET.Element) -> int | None:
        return self._lines.get(id(element))


class _NoDoctype(Exception):
    pass


def parse_xml(data: bytes, name: str) -> Document:
    """Parse with expat, keeping each element's line; a DTD is refused (SSP documents have
    none, and entity declarations are how XML expands into gigabytes). Raises ValueError
    with the line."""
    parser = expat.ParserCreate(namespace_separator="}")
    lines: dict[int, int] = {}
    stack: list[ET.Element] = []
    roots: list[ET.Element] = []

    def tag(raw: str) -> str:
        return "{" + raw if "}" in raw else raw

    def start(raw, attrs):
        element = ET.Element(tag(raw), {tag(k): v for k, v in attrs.items()})
        (stack[-1].append(element) if stack else roots.append(element))
        lines[id(element)] = parser.CurrentLineNumber
        stack.append(element)

    def doctype(*_):
        raise _NoDoctype

    parser.StartElementHandler = start
    parser.EndElementHandler = lambda raw: stack.pop()
    parser.StartDoctypeDeclHandler = doctype
    try:
        parser.Parse(data, True)
    except _NoDoctype:
        raise ValueError(
            f"{parser.CurrentLineNumber}: a DTD (<!DOCTYPE>) is not allowed in an SSP document"
        ) from None
    except expat.ExpatError as exc:
        raise ValueError(
            f"{exc.lineno}: not well-formed XML: {expat.ErrorString(exc.code)}"
        ) from None
    return Document(name, roots[0], lines)


def member_name(reference: str) -> tuple[str | None, str]:
    """The archive entry a relative URI reference of the SSD names (the SSD is at the root):
    (name, "") or (None, why it names none inside the archive)."""
    parts = urllib.parse.urlsplit(reference)
    if parts.scheme or parts.netloc or parts.query or parts.fragment:
        return None, f"expected a path inside the archive, got the URI {reference!r}"
    path = urllib.parse.unquote(parts.path)
    if path.startswith("/") or "\\" in path or "\0" in path:
        return None, f"expected a relative path inside the archive, got {reference!r}"
    kept: list[str] = []
    for segment in path.split("/"):
        if segment == "..":
            if not kept:
                return None, f"{reference!r} leads outside the archive"
            kept.pop()
        elif segment not in ("", "."):
            kept.append(segment)
    if not kept:
        return None, f"expected a file inside the archive, got {reference!r}"
    return "/".join(kept), ""


class Archive:
    """An SSP archive opened for reading; SspError when it is no zip file or breaks a limit."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.zip = zipfile.ZipFile(path)
            infos = self.zip.infolist()
        except _ZIP_ERRORS as exc:
            raise SspError(
                [
                    Problem(
                        str(path),
                        None,
                        "archive",
                        f"not a readable SSP archive (a zip file): {exc}",
                    )
                ]
            ) from None
        self.infos = {info.filename: info for info in infos}
        problems = self._limits(infos)
        if problems:
            self.zip.close()
            raise SspError(problems)

    def _limits(self, infos) -> list[Problem]:
        def problem(where: str, message: str) -> Problem:
            return Problem(f"{self.path}:{where}", None, "entry", message)

        if len(infos) > MAX_ENTRIES:
            return [
                problem(
                    "",
                    f"{len(infos)} entries, more than the {MAX_ENTRIES} an SSP "
                    "archive may hold (docs/ssp.md)",
                )
            ]
        large = [i for i in infos if i.file_size > MAX_ENTRY_BYTES]
        if large:
            return [
                problem(
                    i.filename,
                    f"unpacks to {i.file_size} bytes, more than the "
                    f"{MAX_ENTRY_BYTES} an entry may (docs/ssp.md)",
                )
                for i in large[:3]
            ]
        total = sum(i.file_size for i in infos)
        if total > MAX_TOTAL_BYTES:
            return [
                problem(
                    "",
                    f"unpacks to {total} bytes, more than the {MAX_TOTAL_BYTES} an "
                    "SSP archive may (docs/ssp.md)",
                )
            ]
        return []

    def close(self) -> None:
        self.zip.close()

    def _open(self, name: str):
        info = self.infos[name]
        if info.flag_bits & 0x1:
            raise ValueError("the entry is encrypted")
        return self.zip.open(info)

    def read(self, name: str, limit: int = MAX_DOCUMENT_BYTES) -> bytes:
        """An entry's bytes; ValueError (the reason) when it is missing, too large for a
        document, or damaged."""
        if name not in self.infos:
            raise ValueError("no such file in the archive")
        if self.infos[name].file_size > limit:
            raise ValueError(
                f"{self.infos[name].file_size} bytes, more than the {limit} an SSP "
                "document may (docs/ssp.md)"
            )
        try:
            with self._open(name) as f:
                return f.read(limit + 1)[:limit]
        except _ZIP_ERRORS as exc:
            raise ValueError(f"cannot be read: {exc}") from None

    def document(self, name: str) -> Document:
        """An entry parsed as XML; ValueError as "line: reason" or the reading's reason."""
        return parse_xml(self.read(name), name)

    def extract(self, name: str, folder: Path) -> Path:
        """Unpack one entry (a checked member name) below ``folder``; ValueError when it is
        damaged."""
        target = folder.joinpath(*name.split("/"))
        target.parent.mkdir(parents=True, exist_ok=True)
        left = self.infos[name].file_size
        with open(target, "wb") as dst:  # a failed write (a full disk) is no archive's fault
            try:
                src = self._open(name)
            except _ZIP_ERRORS as exc:
                raise ValueError(f"cannot be unpacked: {exc}") from None
            with src:
                while True:
                    try:
                        chunk = src.read(min(2**20, left + 1))
                    except _ZIP_ERRORS as exc:
                        raise ValueError(f"cannot be unpacked: {exc}") from None
                    if not chunk:
                        break
                    left -= len(chunk)
                    if left < 0:
                        raise ValueError("unpacks to more than its declared size")
                    dst.write(chunk)
        return target


# ---- the temporary folders ------------------------------------------------------------------

_live: list[Path] | None = None  # the folders of the innermost temporary_folders() block


def new_folder(archive: Path) -> Path:
    """A temporary folder for one archive: removed when the temporary_folders() block it is
    made in ends, or, outside any, when the process ends."""
    folder = Path(tempfile.mkdtemp(prefix=f"{TEMP_PREFIX}{archive.stem[:40]}_"))
    if _live is not None:
        _live.append(folder)
    else:
        atexit.register(shutil.rmtree, folder, True)
    return folder


def remove_folders() -> None:
    """Remove the folders of the current block now (before an os._exit, which skips it)."""
    for folder in _live or ():
        shutil.rmtree(folder, ignore_errors=True)


def _sigterm_as_ctrl_c(signum, frame) -> None:
    handler = signal.getsignal(signal.SIGINT)
    if callable(handler):
        handler(signal.SIGINT, frame)
    else:
        raise KeyboardInterrupt


@contextlib.contextmanager
def temporary_folders():
    """A command that reads an archive runs inside this: the folders it unpacks into are
    removed when the block ends, however it ends, and SIGTERM acts as Ctrl-C inside it (main
    thread), so that a terminated run too ends through this block."""
    global _live
    outer, _live = _live, []
    main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _sigterm_as_ctrl_c) if main else None
    try:
        yield
    finally:
        if main:
            signal.signal(signal.SIGTERM, signal.SIG_IGN)  # not during the clean-up
        remove_folders()
        _live = outer
        if main:
            signal.signal(signal.SIGTERM, previous)
