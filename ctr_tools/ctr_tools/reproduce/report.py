"""Assemble ``DIR/report.md`` and ``DIR/tables.json`` from each package's reproduction.

Each part is a module with ``run(out_dir, progress=True) -> {"markdown": str, "tables": dict}``
that writes its PNGs into ``out_dir``: ``ctr_estimator.reproduce`` (Ch. 2-3) and
``ctr_controller.reproduce`` (Ch. 4). A part that is not installed is skipped with a note in
the report rather than failing the whole reproduction.
"""
import importlib
import json
import math
import platform
import time
from datetime import datetime, timezone
from pathlib import Path

PARTS = {"estimator": ("ctr_estimator.reproduce", "PRB modelling and force estimation (Ch. 2-3)"),
         "controller": ("ctr_controller.reproduce", "Closed-loop control (Ch. 4)")}


def _json_safe(value):
    """Replace NaN/inf by None so that tables.json is valid JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if hasattr(value, "tolist"):
        return _json_safe(value.tolist())
    return value


def assemble(out_dir, parts=("estimator", "controller"), progress=True):
    """Run the requested parts and write the report; returns paths and skipped notes."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sections, tables, skipped = [], {}, []
    for part in parts:
        module_name, title = PARTS[part]
        try:
            module = importlib.import_module(module_name)
        except ModuleNotFoundError as err:
            if err.name != module_name:
                raise
            note = f"{title}: `{module_name}` is not available yet; this part was skipped."
            skipped.append(note)
            sections.append(f"## {title}\n\n_{note}_\n")
            continue
        started = time.perf_counter()
        result = module.run(out, progress=progress)
        tables[part] = result["tables"]
        sections.append(result["markdown"].rstrip() + "\n\n"
                        f"_({part} part: {time.perf_counter() - started:.0f} s)_\n")
    header = ["# ctr: reproduction of Molaei (2022), Chapters 2-4", "",
              f"Generated {datetime.now(timezone.utc):%Y-%m-%d %H:%M UTC} with Python "
              f"{platform.python_version()} on {platform.machine()}. SI units in "
              "tables.json; the tables below show mN, uN and um for reading.", ""]
    if skipped:
        header += ["Skipped: " + " ".join(skipped), ""]
    report = out / "report.md"
    report.write_text("\n".join(header) + "\n" + "\n".join(sections))
    tables_path = out / "tables.json"
    tables_path.write_text(json.dumps(_json_safe(tables), indent=1) + "\n")
    return {"report": str(report), "tables_path": str(tables_path), "skipped": skipped}
