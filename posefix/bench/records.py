"""Benchmark records and how they are shown: rich tables on the terminal, JSON on disk."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from rich.table import Table

from posefix.io.atomic import atomic_write_text


@dataclass
class Record:
    method: str
    corruption: str
    metric: str
    value: float
    n_windows: int
    seconds: float
    task: str = "repair"
    protocol: str = "cmu25@25fps"
    kind: str = "deployable"  # "deployable" or "oracle best-of-N"


def write_json(records: list[Record], path: str | Path) -> Path:
    return atomic_write_text(path, json.dumps([asdict(r) for r in records], indent=1) + "\n")


def pivot_table(records: list[Record], title: str, rows: str, columns: str, fmt: str = "{:.1f}") -> Table:
    """A table with one row per distinct ``rows`` field and one column per ``columns`` field."""
    column_keys = list(dict.fromkeys(getattr(r, columns) for r in records))
    row_keys = list(dict.fromkeys(getattr(r, rows) for r in records))
    cells = {(getattr(r, rows), getattr(r, columns)): r.value for r in records}
    table = Table(title=title)
    table.add_column(rows)
    for key in column_keys:
        table.add_column(str(key), justify="right")
    for row in row_keys:
        table.add_row(str(row), *[fmt.format(cells[(row, c)]) if (row, c) in cells else "-" for c in column_keys])
    return table
