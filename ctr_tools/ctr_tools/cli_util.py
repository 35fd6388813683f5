"""Shared plumbing for the ``ctr`` subcommands: JSON or human output and clean input errors."""
import json
import math
import sys

from ctr_graph.errors import GraphInputError
from ctr_sim.validate import InputError


def add_json_flag(parser):
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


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


def run(handler, args):
    """Call a subcommand handler; turn input errors into one line on stderr and exit code 2."""
    try:
        code = handler(args)
    except (InputError, GraphInputError, FileNotFoundError) as err:
        if getattr(args, "json", False):
            print(json.dumps({"error": str(err)}))
        print(f"ctr: error: {err}", file=sys.stderr)
        return 2
    return 0 if code is None else code
