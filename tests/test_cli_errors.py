"""Clean errors everywhere in the ``ctr`` command (issue 9, items 7, 8, 9, 12).

Negative numbers in scientific notation parse in every subcommand; shipped tube names work where
a tube is taken; a bad input of any kind is one line naming the problem, exit code 2, no
traceback and nothing half-written; the launcher checks its run before any node starts. The
command runs as a process, as a user types it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np
import pytest

from ctr_sim.validate import InputError
from ctr_tools.cli import build_parser
from ctr_tools.cli_util import run


def ctr(*args, cwd=None, timeout=120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "ctr_tools.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, cwd=cwd,
                          stdin=subprocess.DEVNULL)


def one_line_error(done, *fragments) -> str:
    """The single stderr line of a refused command; checks exit code 2 and the fragments."""
    assert done.returncode == 2, (done.returncode, done.stdout, done.stderr)
    assert "Traceback" not in done.stderr, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


# ---------------------------------------------------------------------------- item 7
@pytest.mark.parametrize("argv, expected", [
    (["rod", "ctr_inner", "--fx", "0.005", "--fy", "-2e-3", "--mt", "-1e-4"],
     {"fx": 0.005, "fy": -2e-3, "mt": -1e-4}),
    (["contact", "ctr_inner", "--q1", "0.01", "--q2", "-2e-1", "--q3", "0.02", "--wall-x",
      "1E-2", "--ke", "5"], {"q2": -0.2, "wall_x": 0.01}),
    (["prb", "fit", "ctr_inner", "--dof", "3", "--forces", "-1e-3:0.0075:11", "-o", "m.yaml"],
     {"forces": "-1e-3:0.0075:11"}),
    (["prb", "estimate", "ctr_inner_30dof", "--dx", "-1e-4", "--dy", "-.5", "--dtheta", "-2E+0"],
     {"dx": -1e-4, "dy": -0.5, "dtheta": -2.0}),
    (["sim", "run", "case1-soft-a", "--out", "o", "--duration", "-1e-3"], {"duration": -1e-3}),
    (["bag", "plot", "b", "--settle-time", "-1e-2"], {"settle_time": -1e-2}),
    (["launch", "case1-soft-a", "--duration", "-5e-1"], {"duration": -0.5}),
])
def test_negative_numbers_in_any_notation_parse_everywhere(argv, expected):
    args = build_parser().parse_args(argv)
    for name, value in expected.items():
        assert getattr(args, name) == value


@pytest.mark.parametrize("argv, option", [
    (["rod", "ctr_inner", "--fx", "-inf"], "--fx"),
    (["rod", "ctr_inner", "--fy", "nan"], "--fy"),
    (["contact", "ctr_inner", "--q1", "0.01", "--q2", "-Infinity", "--q3", "0.02", "--wall-x",
      "0.03", "--ke", "5"], "--q2"),
])
def test_non_finite_numbers_are_refused_in_one_line(argv, option):
    line = one_line_error(ctr(*argv), option, "expected a finite number")
    assert line.startswith("ctr ")


# ---------------------------------------------------------------------------- item 8
def test_prb_fit_takes_a_shipped_tube_name(tmp_path):
    out = tmp_path / "out" / "prb2.yaml"
    done = ctr("prb", "fit", "ctr_inner", "--dof", "2", "--forces", "0:0.002:2", "--angles", "4",
               "--moments", "0:0.0001:2", "-o", out, "--json")
    assert done.returncode == 0, done.stderr
    from ctr_estimator.prb_io import load_prb

    model = load_prb(out)
    assert model.dof == 2 and model.tube.length == pytest.approx(0.027)


# ---------------------------------------------------------------------------- item 9
@pytest.fixture
def junk(tmp_path):
    """A directory, a non-UTF-8 file, a binary file that is UTF-8 and a file."""
    (tmp_path / "dir").mkdir()
    (tmp_path / "latin1.yaml").write_bytes("length: 0.027 # \xb5m\n".encode("latin-1"))
    (tmp_path / "binary.yaml").write_bytes(b"\x00\x01\x02\x7f" * 8)
    (tmp_path / "file").write_text("x\n")
    return tmp_path


@pytest.mark.parametrize("argv, fragments", [
    (["rod", "dir"], ["dir", "is a directory, expected a YAML file"]),
    (["contact", "latin1.yaml", "--q1", "0.01", "--q2", "0", "--q3", "0.02", "--wall-x", "0.03",
      "--ke", "5"], ["latin1.yaml", "not a YAML text file"]),
    (["rod", "binary.yaml"], ["binary.yaml", "not valid YAML"]),
    (["prb", "estimate", "dir", "--dx", "0", "--dy", "0", "--dtheta", "0"], ["is a directory"]),
    (["prb", "fit", "dir", "--dof", "2", "-o", "m.yaml"], ["dir", "is a directory"]),
    (["launch", "dir"], ["dir", "is a directory"]),
    (["launch", "binary.yaml"], ["binary.yaml", "not valid YAML"]),
    (["launch", "case1-soft-a", "--run-dir", "file"], ["--run-dir", "'file' is a file"]),
    (["launch", "case1-soft-a", "--record", "file/bag"], ["--record", "'file' is a file"]),
    (["sim", "run", "case1-soft-a", "--out", "file"], ["--out", "'file' is a file"]),
    (["demo", "--out", "file"], ["--out", "'file' is a file"]),
])
def test_bad_paths_and_files_are_one_line(junk, argv, fragments):
    one_line_error(ctr(*argv, cwd=junk), *fragments)


@pytest.mark.parametrize("output", ["dir", "dir/", "file/prb.yaml", "prb.txt"])
def test_prb_fit_refuses_its_output_before_the_fit(junk, output):
    """A fit over 100 loads takes many seconds; the refusal must come before it."""
    started = time.monotonic()
    done = ctr("prb", "fit", "ctr_inner", "--dof", "20", "--forces", "0:0.0075:10", "--angles",
               "10", "--moments", "0:0.0002:2", "-o", output, cwd=junk)
    one_line_error(done, "-o/--output")
    assert time.monotonic() - started < 30
    assert sorted(p.name for p in junk.iterdir()) == ["binary.yaml", "dir", "file",
                                                       "latin1.yaml"]
    assert not any((junk / "dir").iterdir())


def test_values_print_as_numbers_not_numpy_reprs(capsys):
    def handler(_args):
        raise InputError(f"q3: expected a number in [0.01, 0.027] m, got {np.float64(0.5)!r}")

    assert run(handler, argparse.Namespace(json=True)) == 2
    captured = capsys.readouterr()
    assert json.loads(captured.out)["error"].endswith("got 0.5")
    assert captured.err == "ctr: error: q3: expected a number in [0.01, 0.027] m, got 0.5\n"


# ---------------------------------------------------------------------------- item 12
def test_launch_refuses_an_out_of_range_duration_before_any_node_starts(tmp_path):
    run_dir = tmp_path / "run"
    done = ctr("launch", "case1-soft-a", "--duration", "1e9", "--run-dir", run_dir, "--json")
    line = one_line_error(done, "--duration", "simulator parameter duration",
                          "[0.0, 1000000.0] s", "got 1000000000.0")
    assert "[simulator]" not in done.stdout + done.stderr  # no node said anything
    assert json.loads(done.stdout)["error"] in line
    assert not any(run_dir.glob("*.params.yaml"))  # nothing was prepared to start


def test_launch_script_uses_the_same_checks(tmp_path):
    from ctr_tools.launch_cli import main

    with pytest.raises(SystemExit) as exit_info:
        main(["case1-soft-a", "--duration", "-inf"])
    assert exit_info.value.code == 2
    assert main(["case1-soft-a", "--duration", "2e6", "--run-dir", str(tmp_path)]) == 2
