"""YAML with source lines: load a file keeping where every key stands, for file:line errors."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ruamel.yaml import YAML
from ruamel.yaml.error import YAMLError


class YamlSourceError(ValueError):
    """A file that is not readable YAML; the message names the file (and line)."""


def load_yaml(path: Path, text: str | None = None):
    """(document with line info, plain dict/list copy) of a YAML file."""
    try:
        text = path.read_text() if text is None else text
    except OSError as exc:
        raise YamlSourceError(f"{path}: cannot read: {exc.strerror}") from exc
    try:
        document = YAML(typ="rt").load(text)
    except YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"{path}:{mark.line + 1}" if mark else str(path)
        raise YamlSourceError(f"{where}: not valid YAML: {getattr(exc, 'problem', exc)}") from None
    return document, plain(document)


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
    """A pydantic ValidationError of ``document`` as Problems with their lines."""
    problems = []
    for error in exc.errors():
        loc = tuple(p for p in error["loc"] if not str(p).startswith("function-"))
        message = error["msg"].removeprefix("Value error, ")
        if error["type"] == "extra_forbidden":
            message = "unknown key"
        elif error["type"] == "missing":
            message = "missing key"
        elif "input" in error and error["type"] != "value_error":
            message = f"{message} (got {error['input']!r})"
        problems.append(Problem(str(path), line_of(document, loc), dotted(loc) or "<top>",
                                message))
    return problems
