"""Helpers shared by the chapter reports: tables, plots, progress, JSON safety and :class:`Prose`.

A chapter computes its tables first and writes its text after, taking every measured number of
the text from those tables through a :class:`Prose`, which records what it formatted so that a
test can check the text against ``tables.json``.
"""
import math
import os
from dataclasses import dataclass, field

DIFF_DIGITS = 1


def fmt(value, digits: int = 4) -> str:
    """A table cell: '-' for None, strings as they are, numbers fixed or in e-notation."""
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e4):
        return f"{value:.3e}"
    return f"{value:.{digits}f}"


def relative_diff(ours: float, thesis: float | None) -> float | None:
    """(ours - thesis) / |thesis| in percent, None without a thesis value."""
    if thesis in (None, 0):
        return None
    return (ours - thesis) / abs(thesis) * 100


def diff(ours: float, thesis: float | None) -> str:
    """The 'diff' cell of a thesis | ours table."""
    value = relative_diff(ours, thesis)
    return "-" if value is None else f"{value:+.{DIFF_DIGITS}f} %"


def table(header: list, rows: list) -> str:
    """A markdown table; numbers through :func:`fmt`."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def progress_bar(iterable, progress: bool, **kwargs):
    """``iterable`` wrapped in tqdm when ``progress``."""
    if not progress:
        return iterable
    from tqdm import tqdm
    return tqdm(iterable, **kwargs)


def pyplot():
    """matplotlib.pyplot on the Agg backend."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save(fig, out_dir, name: str, dpi: int = 120) -> str:
    """Write ``fig`` to ``out_dir/name`` and close it; returns the file name."""
    fig.savefig(os.path.join(out_dir, name), dpi=dpi, bbox_inches="tight")
    pyplot().close(fig)
    return name


def json_safe(value):
    """Replace NaN/inf by None and arrays by lists so that tables.json is valid JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if hasattr(value, "tolist"):
        return json_safe(value.tolist())
    return value


def lookup(tables: dict, path: str):
    """The value at ``path`` ('3.1/proposed/ours/0') in nested dicts and lists.

    Dict keys may be ints in memory and strings in tables.json; both are found.
    """
    value = tables
    for key in path.split("/"):
        if isinstance(value, (list, tuple)):
            value = value[int(key)]
        elif key in value:
            value = value[key]
        else:
            value = value[int(key)]
    return value


@dataclass
class Prose:
    """The numbers of a chapter's text, each read from the chapter's tables or given.

    ``num`` formats a computed value found in ``tables`` by its path; ``given`` formats a fixed
    figure (a thesis value, a setting of the grid, a count). Both return the text to put into
    the prose and record it.
    """

    tables: dict
    computed: list = field(default_factory=list)   # (path, format, scale, text)
    fixed: set = field(default_factory=set)

    def num(self, path: str, spec: str = ".3g", scale: float = 1.0) -> str:
        value = lookup(self.tables, path)
        text = format(value if scale == 1.0 else value * scale, spec)
        self.computed.append((path, spec, scale, text))
        return text

    def given(self, value, spec: str = "g") -> str:
        text = format(value, spec)
        self.fixed.add(text)
        return text

    def merged(self, other: "Prose") -> "Prose":
        """One record for two texts whose tables are merged (their keys must not clash)."""
        return Prose({**self.tables, **other.tables}, self.computed + other.computed,
                     self.fixed | other.fixed)

    def texts(self) -> set:
        """Every number text this chapter's prose may contain."""
        return {entry[3] for entry in self.computed} | self.fixed


@dataclass
class Section:
    """What a chapter's ``run`` returns: its markdown, its tables and the numbers of its prose."""

    markdown: str
    tables: dict
    prose: Prose
