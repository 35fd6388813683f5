"""The ``ctr`` command. Each verb module registers its subcommands; heavy imports happen inside."""
import importlib
import sys

from ctr_tools.cli_util import Parser, run

# Modules exposing ``register(subparsers)``; handlers via ``parser.set_defaults(func=...)``.
SUBCOMMAND_MODULES = (
    "ctr_tools.mechanics_cli",  # rod, contact, demo
    "ctr_tools.prb_cli",        # prb fit, prb estimate
    "ctr_tools.sim_cli",        # sim run, sim list, reproduce
    "ctr_tools.launch_cli",     # launch
    "ctr_tools.graph_cli",      # topic, bag
    "ctr_tools.ctr3d_cli",      # ctr3d
    "ctr_tools.study_cli",      # study tracker
    "ctr_tools.fuzz_cli",       # fuzz
)


def build_parser():
    parser = Parser(
        prog="ctr", description="Model, sense and control a planar concentric-tube robot.")
    # every subparser is a Parser too (add_subparsers takes the class of its parser)
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND",
                                       parser_class=Parser)
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    return run(args.func, args)


if __name__ == "__main__":
    sys.exit(main())
