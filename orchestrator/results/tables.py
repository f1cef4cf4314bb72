"""Plain aligned text tables, for the command line's output and the reports."""

from __future__ import annotations


def format_table(headers: list[str], rows: list[list], floatfmt: str = "{:.4f}") -> str:
    """A plain aligned text table."""
    cells = [[floatfmt.format(c) if isinstance(c, float) else str(c) for c in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h)
              for i, h in enumerate(headers)]
    line = "  ".join(h.rjust(w) for h, w in zip(headers, widths))
    out = [line, "-" * len(line)]
    out += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    return "\n".join(out)

