"""The per-tick row logs the nodes stream to the run directory: one schema, one writer, one reader.

What the nodes record for the evaluation of a run (the launcher joins the simulator's truth with
the controller's references afterwards) without a 1 kHz subscriber in the loop. A file is one JSON
header line (the schema's columns and the names behind its coded columns), then float64 rows.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np


@dataclass(frozen=True)
class LogSchema:
    """The columns of one row log.

    ``coded`` columns hold one name of a list given to the writer (stored as its index),
    ``flags`` columns a set of such names (stored as a bit set).
    """

    columns: tuple
    coded: tuple = ()
    flags: tuple = ()


#: The simulator's log: what was true at each tick (evaluation only).
TRUTH_LOG = LogSchema(("stamp_ns", "true_force", "true_tip_x", "true_tip_y", "plant_in_contact",
                       "solver_ok", "q1", "q2", "q3", "setpoint_q1", "setpoint_q2",
                       "setpoint_q3"))
#: The controller's log: its reference, estimate and command for each tick it answered.
#: ``force_sigma`` and ``force_bound`` (N; NaN: no bound) and ``mismatch`` (0/1) are the
#: estimate's uncertainty as the controller used it.
STATUS_LOG = LogSchema(("stamp_ns", "desired_force", "estimated_force", "commanded_force",
                        "desired_position", "phase", "limits", "ke_estimate", "architecture",
                        "force_sigma", "force_bound", "mismatch"),
                       coded=("phase", "architecture"), flags=("limits",))


class RowLog:
    """Rows a node appends every tick, streamed to a file in blocks of ``BLOCK`` rows.

    A node that is killed loses at most the last block. Read the file with :func:`read_row_log`.

    Parameters
    ----------
    schema : LogSchema
    path : path or None
        None keeps nothing (the log is off).
    names : mapping of str to sequence of str, optional
        For each coded or flags column, the names its values are taken from. A flag that is not
        among them is stored as ``other`` when that name is.
    """

    BLOCK = 250

    def __init__(self, schema: LogSchema, path=None, names: Mapping[str, Sequence[str]] = None):
        self.schema = schema
        self.names = {column: list(values) for column, values in (names or {}).items()}
        missing = [c for c in schema.coded + schema.flags if c not in self.names]
        if missing:
            raise ValueError(f"names: expected the names of the coded columns {missing}")
        self._codes = {c: {name: i for i, name in enumerate(self.names[c])}
                       for c in schema.coded + schema.flags}
        self._block = np.empty((self.BLOCK, len(schema.columns)))
        self._rows = 0
        self.count = 0
        self._file = None
        if path:
            self._file = open(path, "wb")
            header = json.dumps({"columns": schema.columns, "coded": schema.coded,
                                 "flags": schema.flags, "names": self.names})
            self._file.write(header.encode() + b"\n")
            self._file.flush()

    def _encode(self, column: str, value):
        codes = self._codes.get(column)
        if codes is None:
            return value
        if column in self.schema.coded:
            return codes[value]
        bits = 0
        for name in value:
            bits |= 1 << codes.get(name, codes.get("other", 0))
        return bits

    def add(self, **values) -> None:
        """Append one row; every column of the schema by name (coded ones as names)."""
        if self._file is None:
            return
        self._block[self._rows] = [self._encode(c, values[c]) for c in self.schema.columns]
        self._rows += 1
        self.count += 1
        if self._rows == self.BLOCK:
            self.flush()

    def flush(self) -> None:
        if self._file is not None and self._rows:
            self._file.write(self._block[:self._rows].tobytes())
            self._file.flush()
            self._rows = 0

    def close(self) -> None:
        self.flush()
        if self._file is not None:
            self._file.close()
            self._file = None


def _decode_flags(bits: np.ndarray, names: Iterable[str]) -> list:
    names = list(names)
    return [tuple(name for k, name in enumerate(names) if int(b) >> k & 1) for b in bits]


def read_row_log(path) -> dict:
    """``{column: values}`` of a :class:`RowLog` file; a torn last row is dropped.

    Number columns are float arrays (``stamp_ns`` int64), coded columns arrays of names, flags
    columns lists of name tuples.
    """
    with open(path, "rb") as stream:
        header = json.loads(stream.readline())
        data = stream.read()
    columns = header["columns"]
    width = len(columns)
    rows = np.frombuffer(data[:len(data) // (8 * width) * 8 * width]).reshape(-1, width)
    result = {}
    for i, column in enumerate(columns):
        values = rows[:, i].copy()
        if column in header["coded"]:
            result[column] = np.array(header["names"][column], dtype=object)[values.astype(int)]
        elif column in header["flags"]:
            result[column] = _decode_flags(values, header["names"][column])
        elif column == "stamp_ns":
            result[column] = values.astype(np.int64)
        else:
            result[column] = values
    return result
