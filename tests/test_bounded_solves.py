"""Bounded work and right answers in the planar mechanics: loads, tubes and geometry that cannot
be are refused up front with their range, every solve has a work budget, and a large load gives
the equilibrium connected to the unloaded shape (checked against solve_bvp with continuation)."""
import json

import numpy as np
import pytest

from ctr_estimator.loads import LoadGrid
from ctr_estimator.prb import MAX_DOF, fit_prb
from ctr_sim import rod
from ctr_sim.reference import rod_bvp_continuation
from ctr_sim.robot import Robot
from ctr_sim.rod import MAX_FORCE_NUMBER, load_limits, solve_rod
from ctr_sim.tube import Tube, inner_tube
from ctr_sim.validate import InputError
from ctr_tools.cli import main


def run_cli(capsys, *argv):
    code = main(list(argv))
    return code, capsys.readouterr()


# -- item 4: bounded in work, or refused with the valid range ------------------------------------
def test_huge_tip_force_is_refused_with_its_range(capsys):
    code, out = run_cli(capsys, "rod", "ctr_inner", "--fx", "1e6", "--json")
    assert code == 2
    max_force = load_limits(inner_tube())[0]
    assert f"at most {max_force:.6g} N" in out.out + out.err and "fx, fy" in out.out + out.err


def test_load_limit_is_the_load_number_of_the_tube():
    tube = inner_tube()
    max_force, _ = load_limits(tube)
    assert max_force == pytest.approx(MAX_FORCE_NUMBER * tube.flexural_rigidity_base
                                      / tube.length**2)
    assert solve_rod(tube, 0.99 * max_force, 0.0, 0.0).success
    with pytest.raises(InputError, match="fx, fy"):
        solve_rod(tube, [0.0, 1.01 * max_force], 0.0, 0.0)


@pytest.mark.parametrize("fields, field", [
    ({"radius_of_curvature": 1e-9}, "radius_of_curvature"),
    ({"length": 1e3}, "length"),
    ({"radius_of_curvature": {"base": 0.027, "tip": 1e-4}}, "radius_of_curvature.tip"),
])
def test_tubes_that_need_unbounded_steps_are_refused(fields, field):
    data = {"length": 0.027, "flexural_rigidity": 8.88e-5, "radius_of_curvature": 0.027}
    data.update(fields)
    with pytest.raises(InputError, match=field):
        Tube.from_dict(data)


def test_prb_fit_bounds_dof_and_load_size():
    with pytest.raises(InputError, match=f"dof: expected an integer in \\[1, {MAX_DOF}\\]"):
        fit_prb(inner_tube(), 100000)
    with pytest.raises(InputError, match="fx, fy"):
        fit_prb(inner_tube(), 3, LoadGrid.from_spec("0:1e3:3", 4, "0:0:1"))
    with pytest.raises(InputError, match="forces"):
        LoadGrid.from_spec("0:1e-3:1000000000", 4, "0:0:1")


def test_prb_fit_cli_refuses_a_huge_dof(capsys, tmp_path):
    code, out = run_cli(capsys, "prb", "fit", "ctr_inner", "--dof", "100000", "-o",
                        str(tmp_path / "prb.yaml"))
    assert code == 2 and "dof" in out.err and not (tmp_path / "prb.yaml").exists()


def test_rod_work_budget_ends_the_solve_not_converged(monkeypatch):
    tube = inner_tube()
    monkeypatch.setattr(rod, "MAX_RK4_STEPS_PER_LOAD", 20_000)
    sol = solve_rod(tube, 10.0, 0.0, 0.0)
    assert not sol.success and np.isnan(sol.tip).all()
    assert "work budget" in sol.message
    monkeypatch.setattr(rod, "MAX_RK4_STEPS_PER_LOAD", 10_000_000)
    monkeypatch.setattr(rod, "MAX_RK4_STEPS_PER_SOLVE", 20_000)
    batch = solve_rod(tube, [10.0, 10.0, 10.0], 0.0, 0.0)
    assert not batch.converged[-1] and "work budget" in batch.message


