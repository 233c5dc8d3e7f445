"""Seeded damage to SSP archives for tests/test_fuzz.py: each case is the bytes of an archive
made from one of the exported shipped scenarios by one or two of the things that happen to a
file on its way (its SSD or a parameter set edited badly, an entry lost, renamed or cut, bytes
flipped, the zip cut short) or that a hostile archive does (sources outside it, odd values
in every attribute, an entry declaring gigabytes)."""

from __future__ import annotations

import io
import re
import struct
import warnings
import zipfile
from xml.sax.saxutils import escape

import numpy as np

from fuzz_cases import _cut_short, _double_line, _lose_line, _stray_character, seeded_mutants

# what a careless or hostile hand puts into an attribute
ODD_ATTRIBUTES = (
    "",
    " ",
    "abc",
    "-1",
    "0",
    "1e400",
    "NaN",
    "INF",
    "-INF",
    "maybe",
    "TRUE",
    "2147483648",
    "0x10",
    "1_000",
    "../../elsewhere/drives.fmu",
    "/etc/passwd",
    "drives.fmu",
    "file:///tmp/x.fmu",
    "resources/none.fmu",
    "resources/",
    "resources/%2e%2e/%2e%2e/x.fmu",
    "{",
    "[[[[[[[[[[[[[[[[[[[[1]]]]]]]]]]]]]]]]]]]]",
    '"abc"',
    "null",
    "true",
    "[]",
    "{}",
    '{"a": 1}',
    "1e-12",
    "3",
    "é",
    '"\\ud800"',
    "application/x-other",
    "ModelExchange",
    "2.0",
    "input",
    "output",
    "parameter",
    "q[1]",
    "nothing",
    "controller",
)
ATTRIBUTE = re.compile(rb'(\w+(?::\w+)?)="([^"]*)"')
DOCUMENT = re.compile(r".*\.(ssd|ssv)$")


def _odd_attribute(text: bytes, rng) -> bytes:
    found = list(ATTRIBUTE.finditer(text))
    if not found:
        return text
    m = found[rng.integers(len(found))]
    value = str(rng.choice(ODD_ATTRIBUTES))
    value = value if rng.random() < 0.1 else escape(value, {'"': "&quot;"})  # raw: bad XML
    return text[: m.start(2)] + value.encode("utf-8") + text[m.end(2) :]


def _text_mutation(rng):
    """One damage to an XML document's text (as bytes)."""
    kind = rng.integers(6)
    if kind < 3:
        return lambda data: _odd_attribute(data, rng)
    edit = (_lose_line, _double_line, _cut_short, _stray_character)[rng.integers(4)]
    return lambda data: edit(data.decode("utf-8", "surrogateescape"), rng).encode(
        "utf-8", "surrogateescape"
    )


def _entries(data: bytes) -> list[tuple[zipfile.ZipInfo, bytes]]:
    with zipfile.ZipFile(io.BytesIO(data)) as zf:
        return [(info, zf.read(info)) for info in zf.infolist()]


def _zip(entries) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zf, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # a second entry of one name, on purpose
        for info, payload in entries:
            zf.writestr(info.filename, payload)
    return out.getvalue()


def _declare_size(data: bytes, name: str, size: int) -> bytes:
    """The central directory's uncompressed size of ``name`` set to ``size`` (a lie)."""
    marker = b"PK\x01\x02"
    at = data.find(marker)
    while at >= 0:
        n = struct.unpack_from("<H", data, at + 28)[0]
        if data[at + 46 : at + 46 + n] == name.encode():
            return data[: at + 24] + struct.pack("<I", size) + data[at + 28 :]
        at = data.find(marker, at + 4)
    return data


def damage(data: bytes, rng) -> bytes:
    """The archive ``data`` with one damage."""
    entries = _entries(data)
    names = [info.filename for info, _ in entries]
    documents = [n for n in names if DOCUMENT.match(n)]
    fmus = [n for n in names if n.endswith(".fmu")]
    kind = rng.integers(12)
    if kind < 5:  # an SSD or SSV edited badly (the most likely damage, the most cases)
        target = "SystemStructure.ssd" if rng.random() < 0.6 else str(rng.choice(documents))
        edit = _text_mutation(rng)
        return _zip([(i, edit(p) if i.filename == target else p) for i, p in entries])
    if kind == 5:  # an entry lost
        lost = str(rng.choice(names))
        return _zip([(i, p) for i, p in entries if i.filename != lost])
    if kind == 6:  # an entry renamed
        renamed = str(rng.choice(names))
        new = str(rng.choice(["../" + renamed, "/" + renamed, renamed.upper(), "x/" + renamed]))
        for info, _ in entries:
            if info.filename == renamed:
                info.filename = new
        return _zip(entries)
    if kind == 7:  # an FMU replaced by garbage, or cut short
        fmu = str(rng.choice(fmus))
        return _zip(
            [
                (
                    i,
                    (p[: rng.integers(len(p))] if rng.random() < 0.5 else b"garbage")
                    if i.filename == fmu
                    else p,
                )
                for i, p in entries
            ]
        )
    if kind == 8:  # bytes flipped in the zip file itself
        out = bytearray(data)
        for _ in range(rng.integers(1, 8)):
            out[rng.integers(len(out))] ^= 1 << int(rng.integers(8))
        return bytes(out)
    if kind == 9:  # the zip file cut short
        return data[: rng.integers(len(data))]
    if kind == 10:  # an entry that declares gigabytes
        return _declare_size(data, str(rng.choice(names)), int(rng.choice([2**31, 2**32 - 1])))
    return _zip(entries + [(zipfile.ZipInfo(str(rng.choice(names))), b"a second entry")])


def ssp_cases(seed: int, n: int, archives: dict[str, bytes]) -> list[dict]:
    """``n`` cases {name, data} from the exported archives, reproducible by seed."""
    rng = np.random.default_rng(seed)
    mutants = seeded_mutants(rng, archives, n, _damaged)
    return [{"name": f"{k:03d}_{name}", "data": data} for k, name, data in mutants]


def _damaged(data: bytes, rng) -> bytes | None:
    """``data`` with one more damage; None where the last damage left no zip to damage."""
    try:
        return damage(data, rng)
    except (zipfile.BadZipFile, EOFError, ValueError, KeyError, OSError):
        return None
