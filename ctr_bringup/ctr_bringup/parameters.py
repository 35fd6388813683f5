"""The parameters of a launched run: one ROS parameter file per node, from the scenario.

The simulator gets the plant's physics (tube, wall, tracker), the estimator the PRB file, method,
estimator options and the tracker's timing, the controller the scenario itself (written out
with absolute paths); the start gate's counts come from the graph's
wiring (``ctr_graph.topics``).
"""
from __future__ import annotations

import json
import random
import socket
import sys
from pathlib import Path

from ctr_graph import topics
from ctr_sim.validate import InputError
from ctr_sim.wall import Wall

# RTPS well-known ports (DDS-RTPS 2.x, sec. 9.6.1.1): PB + DG * domain + d1 is participant 0's
# unicast discovery port; a free one means no participant of this machine uses the domain.
DISCOVERY_PORT_BASE = 7400
DOMAIN_PORT_GAIN = 250
UNICAST_DISCOVERY_OFFSET = 10
#: The per-node parameter files (``ros__parameters`` form) every launch starts from.
CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
#: Domains a launch picks from when none is given (0-100 are left to users and tests).
FRESH_DOMAINS = range(101, 233)


#: Ticks between two Cramer-Rao bounds of a real-time estimator (each costs an RK4 shot, as much
#: as the estimate: at 1 kHz on 2 cores the loop would not keep its rate).
REALTIME_BOUND_EVERY = 20
#: The nodes of each composition (``ctr launch --compose NAME``, ``ctr_bringup.composed``); the
#: process is named after them ("estimator+controller").
COMPOSITIONS = {"sensing": ("estimator", "controller"),
                "loop": ("simulator", "estimator", "controller")}
#: How the simulator's metronome waits (``ctr_graph.metronome.Metronome``) in the loop's one
#: process: spinning keeps the loop's CPU warm and a pass takes about half the time. Apart, the
#: estimator and the controller need that CPU; it sleeps (``config/simulator.yaml``).
COMPOSED_LOOP_WAIT = "spin"
NODE_EXECUTABLES = {"simulator": ("ctr_simulator", "ctr_sim.simulator_node"),
                    "estimator": ("ctr_estimator", "ctr_estimator.estimator_node"),
                    "controller": ("ctr_controller", "ctr_controller.controller_node"),
                    "estimator+controller": ("ctr_estimator_controller", "ctr_bringup.composed"),
                    "simulator+estimator+controller": ("ctr_control_loop",
                                                       "ctr_bringup.control_loop")}


def composed_process(composition: str) -> str:
    """The name of the process of ``composition`` (a key of :data:`COMPOSITIONS`)."""
    return "+".join(COMPOSITIONS[composition])


# ------------------------------------------------------------------------------ set-up
def fresh_domain_id(rng=random):
    """A ROS domain in [101, 232] that no local DDS participant uses (its port is free)."""
    candidates = list(FRESH_DOMAINS)
    rng.shuffle(candidates)
    for domain in candidates:
        port = DISCOVERY_PORT_BASE + DOMAIN_PORT_GAIN * domain + UNICAST_DISCOVERY_OFFSET
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            try:
                probe.bind(("0.0.0.0", port))
            except OSError:
                continue
        return domain
    raise InputError("--domain-id: no free ROS domain in [101, 232]; give one")


def _dump_yaml(path, data):
    import yaml

    with open(path, "w", encoding="utf-8") as stream:
        yaml.safe_dump(data, stream, sort_keys=False)


def config_parameters(name: str, config_dir=CONFIG_DIR) -> dict:
    """The ``ros__parameters`` of node ``name`` in ``config_dir/<name>.yaml``."""
    import yaml

    path = Path(config_dir) / f"{name}.yaml"
    with open(path, encoding="utf-8") as stream:
        data = yaml.safe_load(stream)
    try:
        return dict(data[f"{topics.NAMESPACE}/{name}"]["ros__parameters"])
    except (KeyError, TypeError):
        raise InputError(f"{path}: expected '{topics.NAMESPACE}/{name}: ros__parameters: ...'") \
            from None


