"""Column blocking: walk a short, wide matrix a slab at a time in bounded memory."""

from __future__ import annotations

from collections.abc import Iterator

#: Default number of matrix entries per block (float64 temporaries of ~128 MiB).
BLOCK_ENTRIES = 1 << 24


def column_blocks(n_rows: int, n_cols: int, entries: int | None = None) -> Iterator[slice]:
    """Slices of columns such that each block holds about ``entries`` values (default BLOCK_ENTRIES)."""
    entries = BLOCK_ENTRIES if entries is None else entries
    step = max(1, entries // max(1, n_rows))
    for j0 in range(0, n_cols, step):
        yield slice(j0, min(n_cols, j0 + step))
