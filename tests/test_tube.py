"""Tube description: YAML parsing as people write it, validation, exposed part."""
import dataclasses

import numpy as np
import pytest

from ctr_sim.tube import Tube, inner_tube, load_tube, shipped_tubes
from ctr_sim.validate import InputError


def write(tmp_path, text):
    path = tmp_path / "tube.yaml"
    path.write_text(text)
    return path


def test_yaml_numbers_written_as_people_write_them(tmp_path):
    # PyYAML reads 71.0e9 and 0.406e-3 as strings (YAML 1.1); they must still parse
    tube = Tube.from_yaml(write(tmp_path, "length: 0.027\nyoungs_modulus: 71.0e9\n"
                                          "outer_diameter: 0.406e-3\ninner_diameter: 0.203e-3\n"
                                          "radius_of_curvature: 0.027\n"))
    expected = 71.0e9 * np.pi * (0.406e-3**4 - 0.203e-3**4) / 64
    assert tube.flexural_rigidity_base == pytest.approx(expected, rel=1e-12)
    assert tube.flexural_rigidity_base == pytest.approx(8.8778e-5, rel=1e-4)
    assert tube.precurvature(0.01) == pytest.approx(1 / 0.027)


@pytest.mark.parametrize("text, field", [
    ("length: -1\nflexural_rigidity: 1e-4\n", "length"),
    ("length: 0.02\nflexural_rigidity: .nan\n", "flexural_rigidity"),
    ("length: 0.02\nyoungs_modulus: 71e9\nouter_diameter: 1e-4\ninner_diameter: 2e-4\n",
     "inner_diameter"),
    ("length: 0.02\nflexural_rigidity: 1e-4\ncolour: red\n", "unknown field"),
    ("length: 0.02\nflexural_rigidity: 1e-4\nyoungs_modulus: 7e10\n", "flexural_rigidity"),
    ("length: 0.02\nflexural_rigidity: {base: 1e-4}\n", "flexural_rigidity"),
    ("length: 0.02\nflexural_rigidity: 1e-4\nradius_of_curvature: {base: 0.02, tip: 0}\n",
     "radius_of_curvature.tip"),
    ("length: 0.02\nflexural_rigidity: true\n", "flexural_rigidity"),
    ("flexural_rigidity: 1e-4\n", "length"),
    ("length: 0.02\n", "youngs_modulus"),
])
def test_bad_fields_are_named(tmp_path, text, field):
    with pytest.raises(InputError, match=field):
        Tube.from_yaml(write(tmp_path, text))


def test_round_trip_and_shipped_tubes():
    assert {"ctr_inner", "catheter", "variable_curvature"} <= set(shipped_tubes())
    for name in shipped_tubes():
        tube = load_tube(name)
        assert Tube.from_dict(tube.to_dict()) == tube
    with pytest.raises(InputError, match="no shipped tube"):
        load_tube("no_such_tube")


def test_exposed_part_keeps_the_distal_profiles():
    tube = load_tube("variable_curvature")
    q3 = 0.012
    exposed = tube.exposed(q3)
    sigma = np.linspace(0, q3, 7)
    start = tube.length - q3
    assert np.allclose(exposed.precurvature(sigma), tube.precurvature(start + sigma), rtol=1e-12)
    stiff = load_tube("catheter_variable_stiffness").exposed(0.02)
    full = load_tube("catheter_variable_stiffness")
    assert np.allclose(stiff.flexural_rigidity([0, 0.01, 0.02]),
                       full.flexural_rigidity([0.03, 0.04, 0.05]), rtol=1e-12)
    with pytest.raises(InputError, match="q3"):
        inner_tube().exposed(0.03)


@pytest.mark.parametrize("name", shipped_tubes())
def test_an_exposed_part_is_the_tube_its_fields_validate_to(name):
    """exposed() skips the validation of a part (it runs every tick q3 moves): each part must
    be the tube the validating constructor builds from the same fields."""
    tube = load_tube(name)
    for q3 in (1e-4 * tube.length, 0.5 * tube.length, np.float64(0.9 * tube.length),
               tube.length, tube.length * (1 + 1e-13)):
        part = tube.exposed(q3)
        fields = {field.name: getattr(part, field.name) for field in dataclasses.fields(Tube)}
        assert Tube(**fields) == part
        assert part.length == min(float(q3), tube.length)
        assert part.flexural_rigidity_base == pytest.approx(
            float(tube.flexural_rigidity(tube.length - part.length)), rel=1e-14)
        assert part.precurvature(0.0) == pytest.approx(
            float(tube.precurvature(tube.length - part.length)), rel=1e-14)
    with pytest.raises(InputError, match=r"q3: expected a number in \(0, "):
        tube.exposed(float("nan"))
    with pytest.raises(InputError, match="q3: expected a number, got 'x'"):
        tube.exposed("x")