def node_parameters(scenario, mode, duration, run_dir, recording, monitored=True,
                    composition=None):
    """Per-node ROS parameters for ``scenario`` (and the files they point to, in ``run_dir``).

    ``recording``: a recorder subscribes to every topic; ``monitored``: the launcher's monitor
    listens to the loop timing; ``composition``: a key of :data:`COMPOSITIONS` (nodes in one
    process). The simulator starts when all these subscriptions are there.
    Returns {node name: parameter dict}: the node's file in :data:`CONFIG_DIR`, then what the
    scenario decides on top (the simulator gets the plant physics, the estimator the PRB file and
    method, the controller the scenario itself, written out with absolute paths).
    """
    from ctr_estimator.prb_io import save_prb

    run_dir = Path(run_dir)
    tube_file = run_dir / "tube.yaml"               # the model's tube
    _dump_yaml(tube_file, scenario.tube.to_dict())
    plant_tube_file = run_dir / "plant_tube.yaml"   # EI and precurvature scaled (``plant``)
    _dump_yaml(plant_tube_file, scenario.plant_tube().to_dict())
    tracker = json.dumps(scenario.tracker.as_dict())
    prb_file = scenario.prb_file
    if prb_file is None:  # fitted on load: save it so both nodes use the same model
        prb_file = run_dir / "prb.yaml"
        save_prb(prb_file, scenario.prb_model(progress=True))
    data = scenario.to_dict()
    data["prb"]["file"] = str(Path(prb_file).resolve())
    scenario_file = run_dir / "scenario.yaml"
    _dump_yaml(scenario_file, data)

    lockstep = mode == "lockstep"
    subscriptions = topics.required_subscriptions(mode, recording, monitored, composition)
    limits = [float(v) for v in scenario.joint_limits.ravel()]
    simulator = {
        "tube_file": str(plant_tube_file), "wall_x": float(scenario.wall_x),
        "ke": float(scenario.ke), "tracker": tracker, "wall": json.dumps(wall_options(scenario)),
        "initial_joints": [float(v) for v in scenario.initial_joints],
        "servo_time_constant": float(scenario.servo_time_constant), "joint_limits": limits,
        "rate": float(scenario.rate), "mode": mode, "duration": float(duration),
        "required_subscriptions": [f"{t}={n}" for t, n in subscriptions.items()],
        "required_publishers": [f"{t}=1" for t in topics.LOOP_OUTPUTS],
        "stats_file": str(run_dir / "simulator.json"),
        "truth_log": str(run_dir / "truth.log")}
    if composition == "loop":
        simulator["wait"] = COMPOSED_LOOP_WAIT
    estimator = {
        "prb_file": str(Path(prb_file).resolve()), "method": scenario.estimator_method,
        "eta": float(scenario.eta), "mode": mode, "tracker": tracker,
        "rate": float(scenario.rate), "tube_file": str(tube_file),
        "estimator_options": json.dumps(scenario.estimator_options()),
        "bound_every": 1 if lockstep else REALTIME_BOUND_EVERY,
        "warmup_q3": float(scenario.initial_joints[2]), "use_sim_time": lockstep,
        "stats_file": str(run_dir / "estimator.json")}
    controller = {
        "scenario": str(scenario_file), "mode": mode,
        "stale_timeout": 0.05 + float(scenario.tracker_latency), "use_sim_time": lockstep,
        "stats_file": str(run_dir / "controller.json"),
        "status_log": str(run_dir / "controller.0.log")}
    derived = {"simulator": simulator, "estimator": estimator, "controller": controller}
    return {name: {**config_parameters(name), **values} for name, values in derived.items()}


def wall_options(scenario) -> dict:
    """The fields of the scenario's wall (``Scenario.wall``) besides its position and stiffness,
    and a spatial plant's (``ctr_sim.plant_spec.PLANT_KEYS``), for the simulator's ``wall``
    parameter."""
    import dataclasses

    wall, plant = scenario.wall(), {}
    if not isinstance(wall, Wall):      # a spatial plant's wall around the planar one
        plant = {"model": "spatial", "rotation_error": float(wall.rotation_error),
                 "wall_tilt": float(wall.wall_tilt)}
        wall = wall.wall
    return {field.name: float(getattr(wall, field.name)) for field in dataclasses.fields(wall)
            if field.name not in ("wall_x", "ke")} | plant


def write_parameter_files(parameters, run_dir, run_id: str = "", suffix: str = ""):
    """One ROS params YAML per node (``<node><suffix>.params.yaml``), keyed by the node's name in
    run ``run_id``'s namespace; returns {node: path}."""
    paths = {}
    namespace = topics.run_namespace(run_id)
    for name, values in parameters.items():
        path = Path(run_dir) / f"{name}{suffix}.params.yaml"
        _dump_yaml(path, {f"{namespace}/{name}": {"ros__parameters": values}})
        paths[name] = path
    return paths


def node_command(name, params_file, extra_parameters=(), run_id: str = ""):
    """argv that starts node ``name`` of run ``run_id`` (in its namespace: the run's identity,
    ``ctr_graph.topics.run_namespace``) with its parameter file (or files, for
    a composed process), by the venv's console script."""
    script, module = NODE_EXECUTABLES[name]
    executable = Path(sys.executable).parent / script
    argv = [str(executable)] if executable.exists() else [sys.executable, "-m", module]
    argv += ["--ros-args", "-r", f"__ns:={topics.run_namespace(run_id)}"]
    for path in params_file if isinstance(params_file, (list, tuple)) else [params_file]:
        argv += ["--params-file", str(path)]
    for key, value in extra_parameters:
        argv += ["-p", f"{key}:={value}"]
    return argv
