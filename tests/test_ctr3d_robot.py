"""Robot files of the spatial CTR: shipped examples and field-by-field validation."""
import math

import pytest

from ctr_sim.ctr3d_robot import SpatialRobot, load_robot, shipped_robots
from ctr_sim.tube import inner_tube
from ctr_sim.validate import InputError

INNER = {"length": 0.06, "straight_length": 0.033, "youngs_modulus": 71.0e9,
         "outer_diameter": 0.406e-3, "inner_diameter": 0.203e-3, "radius_of_curvature": 0.027}
OUTER = {**INNER, "length": 0.04, "straight_length": 0.0135, "outer_diameter": 0.635e-3,
         "inner_diameter": 0.432e-3}


def test_shipped_robots_load():
    assert {"thesis_inner", "two_tube", "three_tube"} <= set(shipped_robots())
    assert [len(load_robot(name).tubes) for name in ("thesis_inner", "two_tube", "three_tube")] \
        == [1, 2, 3]
    alone = load_robot("thesis_inner").tubes[0]
    assert alone.flexural_rigidity == inner_tube().flexural_rigidity_base
    assert alone.curved_length == inner_tube().length


def test_torsional_rigidity_from_poissons_ratio_or_shear_modulus():
    default = SpatialRobot.from_dict({"tubes": [INNER]}).tubes[0]
    assert default.torsional_rigidity == pytest.approx(default.flexural_rigidity / 1.33)
    shear = 71.0e9 / (2 * 1.33)
    given = SpatialRobot.from_dict({"tubes": [{**INNER, "shear_modulus": shear}]}).tubes[0]
    assert given.torsional_rigidity == pytest.approx(default.torsional_rigidity, rel=1e-12)
    rigidity = {k: v for k, v in INNER.items() if k not in ("youngs_modulus", "outer_diameter",
                                                            "inner_diameter")}
    by_ei = SpatialRobot.from_dict({"tubes": [{**rigidity, "flexural_rigidity": 1e-4,
                                               "poissons_ratio": 0.5}]}).tubes[0]
    assert by_ei.torsional_rigidity == pytest.approx(1e-4 / 1.5)


def test_radius_profile_is_linear_over_the_precurved_part():
    tube = SpatialRobot.from_dict({"tubes": [
        {**INNER, "radius_of_curvature": {"base": 0.03, "tip": 0.01}}]}).tubes[0]
    assert tube.precurvature(0.02) == 0.0
    assert tube.precurvature(0.033) == pytest.approx(1 / 0.03)
    assert tube.precurvature(0.06) == pytest.approx(1 / 0.01)
    assert math.isclose(tube.precurvature(0.0465), 1 / 0.02)


@pytest.mark.parametrize("data, field", [
    ([], "robot"),
    ({"tubes": []}, "tubes"),
    ({"tubes": [INNER], "extra": 1}, "unknown"),
    ({"tubes": [{**INNER, "length": -1}]}, r"tubes\[0\]\.length"),
    ({"tubes": [{k: v for k, v in INNER.items() if k != "length"}]}, r"tubes\[0\]\.length"),
    ({"tubes": [{**INNER, "straight_length": 0.06}]}, r"tubes\[0\]\.straight_length"),
    ({"tubes": [{**INNER, "straight_length": "a"}]}, r"tubes\[0\]\.straight_length"),
    ({"tubes": [INNER, {**OUTER, "poissons_ratio": 0.7}]}, r"tubes\[1\]\.poissons_ratio"),
    ({"tubes": [{**INNER, "poissons_ratio": 0.3, "shear_modulus": 2e10}]}, "shear_modulus"),
    ({"tubes": [OUTER, INNER]}, r"tubes\[1\]\.inner_diameter"),
    ({"tubes": [{**INNER, "colour": "red"}]}, r"tubes\[0\]\.tube: unknown"),
    ({"tubes": [INNER, "tube"]}, r"tubes\[1\]"),
    ({"tubes": [{"length": 0.05, "flexural_rigidity": {"base": 1e-4, "tip": 2e-4}}]},
     r"tubes\[0\]\.flexural_rigidity"),
])
def test_bad_robot_files_name_the_field(data, field):
    with pytest.raises(InputError, match=field):
        SpatialRobot.from_dict(data)


def test_file_errors_start_with_the_path(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_text("tubes:\n  - length: 0.05\n    youngs_modulus: -3\n    outer_diameter: 1e-3\n")
    with pytest.raises(InputError, match=r"robot.yaml: tubes\[0\]\.youngs_modulus"):
        load_robot(path)
    with pytest.raises(InputError, match="shipped"):
        load_robot("no_such_robot")
