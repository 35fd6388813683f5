"""The thesis reproduction (``ctr reproduce``): one module per chapter (``ch2``, ``ch3``,
``ch4``, each with its ``*_text`` module that writes the prose from the computed tables),
assembled into ``DIR/report.md`` and ``DIR/tables.json`` by :func:`assemble`."""
from .grid import FULL, QUICK, Grid
from .report import PARTS, assemble, run_part

__all__ = ["FULL", "QUICK", "Grid", "PARTS", "assemble", "run_part"]
