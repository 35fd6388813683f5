"""The ``ctr`` command. Each package registers its own subcommands; heavy imports happen inside them."""
import argparse
import importlib
import sys

from ctr_sim.cli_util import run

# Modules exposing ``register(subparsers)``; each handler is set with ``parser.set_defaults(func=...)``.
SUBCOMMAND_MODULES = (
    "ctr_sim.cli",             # rod, contact, demo
    "ctr_estimator.cli",       # prb fit, prb estimate
    "ctr_controller.sim_cli",  # sim run, reproduce
    "ctr_controller.graph_cli",  # launch, bag, topic
)


def build_parser():
    parser = argparse.ArgumentParser(
        prog="ctr", description="Model, sense and control a planar concentric-tube robot.")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv=None):
    args = build_parser().parse_args(argv)
    return run(args.func, args)


if __name__ == "__main__":
    sys.exit(main())
