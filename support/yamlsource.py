"""YAML with source lines: load a file keeping where every key stands, for file:line errors."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError
from ruamel.yaml.events import AliasEvent, CollectionEndEvent, CollectionStartEvent, ScalarEvent

# Limits of what a scenario, sweep or robot file may be: far above any real one (the shipped
# files are < 10 kB, nest 6 deep and use no alias), far below what exhausts memory or the stack
# (an alias "bomb" of nested anchors expands exponentially; 5000 nested brackets overflow a
# recursive reader).
MAX_BYTES = 4 * 1024 * 1024
MAX_DEPTH = 64
MAX_NODES = 200_000  # after aliases are expanded: the shipped files have < 1000


class YamlSourceError(ValueError):
    """A file that is not readable YAML; the message names the file (and line)."""

    def __init__(self, file: str, line: int | None, reason: str):
        self.file, self.line, self.reason = str(file), line, reason
        super().__init__(f"{self.file}:{line}: {reason}" if line else f"{self.file}: {reason}")

    def problem(self) -> "Problem":
        return Problem(self.file, self.line, "<file>", self.reason)


def read_text(path: Path) -> str:
    """A file's text (UTF-8); YamlSourceError naming the file, or the offset of a bad byte."""
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise YamlSourceError(
                path, None, f"{size} bytes, more than the {MAX_BYTES} a YAML input may have"
            )
        return path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise YamlSourceError(path, None, f"cannot read: {exc.strerror}") from exc
    except UnicodeDecodeError as exc:
        raise YamlSourceError(
            path, None, f"not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at offset {exc.start})"
        ) from None


def _check_limits(text: str, where: str) -> None:
    """Walk the YAML events (no objects built) and refuse a nesting deeper than MAX_DEPTH or a
    document of more than MAX_NODES nodes once its aliases are expanded."""
    if len(text) > MAX_BYTES:
        raise YamlSourceError(
            where, None, f"{len(text)} characters, more than the {MAX_BYTES} a YAML input may have"
        )
    open_nodes: list[list] = [[None, 0]]  # [anchor, expanded size so far] of open collections
    anchored: dict[str, int] = {}  # anchor -> expanded size of its node
    for event in YAML(typ="rt").parse(text):
        line = event.start_mark.line + 1 if event.start_mark else None
        if isinstance(event, CollectionStartEvent):
            open_nodes.append([event.anchor, 0])
            if len(open_nodes) - 1 > MAX_DEPTH:
                raise YamlSourceError(where, line, f"nested more than {MAX_DEPTH} levels deep")
            continue
        if isinstance(event, CollectionEndEvent):
            anchor, size = open_nodes.pop()
            size += 1
        elif isinstance(event, AliasEvent):
            anchor, size = None, anchored.get(event.anchor, 1)
        elif isinstance(event, ScalarEvent):
            anchor, size = event.anchor, 1
        else:
            continue
        if anchor:
            anchored[anchor] = size
        open_nodes[-1][1] += size
        if open_nodes[-1][1] > MAX_NODES:
            raise YamlSourceError(
                where, line, f"more than {MAX_NODES} values once its aliases (*name) are expanded"
            )


_PARSED: dict[tuple[str, str], object] = {}  # (text, where) -> its document (read-only)
_PARSED_MAX = 64


def _parse(text: str, where: str):
    """The round-trip document of ``text``, within the limits; YamlSourceError with the line.
    A text parsed before returns the same document (callers read it; they change the plain
    copy), so a process that loads one file many times (a sweep's variants) parses it once."""
    key = (text, where)
    if key not in _PARSED:
        if len(_PARSED) >= _PARSED_MAX:
            _PARSED.pop(next(iter(_PARSED)))
        _PARSED[key] = _parse_new(text, where)
    return _PARSED[key]


def _parse_new(text: str, where: str):
    try:
        _check_limits(text, where)
        return YAML(typ="rt").load(text)
    except YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        raise YamlSourceError(
            where,
            mark.line + 1 if mark else None,
            f"not valid YAML: {getattr(exc, 'problem', exc)}",
        ) from None


