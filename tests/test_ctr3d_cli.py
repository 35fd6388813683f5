"""``ctr ctr3d``: JSON output, negative list values, one-line errors with exit 2, the plot."""
import argparse
import json
import re

import numpy as np
import pytest

from ctr_sim.ctr3d import solve_ctr3d
from ctr_sim.ctr3d_robot import load_robot
from ctr_tools import ctr3d_cli
from ctr_tools.cli_util import run


def ctr(argv):
    parser = argparse.ArgumentParser(prog="ctr")
    ctr3d_cli.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return run(args.func, args)


def test_json_matches_the_library(capsys):
    code = ctr(["ctr3d", "two_tube", "--alpha", "-0.5,2", "--beta", "-2e-2,-5e-3",
                "--wrench", "0.01,-2e-3,0,0,0,1e-5", "--points", "5", "--json"])
    payload = json.loads(capsys.readouterr().out)
    expected = solve_ctr3d(load_robot("two_tube"), [-0.5, 2], [-0.02, -0.005],
                           [0.01, -2e-3, 0, 0, 0, 1e-5])
    assert code == 0 and payload["converged"] and payload["stable"]
    assert np.allclose(payload["tip"]["position"], expected.tip_position, atol=1e-15)
    assert np.allclose(payload["tip"]["quaternion"], expected.tip_quaternion, atol=1e-15)
    assert np.allclose(payload["twist"], expected.twist) and len(payload["base_wrench"]) == 6
    assert len(payload["shape"]["s"]) == 5 and payload["shape"]["tubes"][0] == 2


@pytest.mark.parametrize("argv, field", [
    (["--alpha", "0", "--beta", "0,0"], "--alpha"),
    (["--alpha", "0,x", "--beta", "0,0"], "--alpha"),
    (["--alpha", "0,0", "--beta", "-0.1,0"], "beta\\[0\\]"),
    (["--alpha", "0,0", "--beta", "0,0", "--wrench", "1,2"], "--wrench"),
    (["--alpha", "0,0", "--beta", "0,0", "--wrench", "0,0,0,0,0,nan"], "--wrench"),
    (["--alpha", "0,0", "--beta", "0,0", "--points", "1"], "--points"),
])
def test_bad_input_is_one_line_naming_the_field(capsys, argv, field):
    assert ctr(["ctr3d", "two_tube"] + argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert re.search(field, err)


def test_plot_is_written(tmp_path, capsys):
    path = tmp_path / "shape.png"
    assert ctr(["ctr3d", "three_tube", "--alpha", "0,1,0", "--beta", "-0.03,-0.02,-0.01",
                "--plot", str(path)]) == 0
    assert path.stat().st_size > 10_000 and "stable branch" in capsys.readouterr().out


def test_the_ctr_command_has_the_verb():
    from ctr_tools.cli import SUBCOMMAND_MODULES

    assert "ctr_tools.ctr3d_cli" in SUBCOMMAND_MODULES
