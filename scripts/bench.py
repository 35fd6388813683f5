"""Collect the benchmark figures of every package into one report (see scripts/bench)."""
import argparse
import importlib
import json
import platform
import sys
import time

BENCH_MODULES = ("ctr_tools.bench.mechanics", "ctr_tools.bench.estimation",
                 "ctr_tools.bench.control", "ctr_tools.bench.ctr3d", "ctr_bringup.graph_bench",
                 "ctr_bringup.split_bench", "ctr_bringup.viewer_bench")
#: Modules whose run() compares against the peer pyctr when given its checkout (--pyctr).
PYCTR_MODULES = ("ctr_tools.bench.ctr3d",)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="scripts/bench", description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--quick", action="store_true", help="fewer repeats and smaller sizes")
    parser.add_argument("--only", action="append", default=None,
                        help="run only this module (e.g. ctr_tools.bench.mechanics); repeatable")
    parser.add_argument("--pyctr", metavar="DIR", default=None,
                        help="a local checkout of IRP-TU-BS/pyctr: also measure ctr3d against it "
                             "(installed into a scratch venv outside the project)")
    args = parser.parse_args(argv)
    figures = {"python": platform.python_version(), "machine": platform.machine(),
               "quick": args.quick}
    for name in args.only or BENCH_MODULES:
        module = importlib.import_module(name)
        start = time.perf_counter()
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        extra = {"pyctr_dir": args.pyctr} if args.pyctr and name in PYCTR_MODULES else {}
        figures.update(module.run(quick=args.quick, **extra))
        figures[f"{name}_wall_s"] = time.perf_counter() - start
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key:40s} {value:.6g}" if isinstance(value, float) else f"{key:40s} {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