def load_yaml(path: Path, text: str | None = None, mapping: bool = True):
    """(document with line info, plain dict/list copy) of a YAML file; with ``mapping`` its
    top level must be a mapping of keys (as every file of the project is)."""
    document = _parse(read_text(path) if text is None else text, str(path))
    if mapping and not isinstance(document, dict):
        raise YamlSourceError(path, 1, "expected a mapping of keys at the top level")
    return document, plain(document)


def load_yaml_text(text: str, where: str):
    """The plain value of a short YAML text (a command-line value); ``where`` names it."""
    return plain(_parse(text, where))


def plain(node):
    """ruamel round-trip containers -> plain dict/list."""
    if isinstance(node, dict):
        return {str(k): plain(v) for k, v in node.items()}
    if isinstance(node, list):
        return [plain(v) for v in node]
    return node


def line_of(document, loc: tuple) -> int | None:
    """1-based line of the deepest element of ``loc`` (keys / indices) present in ``document``."""
    node, line = document, None
    for key in loc:
        lc = getattr(node, "lc", None)
        try:
            if isinstance(node, dict) and key in node:
                line = lc.key(key)[0] + 1 if lc else line
                node = node[key]
            elif isinstance(node, list) and isinstance(key, int) and key < len(node):
                line = lc.item(key)[0] + 1 if lc else line
                node = node[key]
            else:
                break
        except (KeyError, AttributeError, TypeError):
            break
    return line


def dotted(loc: tuple) -> str:
    """('units', 'drives', 'step') -> 'units.drives.step'; indices as [i]."""
    return ".".join(f"[{p}]" if isinstance(p, int) else str(p) for p in loc).replace(".[", "[")


@dataclass(frozen=True)
class Problem:
    """One problem of a YAML file: where (file, line, dotted key) and what."""

    file: str
    line: int | None
    key: str
    message: str

    def __str__(self) -> str:
        where = f"{self.file}:{self.line}" if self.line else self.file
        return f"{where}: {self.key}: {self.message}"


def pydantic_problems(path: Path, document, exc) -> list[Problem]:
    """A pydantic ValidationError of ``document`` as Problems with their lines. The errors of
    one value against each branch of a union (``x.float``, ``x.list[float]``) are one problem
    saying what each branch expected."""
    by_key: dict[str, tuple[int | None, list[str], str]] = {}
    for error in exc.errors():
        loc = tuple(p for p in error["loc"] if not _SCHEMA_TAG.fullmatch(str(p)))
        message = error["msg"].removeprefix("Value error, ")
        got = ""
        if error["type"] == "extra_forbidden":
            message = "unknown key"
        elif error["type"] == "missing":
            message = "missing key"
        elif "input" in error and error["type"] != "value_error":
            got = f" (got {error['input']!r})"
        key = dotted(loc) or "<top>"
        line, messages, _ = by_key.setdefault(key, (line_of(document, loc), [], got))
        if message not in messages:
            messages.append(message)
    return [
        Problem(str(path), line, key, " or ".join(messages) + got)
        for key, (line, messages, got) in by_key.items()
    ]


# what pydantic adds to an error's location besides the keys: the branch of a union
# (``float``, ``list[float]``) or a validator (``function-after[...]``)
_SCHEMA_TAG = re.compile(
    r"(float|int|str|bool|(list|dict|union|tagged-union|literal)\[.*\]"
    r"|function-.*)"
)


def in_document(document, loc: tuple) -> tuple:
    """The longest prefix of ``loc`` that names an element of ``document``."""
    node, found = document, ()
    for key in loc:
        if (
            isinstance(node, dict)
            and key in node
            or isinstance(node, list)
            and isinstance(key, int)
            and 0 <= key < len(node)
        ):
            node, found = node[key], found + (key,)
        else:
            break
    return found
