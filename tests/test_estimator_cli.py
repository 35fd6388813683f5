"""ctr prb fit / ctr prb estimate: JSON outputs, the model file, CSV batches and input errors."""
import json

import numpy as np
import pytest

from ctr_estimator.prb_io import load_prb
from ctr_sim.robot import exposed_steps
from ctr_sim.rod import solve_rod
from ctr_sim.tube import inner_tube
from ctr_tools.cli import main

TUBE_YAML = """length: 0.027
youngs_modulus: 71.0e9
outer_diameter: 0.406e-3
inner_diameter: 0.203e-3
radius_of_curvature: 0.027
"""
GRID = ["--forces", "0:0.0075:4", "--angles", "8", "--moments", "0:0.0002:4"]


@pytest.fixture
def tube_file(tmp_path):
    path = tmp_path / "tube.yaml"
    path.write_text(TUBE_YAML)
    return path


def _json(capsys, argv):
    code = main(argv)
    out = capsys.readouterr().out
    return code, json.loads(out.strip().splitlines()[-1])


def test_fit_writes_model_and_prints_json(tmp_path, tube_file, capsys):
    out = tmp_path / "prb.yaml"
    code, payload = _json(capsys, ["prb", "fit", str(tube_file), "--dof", "6", *GRID, "-o",
                                   str(out), "--json"])
    assert code == 0
    assert len(payload["k"]) == 6 and set(payload["errors"]) == {
        "e_px", "e_py", "e_ptheta", "e_fx", "e_fy", "e_m"}
    model = load_prb(out)
    np.testing.assert_allclose(model.stiffness, payload["k"])
    assert model.tube == inner_tube().__class__.from_dict(
        {"length": 0.027, "youngs_modulus": 71.0e9, "outer_diameter": 0.406e-3,
         "inner_diameter": 0.203e-3, "radius_of_curvature": 0.027})


def test_variable_length_fit_and_estimate(tmp_path, tube_file, capsys):
    out = tmp_path / "vl.yaml"
    code, payload = _json(capsys, ["prb", "fit", str(tube_file), "--dof", "10", *GRID,
                                   "--lengths", "0.012:0.027:4", "-o", str(out), "--json"])
    assert code == 0 and payload["power_law"]["k2"]["sigma"] == pytest.approx(1.0, abs=0.02)
    tube = inner_tube()
    q3 = 0.02
    wrench = (2e-3, 3e-3, 0.0)
    exposed = tube.exposed(q3)
    # the pose the robot's own grid rule gives, so that the continuum inverse is exact
    loaded = solve_rod(exposed, *wrench, xtol=1e-15,
                       steps=exposed_steps(tube, exposed, np.hypot(*wrench[:2]), wrench[2]))
    unloaded = solve_rod(exposed, steps=exposed_steps(tube, exposed))
    deflection = loaded.tip - unloaded.tip
    code, result = _json(capsys, ["prb", "estimate", str(out), "--q3", str(q3),
                                  f"--dx={float(deflection[0])!r}",
                                  f"--dy={float(deflection[1])!r}",
                                  "--dtheta", repr(float(deflection[2])), "--method", "continuum",
                                  "--json"])
    assert code == 0
    np.testing.assert_allclose([result["fx"], result["fy"], result["m"]], wrench, atol=1e-8)


def test_estimate_single_and_csv(tmp_path, tube_file, capsys):
    out = tmp_path / "prb.yaml"
    main(["prb", "fit", str(tube_file), "--dof", "8", *GRID, "-o", str(out), "--json"])
    capsys.readouterr()
    code, single = _json(capsys, ["prb", "estimate", str(out), "--dx", "-1e-4", "--dy", "2e-4",
                                  "--dtheta", "-0.01", "--json"])
    assert code == 0 and set(single) == {"fx", "fy", "m"}
    csv = tmp_path / "d.csv"
    csv.write_text("dx,dy,dtheta\n-1e-4,2e-4,-0.01\n0,0,0\n1e-5,-2e-5,0.001\n")
    code, batch = _json(capsys, ["prb", "estimate", str(out), "--deflections", str(csv),
                                 "--json"])
    assert code == 0 and len(batch["estimates"]) == 3
    assert batch["estimates"][0] == pytest.approx(single)
    assert batch["estimates"][1] == pytest.approx({"fx": 0.0, "fy": 0.0, "m": 0.0}, abs=1e-12)


@pytest.mark.parametrize("argv, field", [
    (["--dof", "0"], "dof"),
    (["--dof", "3", "--forces", "1:2"], "forces"),
    (["--dof", "3", "--angles", "0"], "angles"),
    (["--dof", "3", "--segments", "0.01,0.01,0.01"], "segment_lengths"),
    (["--dof", "3", "--lengths", "0.02"], "lengths"),
])
def test_fit_errors_name_the_field(tmp_path, tube_file, capsys, argv, field):
    code = main(["prb", "fit", str(tube_file), *argv, "-o", str(tmp_path / "x.yaml"), "--json"])
    assert code == 2
    assert field in json.loads(capsys.readouterr().out)["error"]


def test_estimate_errors_name_the_field(tmp_path, tube_file, capsys):
    out = tmp_path / "prb.yaml"
    main(["prb", "fit", str(tube_file), "--dof", "4", *GRID, "-o", str(out), "--json"])
    capsys.readouterr()
    code = main(["prb", "estimate", str(out), "--dx", "0", "--json"])
    assert code == 2 and "--dtheta" in json.loads(capsys.readouterr().out)["error"]
    code = main(["prb", "estimate", str(out), "--dx", "0", "--dy", "0", "--dtheta", "0",
                 "--q3", "0.01", "--json"])
    assert code == 2 and "q3" in json.loads(capsys.readouterr().out)["error"]
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,z\n1,2,3\n")
    code = main(["prb", "estimate", str(out), "--deflections", str(bad), "--json"])
    assert code == 2 and "dx,dy,dtheta" in json.loads(capsys.readouterr().out)["error"]
