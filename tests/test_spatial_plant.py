"""The spatial plant: no joint error and an upright wall is the planar plant; errors predicted."""
import math

import numpy as np
import pytest

from ctr_controller.scenario import load_scenario
from ctr_sim.planar_check import planar_assumption_report
from ctr_sim.plant import SimulatedRobot
from ctr_sim.robot import Robot
from ctr_sim.spatial_plant import SpatialWall
from ctr_sim.tube import inner_tube
from ctr_sim.validate import InputError
from ctr_sim.wall import Wall

JOINTS = np.array([0.010, -0.3, 0.020])
PENETRATION = 3e-4   # m of the wall inside the free tip
STEPS = 20           # ticks of the ramp into the wall


def _plants(ke, rotation_error=0.0, wall_tilt=0.0):
    tube = inner_tube()
    wall = Wall(Robot(tube).free_tip(*JOINTS)[0] - PENETRATION, ke)
    planar = SimulatedRobot(tube, 0.0, ke, JOINTS, wall=wall)
    spatial = SimulatedRobot(tube, 0.0, ke, JOINTS,
                             wall=SpatialWall(wall, rotation_error, wall_tilt))
    return planar, spatial


@pytest.mark.parametrize("ke", [5.0, 500.0, 5e6])
def test_no_error_is_the_planar_plant_tick_by_tick(ke):
    planar, spatial = _plants(ke)
    # q1 moves the tip 0.1 mm along the shaft and back over the ticks (warm starts both ways)
    for q1 in JOINTS[0] + 1e-4 * np.sin(np.linspace(0.0, math.pi, STEPS)):
        setpoint = np.array([q1, *JOINTS[1:]])
        a, b = planar.step(setpoint), spatial.step(setpoint)
        assert a.solver_ok and b.solver_ok and a.in_contact == b.in_contact
        assert b.force == pytest.approx(a.force, rel=1e-7, abs=1e-11)
        np.testing.assert_allclose(b.tip[:2], a.tip[:2], rtol=0, atol=1e-10)
        assert abs(b.tip[2] - a.tip[2]) < 1e-8   # the frame integrated as a matrix
        np.testing.assert_allclose(b.tracked_tip[:2], a.tracked_tip[:2], rtol=0, atol=1e-10)
        np.testing.assert_allclose(b.contact.wrench_base, a.contact.wrench_base,
                                   rtol=1e-6, atol=1e-12)
        assert b.contact.base_moment == pytest.approx(a.contact.base_moment, rel=1e-6)
        assert b.contact.tip_3d[2] == 0.0
        assert b.contact.iterations <= 20   # warm-started: a few shots a tick


def test_a_joint_error_changes_the_force_as_the_static_check_predicts():
    ke, angle = 500.0, 5.0
    planar, spatial = _plants(ke, rotation_error=math.radians(angle))
    a, b = planar.state, spatial.state
    assert a.in_contact and b.in_contact and b.solver_ok
    tube = inner_tube()
    wall_x = Robot(tube).free_tip(*JOINTS)[0] - PENETRATION
    static = planar_assumption_report(tube, *JOINTS, wall_x, ke, angles_deg=(angle,))
    predicted = static["joint_error"][0]
    assert np.sign(b.force - a.force) == np.sign(predicted["force_error"]) != 0
    assert b.force == pytest.approx(predicted["force"], rel=1e-6)
    assert abs(b.contact.tip_3d[2]) > 1e-4          # the tip leaves the plane (mm-scale)
    assert b.tracked_tip[2] != a.tracked_tip[2]     # and the tracker's in-plane angle moves


def test_a_tilted_wall_pushes_less_along_the_plane_than_upright():
    planar, spatial = _plants(500.0, wall_tilt=math.radians(5.0))
    a, b = planar.state, spatial.state
    tube = inner_tube()
    wall_x = Robot(tube).free_tip(*JOINTS)[0] - PENETRATION
    static = planar_assumption_report(tube, *JOINTS, wall_x, 500.0, angles_deg=(5.0,))
    assert np.sign(b.force - a.force) == np.sign(static["wall_tilt"][0]["force_error"]) != 0
    # the in-plane share of the force is cos(tilt) of it
    assert np.hypot(*b.contact.wrench_base[:2]) == pytest.approx(
        b.force * math.cos(math.radians(5.0)), rel=1e-9)


def test_the_scenario_builds_the_spatial_plant():
    scenario = load_scenario("case1-soft-a", ["plant.model=spatial",
                                              "plant.rotation_error=0.0175"])
    plant = scenario.make_plant()
    assert isinstance(plant.wall, SpatialWall) and plant.wall.rotation_error == 0.0175
    assert not isinstance(load_scenario("case1-soft-a").make_plant().wall, SpatialWall)
    round_trip = load_scenario(scenario.to_dict() and scenario)
    assert round_trip.plant_model == "spatial"


@pytest.mark.parametrize("sets, field", [
    (["plant.model=curved"], "plant.model"),
    (["plant.model=spatial", "plant.rotation_error=0.3"], "plant.rotation_error"),
    (["plant.model=spatial", "plant.rotation_error=x"], "plant.rotation_error"),
    (["plant.model=spatial", "plant.wall_tilt=0.6"], "plant.wall_tilt"),
    (["plant.wall_tilt=0.05"], "plant.wall_tilt"),
    (["plant.model=spatial", "environment.friction=0.1"], "environment.friction"),
    (["plant.spin=1"], "plant"),
])
def test_the_plant_fields_are_checked(sets, field):
    with pytest.raises(InputError, match=field.replace(".", r"\.")):
        load_scenario("case1-soft-a", sets)


def test_the_spatial_wall_checks_its_arguments():
    wall = Wall(0.03, 5.0)
    with pytest.raises(InputError, match="plant.rotation_error"):
        SpatialWall(wall, math.nan)
    with pytest.raises(InputError, match="environment.friction"):
        SpatialWall(Wall(0.03, 5.0, friction=0.1))


def test_ctr_study_planar_writes_its_table(tmp_path, capsys):
    import json

    from ctr_tools.cli import main

    assert main(["study", "planar", "--quick", "--duration", "0.2", "--no-progress",
                 "--out", str(tmp_path), "--json"]) in (0, None)
    paths = json.loads(capsys.readouterr().out)
    tables = json.loads(open(paths["tables"]).read())
    rows = tables["cases"]["case1-soft-a"]
    assert [row["plant"] for row in rows][:3] == ["planar plant", "spatial, joint 0 deg",
                                                  "spatial, joint 1 deg"]
    # the 1 deg joint error reads as a force in free space: contact declared at the start
    assert rows[2]["contact_time"] == 0.0 and rows[2]["max_true_force"] == 0.0
    # the spatial model's in-plane tip angle (~1e-10 rad) through the estimator: < 0.2 uN
    assert rows[1]["max_true_force"] == pytest.approx(rows[0]["max_true_force"], abs=2e-7)
    text = open(paths["markdown"]).read()
    assert "| spatial, joint 1 deg |" in text and "declared contact at the start" in text
    assert main(["study", "planar", "--out", str(tmp_path), "--duration", "-1"]) == 2
