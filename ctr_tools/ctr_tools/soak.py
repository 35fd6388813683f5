"""Soak test of the real-time graph: memory growth per node and missed cycles over a long run.

``scripts/soak --minutes 10 [--scenario NAME] [--out DIR] [--compose loop]`` runs
``scripts/launch.py SCENARIO --duration 60*MINUTES --run-dir DIR/run --json`` (``--compose``
passed on), reads the node pids from ``DIR/run/pids.json``
and samples each node's resident memory (``VmRSS`` of ``/proc/PID/status``) every
``--interval`` s. It writes ``DIR/soak.json`` (and prints it with ``--json``) and
``DIR/soak.png`` (RSS against time per node).

Per node: RSS at the first and last sample, its maximum, the growth between the first sample
after the warm-up (the first ``WARM_UP_FRACTION`` of the run, at most ``WARM_UP_MAX_S``) and the
last, and the least-squares slope over the samples after the warm-up (MiB/min). A pid that
changes (a respawned node) starts a new series. Missed cycles, rate and latency come from the
launcher's ``--json`` summary (``timing``). Not part of CI: it takes the minutes it is given.
"""
import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ctr_bringup.parameters import COMPOSITIONS
from ctr_sim.validate import InputError

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = ROOT / "scripts" / "launch.py"
MIB = 1024.0 * 1024.0
WARM_UP_FRACTION = 0.2
WARM_UP_MAX_S = 60.0
START_GRACE_S = 120.0       # launcher start-up (parameter files, discovery) and shutdown
STOP_GRACE_S = 30.0


def rss_bytes(pid):
    """Resident set size of process ``pid`` in bytes (None when it is gone)."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    for line in text.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024   # kB
    return None


def read_pids(run_dir):
    """{process name: pid} from the launcher's run_dir/pids.json ({} before it exists)."""
    try:
        return {str(k): int(v) for k, v in json.loads((run_dir / "pids.json").read_text())
                .items()}
    except (FileNotFoundError, json.JSONDecodeError, ValueError, AttributeError):
        return {}


def node_growth(samples, warm_up_s):
    """RSS figures of one node from its samples [(t s, pid, rss bytes)] (one pid's series)."""
    times = np.array([s[0] for s in samples])
    rss = np.array([s[2] for s in samples]) / MIB
    settled = times >= times[0] + warm_up_s
    if settled.sum() < 2:
        settled = np.ones(times.shape, bool)
    slope = None
    if settled.sum() >= 2 and np.ptp(times[settled]) > 0.0:
        slope = float(np.polyfit(times[settled] / 60.0, rss[settled], 1)[0])
    first = int(np.argmax(settled))
    return {"pid": samples[-1][1], "samples": len(samples), "rss_start_mib": float(rss[0]),
            "rss_settled_mib": float(rss[first]), "rss_end_mib": float(rss[-1]),
            "rss_max_mib": float(rss.max()), "growth_mib": float(rss[-1] - rss[first]),
            "slope_mib_per_min": slope, "span_s": float(times[-1] - times[first])}


def summarize(series, warm_up_s):
    """{node: figures} from {node: [(t, pid, rss)]}; a respawned node's later pids as name#2."""
    nodes = {}
    for name, samples in series.items():
        runs, current = [], []
        for sample in samples:
            if current and sample[1] != current[-1][1]:
                runs.append(current)
                current = []
            current.append(sample)
        runs.append(current)
        for i, run in enumerate(r for r in runs if r):
            nodes[name if i == 0 else f"{name}#{i + 1}"] = node_growth(run, warm_up_s)
    return nodes


