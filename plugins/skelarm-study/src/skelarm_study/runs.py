"""Run numbers as text and back, one convention everywhere: ``"0-2, 5"`` ↔ {0, 1, 2, 5}.

A stretch of three or more consecutive runs is a range (``10-19``), a lone run or a
pair is listed (``0, 1``). `runs_text` writes it (the error messages' ``runs 0-2, 5``,
the ``--log-runs`` of the command that resumes a study, what ``--dry-run`` leaves out)
and `parse_runs` reads it back, as it reads ``--log-runs 0,3,10-19``.
"""

from __future__ import annotations

from collections.abc import Iterable

__all__ = ["parse_runs", "runs_text"]


def parse_runs(text: str) -> frozenset[int]:
    """``"0,3,10-19"`` (or `runs_text`'s ``"0, 3, 10-19"``) → those run numbers;
    ValueError for anything else (a negative run, a range that runs backwards)."""
    runs: set[int] = set()
    try:
        for part in text.split(","):
            first, _, last = part.strip().partition("-")
            lo = int(first)
            hi = int(last) if last else lo
            if lo < 0 or hi < lo:
                raise ValueError
            runs.update(range(lo, hi + 1))
    except ValueError:
        raise ValueError(f"expected run numbers such as 0,3,10-19, got {text!r}") from None
    return frozenset(runs)


def runs_text(runs: Iterable[int], *, limit: int | None = None) -> str:
    """Run numbers as text: ``{0, 1, 2, 5, 7, 8}`` → ``"0-2, 5, 7, 8"`` (`parse_runs`
    reads it back). ``limit``: at most that many pieces, then ``", …"``."""
    ordered = sorted(set(runs))
    pieces: list[str] = []
    start = 0
    for i, run in enumerate(ordered):
        if i + 1 < len(ordered) and ordered[i + 1] == run + 1:
            continue  # the stretch goes on
        first = ordered[start]
        if run - first >= 2:
            pieces.append(f"{first}-{run}")
        else:
            pieces += [str(n) for n in range(first, run + 1)]
        start = i + 1
    if limit is not None and len(pieces) > limit:
        return ", ".join(pieces[:limit]) + ", …"
    return ", ".join(pieces)
