"""Numeric text tables (one row of floats a line, '#' comments and blank lines skipped), read with
errors that name file and line: the common part of the TUM and .relations readers."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np


def read_rows(path: str | Path, columns: str, error: type[ValueError], what: str,
              check: Callable[[list[float]], str | None] | None = None) -> np.ndarray:
    """Rows (R, C) of the C = len(columns.split()) named fields; ``check`` may reject a row with a message."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} not found: {path}")
    width = len(columns.split())
    rows = []
    with open(path) as f:
        for number, line in enumerate(f, start=1):
            tokens = line.split()
            if not tokens or tokens[0].startswith("#"):
                continue
            if len(tokens) != width:
                raise error(f"{path}:{number}: expected {width} fields '{columns}', got {len(tokens)}")
            try:
                values = [float(t) for t in tokens]
            except ValueError:
                raise error(f"{path}:{number}: non-numeric field in '{line.strip()}'") from None
            problem = check(values) if check is not None else None
            if problem:
                raise error(f"{path}:{number}: {problem}")
            rows.append(values)
    return np.array(rows, dtype=float).reshape(-1, width)
