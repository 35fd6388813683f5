"""Shared plumbing for the ``ctr`` subcommands: the parser, JSON or human output, clean errors."""
import argparse
import json
import math
import re
import sys
from pathlib import Path

from ctr_graph.errors import GraphInputError
from ctr_sim.validate import InputError

#: What argparse must take as a value, not an option: ``-2e-3``, ``-.5``, ``-1e-3:0:3`` (ranges,
#: lists) and ``-inf`` / ``-nan`` (refused later as non-finite, with a message naming the field).
NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d|inf(inity)?$|nan$)", re.IGNORECASE)


class Parser(argparse.ArgumentParser):
    """The ``ctr`` argument parser: negative numbers in any notation are values, and a usage
    error is one line (``prog: error: ...``, exit 2).

    ``add_subparsers`` makes its parsers of the class of the parser it is called on, so one
    ``Parser`` at the root sets this for every subcommand.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_VALUE  # argparse sets it per instance

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def finite_float(text):
    """argparse ``type``: a finite float; ``inf``, ``nan`` and non-numbers are refused."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def add_json_flag(parser):
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def output_file(path, field, suffixes=None):
    """Check up front, before any work, that ``path`` can be written as a file: it is not a
    directory, its folder is not a file, and (with ``suffixes``) its suffix is one of them."""
    if str(path).endswith(("/", "\\")) or Path(path).is_dir():
        raise InputError(f"{field}: {str(path)!r} is a directory, expected a file name")
    path = Path(path)
    if suffixes and path.suffix.lower() not in suffixes:
        raise InputError(f"{field}: {str(path)!r} must end in {' or '.join(suffixes)}")
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f"{field}: {str(parent)!r} is a file, expected a directory")
            break
    return path


def output_dir(path, field):
    """Check that ``path`` can be a directory (it is not an existing file)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise InputError(f"{field}: {str(path)!r} is a file, expected a directory")
    return output_file(path / "x", field).parent


def _finite(obj):
    """JSON cannot carry NaN or inf; refuse to print them rather than emit invalid JSON."""
    if isinstance(obj, float) and not math.isfinite(obj):
        raise ValueError(f"refusing to print a non-finite number ({obj})")
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def emit(args, payload, text):
    """Print ``payload`` as one JSON object with ``--json``, else the human ``text``."""
    if getattr(args, "json", False):
        print(json.dumps(_finite(payload)))
    else:
        print(text)


#: numpy 2 shows a scalar as ``np.float64(0.5)``; people read the number.
_NUMPY_SCALAR = re.compile(r"np\.(?:float|int|uint)\d+\(([^()]*)\)")


def error_text(err) -> str:
    """The one-line message of ``err``, numbers shown as numbers."""
    return _NUMPY_SCALAR.sub(r"\1", str(err)).replace("\n", " ")


def run(handler, args):
    """Call a subcommand handler; turn input errors into one line on stderr and exit code 2."""
    try:
        code = handler(args)
    except (InputError, GraphInputError, FileNotFoundError, IsADirectoryError,
            NotADirectoryError) as err:
        message = error_text(err)
        if getattr(args, "json", False):
            print(json.dumps({"error": message}))
        print(f"ctr: error: {message}", file=sys.stderr)
        return 2
    return 0 if code is None else code