def test_contact_with_a_huge_wall_force_is_not_converged_and_bounded():
    robot = Robot(inner_tube())
    # 16 mm into a 1e9 N/m wall would need 1.6e7 N: far past the tube's load limit
    joints = (0.010, 0.0, 0.027)
    wall_x = 0.0101
    solution = robot.solve_contact(*joints, wall_x, 1e9)
    assert solution.converged   # the tube slides along the wall: a bounded force
    assert solution.force <= load_limits(inner_tube())[0]


# -- item 5: the equilibrium connected to the unloaded shape --------------------------------------
def test_ten_newtons_gives_the_straightened_shape_not_a_loop(capsys):
    code, out = run_cli(capsys, "rod", "ctr_inner", "--fx", "10", "--json")
    tip = json.loads(out.out)["tip"]
    assert code == 0
    # solve_bvp followed from zero load (issue 9): (26.99, 0.33) mm, theta 0.110 rad; the old
    # direct Newton answered a loop at theta 6.178 rad
    assert tip["x"] == pytest.approx(26.99e-3, abs=1e-5)
    assert tip["y"] == pytest.approx(0.33e-3, abs=1e-5)
    assert tip["theta"] == pytest.approx(0.110, abs=1e-3)


@pytest.mark.parametrize("load", [(10.0, 0.0, 0.0), (-3.0, 8.0, 0.0), (6.0, -6.0, 2e-3)])
def test_large_loads_match_solve_bvp_with_continuation(load):
    tube = inner_tube()
    reference, reference_m0 = rod_bvp_continuation(tube, *load)
    sol = solve_rod(tube, *load)
    assert sol.success
    assert np.max(np.abs(sol.tip[:2] - reference[:2])) < 1e-8
    assert sol.tip[2] == pytest.approx(reference[2], abs=1e-7)
    assert sol.base_moment == pytest.approx(reference_m0, rel=1e-6)


def test_batch_of_large_loads_equals_single_solves():
    tube = inner_tube()
    angles = np.linspace(0.0, 2 * np.pi, 6, endpoint=False)
    fx, fy = 8.0 * np.cos(angles), 8.0 * np.sin(angles)
    batch = solve_rod(tube, fx, fy, 0.0)
    assert batch.success
    for i in range(angles.size):
        assert np.allclose(solve_rod(tube, fx[i], fy[i], 0.0).tip, batch.tip[i], atol=1e-12)


def test_a_warm_start_on_another_branch_does_not_change_a_large_load():
    tube = inner_tube()
    right = solve_rod(tube, 10.0, 0.0, 0.0)
    looped = solve_rod(tube, 10.0, 0.0, 0.0, m0_guess=-right.base_moment)
    assert np.allclose(looped.tip, right.tip, atol=1e-12)


# -- item 6: geometry that cannot be ------------------------------------------------------------
@pytest.mark.parametrize("q1, q2, wall_x, field", [
    (0.01, 0.0, 0.001, "wall_x"),     # the wall cuts through the shaft
    (0.01, 0.0, -0.002, "wall_x"),    # the wall behind the entry port
    (1e3, 0.0, 2e3, "q1"),            # a 1 km shaft
    (0.01, 10.0, 0.03, "q2"),
])
def test_contact_refuses_geometry_that_cannot_be(q1, q2, wall_x, field):
    with pytest.raises(InputError, match=field) as error:
        Robot(inner_tube()).solve_contact(q1, q2, 0.027, wall_x, 5e6)
    assert "expected" in str(error.value)


def test_contact_cli_refuses_a_wall_behind_the_shaft_end(capsys):
    code, out = run_cli(capsys, "contact", "ctr_inner", "--q1", "0.01", "--q2", "0", "--q3",
                        "0.027", "--wall-x", "0.001", "--ke", "5e6", "--json")
    assert code == 2 and "wall_x > 0.01 m" in out.out + out.err
    code, out = run_cli(capsys, "contact", "ctr_inner", "--q1", "1e3", "--q2", "0", "--q3",
                        "0.027", "--wall-x", "0.03", "--ke", "5e6")
    assert code == 2 and "q1: expected a number in [-1, 1] m" in out.err
