"""docs/equations.md indexes every equation of the paper that the code cites ("Eq. N",
"Eqs. N-M", "Eqs. N, M", "Eqs. N and M", "Eq. N / M") and, for each, exactly the files that
cite it. When a citation is added or removed, the failure names the equation and the files.
The text of each entry (what the equation is) is written by hand; the files are checked."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
INDEX = ROOT / "docs" / "equations.md"
SELF = "tests/test_equations_index.py"  # its examples of citations are not citations
UNIT = r"(?!\d)(?!\s*(?:deg|mm|ms|s|rad|N|%)\b)"  # "Eq. 23, 10 deg": 10 is not an equation
CITATION = re.compile(rf"\bEqs?\.\s?(\d+(?:\s*(?:-|–|,|/|and)\s*\d+{UNIT})*)")
ENTRY = re.compile(r"^## Eq\. (\d+)\b.*?^Cited in: (.*?)$", re.M | re.S)


def numbers(text: str) -> set[int]:
    """The equation numbers a citation's tail names: '24-26' is 24, 25, 26."""
    out: set[int] = set()
    for part in re.split(r"\s*(?:,|/|and)\s*", text):
        ends = [int(n) for n in re.split(r"\s*[-–]\s*", part) if n]
        out.update(range(ends[0], ends[-1] + 1))
    return out


def cited() -> dict[int, set[str]]:
    """Equation number -> the tracked files (docs and Markdown aside) that cite it."""
    files = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    out: dict[int, set[str]] = {}
    for name in files:
        if name.startswith("docs/") or name.endswith((".md", ".png", ".xsd")) or name == SELF:
            continue
        try:
            text = (ROOT / name).read_text()
        except (UnicodeDecodeError, FileNotFoundError):
            continue
        for match in CITATION.finditer(text):
            for n in numbers(match.group(1)):
                out.setdefault(n, set()).add(name)
    return out


def indexed() -> dict[int, set[str]]:
    return {
        int(n): set(re.findall(r"`([^`]+)`", files))
        for n, files in ENTRY.findall(INDEX.read_text())
    }


def test_the_citation_forms_are_read_as_the_equations_they_name():
    assert numbers("24-26") == {24, 25, 26}
    assert numbers("17-21, 30") == {17, 18, 19, 20, 21, 30}
    assert numbers("3 and 23") == {3, 23} == numbers("23 / 3") == numbers("3/23")
    assert CITATION.search("(Eq. 23, 10 deg, 2 s)").group(1) == "23"
    assert CITATION.search("Eqs. 3 and 23 give").group(1) == "3 and 23"


def test_every_cited_equation_has_an_entry_listing_the_files_that_cite_it():
    code, index = cited(), indexed()
    assert code, "no citation found: the pattern or the file list is wrong"
    missing = sorted(set(code) - set(index))
    assert not missing, f"docs/equations.md has no entry for Eq. {missing}"
    wrong = {
        n: (sorted(code[n] - index[n]), sorted(index[n] - code[n]))
        for n in code
        if code[n] != index[n]
    }
    assert not wrong, (
        f"docs/equations.md's 'Cited in' lines differ (not listed, listed but not citing): {wrong}"
    )
    stale = sorted(set(index) - set(code))
    assert not stale, f"docs/equations.md has entries no file cites: Eq. {stale}"