def plot(series, path, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 5))
    for name, samples in sorted(series.items()):
        ax.plot([s[0] / 60.0 for s in samples], [s[2] / MIB for s in samples], label=name)
    ax.set(xlabel="time since launch (min)", ylabel="RSS (MiB)", title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _launcher_summary(path):
    """The launcher's --json object (its last JSON line on stdout), or None."""
    for line in reversed(path.read_text(errors="replace").splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                return json.loads(line)
            except json.JSONDecodeError:
                continue
    return None


def _sample_until_done(launcher, run_dir, seconds, interval, progress):
    """Sample RSS of every process in pids.json (and the launcher while the simulator runs)
    until the launcher ends."""
    series = {}
    started = time.monotonic()
    deadline = started + seconds + START_GRACE_S
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=int(seconds), desc="soak", unit="s", mininterval=1.0)
    try:
        while launcher.poll() is None:
            now = time.monotonic() - started
            pids = read_pids(run_dir)
            if "simulator" in pids and rss_bytes(pids["simulator"]) is not None:
                # while the graph runs: the launcher's own evaluation afterwards is no leak
                pids["launcher"] = launcher.pid
            for name, pid in pids.items():
                rss = rss_bytes(pid)
                if rss is not None:
                    series.setdefault(name, []).append((now, pid, rss))
            if bar is not None:
                bar.update(min(int(now), int(seconds)) - bar.n)
            if time.monotonic() > deadline:
                launcher.send_signal(2)   # SIGINT: the launcher stops its nodes and reports
                break
            time.sleep(interval)
        launcher.wait(timeout=STOP_GRACE_S)
    except subprocess.TimeoutExpired:
        launcher.kill()
        launcher.wait()
    finally:
        if bar is not None:
            bar.close()
    return series


def soak(minutes, scenario, out, interval=2.0, progress=True, extra_args=()):
    """Run the graph for ``minutes`` and return the soak report (writes out/soak.json, .png)."""
    seconds = minutes * 60.0
    run_dir = out / "run"
    run_dir.mkdir(parents=True, exist_ok=True)
    stdout_path, stderr_path = out / "launch.json", out / "launch.log"
    argv = [sys.executable, str(LAUNCH), scenario, "--duration", f"{seconds:g}", "--run-dir",
            str(run_dir), "--json", *extra_args]
    with open(stdout_path, "w") as stdout, open(stderr_path, "w") as stderr:
        launcher = subprocess.Popen(argv, stdout=stdout, stderr=stderr, stdin=subprocess.DEVNULL)
        try:
            series = _sample_until_done(launcher, run_dir, seconds, interval, progress)
        finally:
            if launcher.poll() is None:
                launcher.kill()
                launcher.wait()
    summary = _launcher_summary(stdout_path) or {}
    timing = summary.get("timing") or {}
    warm_up = min(WARM_UP_FRACTION * seconds, WARM_UP_MAX_S)
    report = {
        "scenario": scenario, "minutes": minutes, "interval_s": interval,
        "warm_up_s": warm_up, "launcher_exit_code": launcher.returncode,
        "completed": summary.get("completed"),
        "rate_ok": summary.get("rate_ok"), "ticks": summary.get("steps"),
        "missed_cycles": timing.get("missed_cycles"), "late": timing.get("late"),
        "rate_hz": timing.get("rate"), "rate_requested_hz": timing.get("rate_requested"),
        "latency_p99_s": timing.get("latency_p99"), "latency_max_s": timing.get("latency_max"),
        "deaths": summary.get("deaths"), "nodes": summarize(series, warm_up),
        "launcher_log": str(stderr_path), "launcher_json": str(stdout_path),
        "plot": str(out / "soak.png")}
    plot(series, out / "soak.png", f"soak: {scenario}, {minutes:g} min, missed cycles "
         f"{report['missed_cycles']}")
    (out / "soak.json").write_text(json.dumps(report, indent=1) + "\n")
    return report


def _human(report):
    lines = [f"soak {report['scenario']} {report['minutes']:g} min: launcher exit "
             f"{report['launcher_exit_code']}, completed {report['completed']}, missed cycles "
             f"{report['missed_cycles']} of {report['ticks']}, rate {report['rate_hz']} Hz "
             f"(rate_ok {report['rate_ok']})"]
    for name, node in report["nodes"].items():
        slope = node["slope_mib_per_min"]
        lines.append(f"  {name:12s} RSS {node['rss_settled_mib']:7.1f} -> "
                     f"{node['rss_end_mib']:7.1f} MiB ({node['growth_mib']:+.2f} MiB, "
                     f"{'n/a' if slope is None else f'{slope:+.3f}'} MiB/min)")
    lines.append(f"  wrote {report['plot']}")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="scripts/soak", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0, help="run time (default 10)")
    parser.add_argument("--scenario", default="case1-soft-a",
                        help="shipped scenario name or YAML path (default case1-soft-a)")
    parser.add_argument("--out", default="out/soak", help="output directory (default out/soak)")
    parser.add_argument("--interval", type=float, default=2.0,
                        help="RSS sampling period in s (default 2)")
    parser.add_argument("--record", action="store_true",
                        help="record a bag as well (DIR/bag), as a real session would")
    parser.add_argument("--compose", choices=tuple(COMPOSITIONS), default=None,
                        help="run the nodes composed as ctr launch --compose does")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--json", action="store_true", help="print the report as JSON")
    args = parser.parse_args(argv)
    try:
        for name in ("minutes", "interval"):
            value = getattr(args, name)
            if not (math.isfinite(value) and value > 0.0):
                raise InputError(f"--{name}: expected a number > 0, got {value!r}")
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise InputError(f"--out: {str(out)!r} is a file, expected a directory")
        if args.record and (out / "bag").exists():
            raise InputError(f"--record: {str(out / 'bag')!r} exists; give a new --out")
    except InputError as err:
        print(f"soak: error: {err}", file=sys.stderr)
        return 2
    extra = (("--record", str(out / "bag")) if args.record else ()) + \
        (("--compose", args.compose) if args.compose else ())
    report = soak(args.minutes, args.scenario, out, args.interval, not args.no_progress, extra)
    print(json.dumps(report) if args.json else _human(report))
    return 0 if report["launcher_exit_code"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
