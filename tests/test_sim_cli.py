"""``ctr rod``, ``ctr contact`` and ``ctr demo`` as a user types them."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from ctr_sim.robot import Robot
from ctr_sim.rod import solve_rod
from ctr_sim.tube import inner_tube
from ctr_tools.cli import main

TUBE_FILE = Path(__file__).resolve().parents[1] / "ctr_sim/ctr_sim/data/tubes/ctr_inner.yaml"


def run_json(capsys, argv):
    code = main(argv)
    return code, json.loads(capsys.readouterr().out)


def test_rod_json(capsys):
    code, out = run_json(capsys, ["rod", str(TUBE_FILE), "--fx", "0.005", "--fy", "-0.002",
                                  "--mt", "1e-4", "--json"])
    expected = solve_rod(inner_tube(), 0.005, -0.002, 1e-4)
    assert code == 0 and out["converged"] is True and out["iterations"] >= 1
    assert [out["tip"][k] for k in ("x", "y", "theta")] == pytest.approx(list(expected.tip))
    assert out["base_moment"] == pytest.approx(float(expected.base_moment))


def test_contact_json(capsys):
    code, out = run_json(capsys, ["contact", "ctr_inner", "--q1", "0.01", "--q2", "0.1",
                                  "--q3", "0.025", "--wall-x", "0.0300", "--ke", "500",
                                  "--json"])
    expected = Robot(inner_tube()).solve_contact(0.01, 0.1, 0.025, 0.0300, 500.0)
    assert code == 0 and out["converged"] and out["in_contact"]
    assert out["force"] == pytest.approx(expected.force)
    assert [out["tip"][k] for k in ("X", "Y", "theta")] == pytest.approx(list(expected.tip))


def test_bad_input_exit_code_and_message(capsys):
    code = main(["contact", "ctr_inner", "--q1", "0.01", "--q2", "0", "--q3", "0.05",
                 "--wall-x", "0.03", "--ke", "5"])
    err = capsys.readouterr().err
    assert code == 2 and "q3" in err and "0.027" in err
    code = main(["rod", "missing.yaml", "--fx", "1"])
    assert code == 2 and "missing.yaml" in capsys.readouterr().err


def test_human_text_shows_readable_units(capsys):
    assert main(["rod", "ctr_inner", "--fy", "0.001"]) == 0
    assert "mm" in capsys.readouterr().out


def test_demo_writes_a_plot(capsys, tmp_path):
    code, out = run_json(capsys, ["demo", "--out", str(tmp_path), "--json"])
    assert Path(out["plot"]).stat().st_size > 10_000
    assert out["contacts"]["5e+06"]["in_contact"]


def test_console_script_is_installed():
    ctr = Path(sys.executable).with_name("ctr")
    result = subprocess.run([str(ctr), "rod", "ctr_inner", "--json"], capture_output=True,
                            text=True, timeout=120, check=True)
    assert json.loads(result.stdout)["tip"]["theta"] == pytest.approx(1.0)
