"""Plain-text reports: the one table printer and the number formats the commands and
benchmarks share."""

from __future__ import annotations

__all__ = ["fmt_vec", "ms", "print_table"]


def fmt_vec(v) -> str:
    return "[" + ", ".join(f"{x: .4f}" for x in v) + "]"


def ms(d, detail: bool = False) -> str:
    """Percentiles of seconds as milliseconds (``-`` when nothing was measured)."""
    if not d or d.get("n", 0) == 0:
        return "-"
    if detail:
        return (
            f"p50 {d['p50'] * 1e3:.3f} ms, p99 {d['p99'] * 1e3:.3f} ms, max {d['max'] * 1e3:.3f} ms"
        )
    return f"p50 {d['p50'] * 1e3:.2f} / p99 {d['p99'] * 1e3:.2f} ms"


def print_table(rows: list[tuple[str, str]]) -> None:
    """``label  value`` lines with the labels aligned."""
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{width}}  {v}")
