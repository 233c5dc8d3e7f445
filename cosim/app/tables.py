"""The commands' tables on the console (rich): every column right-aligned."""

from __future__ import annotations

from typing import Iterable


def right_aligned(title: str, columns: Iterable[str], rows: Iterable[Iterable[str]]):
    """A :class:`rich.table.Table` titled ``title`` with the ``columns``, right-aligned, and
    the ``rows`` (their cells as text)."""
    from rich.table import Table

    table = Table(title=title)
    for col in columns:
        table.add_column(col, justify="right")
    for row in rows:
        table.add_row(*row)
    return table
