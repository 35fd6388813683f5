"""Assemble ``DIR/report.md`` and ``DIR/tables.json`` from the chapter reports.

A part is a list of chapter modules, each with ``run(out_dir, grid, progress) -> Section``
that writes its PNGs into ``out_dir``. A part whose library is not installed is skipped with a
note in the report rather than failing the whole reproduction.
"""
import importlib
import json
import platform
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from .common import json_safe
from .grid import FULL, Grid


@dataclass(frozen=True)
class Part:
    """A part of the report: its title, chapter modules and the library they need."""

    title: str
    modules: tuple
    library: str


PARTS = {"estimator": Part("PRB modelling and force estimation (Ch. 2-3)",
                           ("ctr_tools.reproduce.ch2", "ctr_tools.reproduce.ch3"),
                           "ctr_estimator"),
         "controller": Part("Closed-loop control (Ch. 4)", ("ctr_tools.reproduce.ch4",),
                            "ctr_controller"),
         "tracker": Part("Force control with a real tracker (beyond the thesis)",
                         ("ctr_tools.reproduce.study_tracker",), "ctr_controller")}


def run_part(name: str, out_dir, grid: Grid = FULL, progress: bool = True):
    """The chapter Sections of one part, or None when its library is not installed."""
    part = PARTS[name]
    try:
        importlib.import_module(part.library)
    except ModuleNotFoundError as err:
        if err.name != part.library:
            raise
        return None
    return [importlib.import_module(module).run(Path(out_dir), grid=grid, progress=progress)
            for module in part.modules]


def assemble(out_dir, parts=("estimator", "controller"), progress: bool = True,
             grid: Grid = FULL) -> dict:
    """Run the requested parts and write the report.

    Returns ``{"report": path, "tables_path": path, "skipped": [notes]}``.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sections, tables, skipped = [], {}, []
    for name in parts:
        started = time.perf_counter()
        chapters = run_part(name, out, grid, progress)
        if chapters is None:
            note = (f"{PARTS[name].title}: `{PARTS[name].library}` is not available; this "
                    "part was skipped.")
            skipped.append(note)
            sections.append(f"## {PARTS[name].title}\n\n_{note}_\n")
            continue
        tables[name] = {key: value for chapter in chapters for key, value in
                        chapter.tables.items()}
        sections += [chapter.markdown.rstrip() + "\n" for chapter in chapters]
        sections.append(f"_({name} part: {time.perf_counter() - started:.0f} s)_\n")
    header = ["# ctr: reproduction of Molaei (2022), Chapters 2-4", "",
              f"Generated {datetime.now(timezone.utc):%Y-%m-%d %H:%M UTC} with Python "
              f"{platform.python_version()} on {platform.machine()}. SI units in "
              "tables.json; the tables below show mN, uN and um for reading.", ""]
    if grid != FULL:
        header += [f"Reduced grid (not the thesis's set-up): {grid}", ""]
    if skipped:
        header += ["Skipped: " + " ".join(skipped), ""]
    report = out / "report.md"
    report.write_text("\n".join(header) + "\n" + "\n".join(sections))
    tables_path = out / "tables.json"
    tables_path.write_text(json.dumps(json_safe(tables), indent=1) + "\n")
    return {"report": str(report), "tables_path": str(tables_path), "skipped": skipped}
