"""ctr_bringup/config: the per-node parameter files every launch starts from."""
import re
from pathlib import Path

import pytest

from ctr_bringup.parameters import (
    COMPOSED_LOOP_WAIT,
    CONFIG_DIR,
    config_parameters,
    node_parameters,
)
from ctr_controller.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
NODE_MODULES = {"simulator": ROOT / "ctr_sim/ctr_sim/simulator_node.py",
                "estimator": ROOT / "ctr_estimator/ctr_estimator/estimator_node.py",
                "controller": ROOT / "ctr_controller/ctr_controller/controller_node.py"}
#: Parameters that name a file: the config names a shipped one, a launch its run directory's.
FILE_PARAMETERS = {"tube_file", "prb_file", "scenario"}


@pytest.mark.parametrize("name", sorted(NODE_MODULES))
def test_config_holds_declared_parameters_only(name):
    declared = set(re.findall(r'declare\(\s*"(\w+)"', NODE_MODULES[name].read_text()))
    config = config_parameters(name)
    assert config and set(config) <= declared, set(config) - declared


def test_config_is_the_default_scenario_as_launched(tmp_path):
    """For case1-soft-a a launch changes nothing of the files but paths, mode and duration."""
    launched = node_parameters(load_scenario("case1-soft-a"), "realtime", 8.0, tmp_path, False)
    for name in NODE_MODULES:
        config = config_parameters(name)
        for key, value in config.items():
            if key in FILE_PARAMETERS or key == "duration":
                continue
            assert launched[name][key] == pytest.approx(value), (name, key)


def test_a_bad_config_file_is_named(tmp_path):
    (tmp_path / "simulator.yaml").write_text("simulator:\n  ros__parameters: {}\n")
    with pytest.raises(ValueError, match="simulator.yaml"):
        config_parameters("simulator", tmp_path)
    assert (CONFIG_DIR / "simulator.yaml").is_file()


def test_the_metronome_spins_only_where_the_whole_loop_shares_its_process(tmp_path):
    scenario = load_scenario("case1-soft-a")
    waits = {composition: node_parameters(scenario, "realtime", 1.0, tmp_path, False,
                                          composition=composition)["simulator"]["wait"]
             for composition in (None, "sensing", "loop")}
    assert waits == {None: "sleep", "sensing": "sleep", "loop": COMPOSED_LOOP_WAIT}
    assert COMPOSED_LOOP_WAIT == "spin" and config_parameters("simulator")["wait"] == "sleep"
