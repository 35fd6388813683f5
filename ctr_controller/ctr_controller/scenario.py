"""Closed-loop scenarios (Ch. 4.5): robot, PRB model, wall, controller, references, as YAML.

A scenario file (SI units; relative paths are relative to the file)::

    name: case1-soft-a
    description: free text
    tube: ctr_inner                  # shipped tube name (ctr_sim) or a tube YAML path
    prb:
      dof: 30
      file: ctr_inner_30dof   # optional: a `ctr prb fit` output or a shipped model's name;
                              # else fitted on load
      lengths: [0.010, 0.027, 18]    # q3_min, q3_max, count: a variable-length fit on load
    estimator: {method: proposed, eta: 0.5}   # proposed | constant | prb_statics | continuum
                                     # point_contact: true estimates (fx, fy) with m = 0
    environment:
      wall_gap: 2.0e-5               # m from the unloaded tip at the initial joints (or wall_x)
      ke: 5.0                        # N/m, the true stiffness (the plant's)
    controller:
      working_mode: case1            # case1 (q1, q2) | case2 (q2, q3) | redundant (all three)
      architecture: hybrid           # hybrid | partial_hybrid | parallel | external_loop
      rate: 1000.0                   # Hz
      ke_guess: null                 # null: k_e known; a number: estimated online from it
      contact_threshold: 2.0e-5      # N
      approach_speed: 2.0e-4         # m/s
      joint_weights: [1.0, 1.0, 1.0] # optional, pseudo-inverse weights (redundant mode)
    gains:
      force: {kp: 100.0, ki: 2500.0, kd: 0.0}   # 1/s, 1/s^2, -
      position: {kp: 100.0, ki: 2500.0}         # 1/s, 1/s^2
      normal_kp: 10.0                           # 1/s, position loop along the force direction
    reference:                       # trajectories of the time since first contact
      force: {type: exponential, start: 2.0e-5, final: 3.0e-3, time_constant: 2.5}
      position: {type: cosine, start: 0.0, amplitude: 1.0e-4, period: 4.0}  # Y offset, m
    safety: {force_ceiling: 7.5e-3, tip_speed: 5.0e-4}
    joints:
      initial: [0.010, -0.3, 0.020]  # q1 m, q2 rad, q3 m
      limits: [[0.0, 0.03], [-1.5, 1.5], [0.010, 0.027]]
      servo_time_constant: 0.001     # s
    tracker: {noise: 0.0, angle_noise: 0.0, latency: 0.0, seed: 0}
    evaluation: {settle_time: 0.1}   # s after first contact before errors count (touch-down)
    duration: 10.0                   # s

Every field is checked on load; an error names the field and what was expected.
"""
import copy
import math
from pathlib import Path

import numpy as np

from ctr_estimator.prb_io import resolve_prb
from ctr_sim.robot import KE_RANGE, Robot
from ctr_sim.tube import Tube, load_tube
from ctr_sim.validate import InputError, number, read_yaml

from .controller import WORKING_MODES, HybridController
from .laws import ARCHITECTURES, Gains
from .safety import FORCE_CEILING, TIP_SPEED, SafetyLimits
from .trajectory import ReferenceTrajectories, trajectory_from_dict, trajectory_to_dict

SCENARIO_DIR = Path(__file__).parent / "data" / "scenarios"
ESTIMATOR_METHODS = ("proposed", "constant", "prb_statics", "continuum")
STUDIES = ("case1-soft-a", "case1-soft-b", "case1-hard", "case2-soft", "case2-harder")

_SECTIONS = {
    "name": None, "description": None, "tube": None, "duration": None,
    "prb": {"dof", "file", "lengths"},
    "estimator": {"method", "eta", "point_contact"},
    "environment": {"wall_gap", "wall_x", "ke"},
    "controller": {"working_mode", "architecture", "rate", "ke_guess", "contact_threshold",
                   "approach_speed", "joint_weights"},
    "gains": {"force", "position", "normal_kp"},
    "reference": {"force", "position"},
    "safety": {"force_ceiling", "tip_speed"},
    "joints": {"initial", "limits", "servo_time_constant"},
    "tracker": {"noise", "angle_noise", "latency", "seed"},
    "evaluation": {"settle_time"},
}


def shipped_scenarios():
    """Names of the scenario files shipped in ctr_controller/data/scenarios."""
    return sorted(path.stem for path in SCENARIO_DIR.glob("*.yaml"))


# -- field readers ------------------------------------------------------------------------------
def _section(data, name, required=True):
    if name not in data:
        if required:
            raise InputError(f"{name}: required section")
        return {}
    section = data[name]
    if not isinstance(section, dict):
        raise InputError(f"{name}: expected a mapping, got {section!r}")
    unknown = set(section) - _SECTIONS[name]
    if unknown:
        raise InputError(f"{name}: unknown field(s) {sorted(unknown)}; known: "
                         f"{sorted(_SECTIONS[name])}")
    return section


def _choice(value, field, choices):
    if value not in choices:
        raise InputError(f"{field}: expected one of {' | '.join(choices)}, got {value!r}")
    return value


def _vector(value, field, size):
    if not isinstance(value, (list, tuple)) or len(value) != size:
        raise InputError(f"{field}: expected a list of {size} numbers, got {value!r}")
    return [number(v, f"{field}[{i}]") for i, v in enumerate(value)]


def _resolve(path, base):
    path = Path(path)
    return path if path.is_absolute() or base is None else (base / path)


class Scenario:
    """A validated scenario; build the plant, estimator and controller from it.

    Attributes (SI units): ``name``, ``description``, ``tube`` (ctr_sim Tube), ``prb_dof``,
    ``prb_file`` (Path or None), ``prb_lengths``, ``estimator_method``, ``eta``,
    ``point_contact``, ``wall_x``,
    ``ke`` (true), ``ke_guess`` (None: known), ``working_mode``, ``architecture``, ``rate``,
    ``contact_threshold``, ``approach_speed``, ``joint_weights``, ``gains`` (laws.Gains),
    ``reference`` (ReferenceTrajectories), ``safety`` (SafetyLimits), ``initial_joints``,
    ``joint_limits`` (3x2), ``servo_time_constant``, ``tracker_noise``, ``tracker_angle_noise``,
    ``tracker_latency``, ``seed``, ``settle_time``, ``duration``, ``source`` (file path or
    None).
    """

    def __init__(self, data, base_dir=None, source=None):
        if not isinstance(data, dict):
            raise InputError(f"scenario: expected a mapping of sections, got "
                             f"{type(data).__name__}")
        unknown = set(data) - set(_SECTIONS)
        if unknown:
            raise InputError(f"scenario: unknown section(s) {sorted(unknown)}; known: "
                             f"{sorted(_SECTIONS)}")
        self._data = copy.deepcopy(data)
        self.source = source
        self.name = str(data.get("name", Path(source).stem if source else "scenario"))
        self.description = str(data.get("description", ""))
        self._read_tube(data, base_dir)
        self._read_joints(data)
        self._read_prb(data, base_dir)
        self._read_estimator(data)
        self._read_environment(data)
        self._read_controller(data)
        self._read_gains(data)
        self._read_reference(data)
        self._read_safety(data)
        self._read_tracker(data)
        evaluation = _section(data, "evaluation", required=False)
        self.settle_time = number(evaluation.get("settle_time", 0.1), "evaluation.settle_time",
                                   0.0, 60.0, unit="s")
        self.duration = number(data.get("duration"), "duration", 0.0, 3600.0, low_open=True,
                                unit="s")
        self._prb_model = None

    # -- sections -------------------------------------------------------------------------------
    def _read_tube(self, data, base_dir):
        if "tube" not in data:
            raise InputError("tube: required (shipped tube name or tube YAML path)")
        tube = data["tube"]
        if isinstance(tube, dict):
            self.tube = Tube.from_dict(tube)
        elif isinstance(tube, str):
            candidate = _resolve(tube, base_dir)
            try:
                self.tube = load_tube(candidate if candidate.exists() else tube)
            except InputError as err:
                raise InputError(f"tube: {err}") from None
        else:
            raise InputError(f"tube: expected a tube name, a path or a tube mapping, "
                             f"got {tube!r}")

    def _read_joints(self, data):
        joints = _section(data, "joints")
        if "initial" not in joints:
            raise InputError("joints.initial: required ([q1 m, q2 rad, q3 m])")
        self.initial_joints = np.array(_vector(joints["initial"], "joints.initial", 3))
        length = self.tube.length
        limits = joints.get("limits", [[0.0, 0.03], [-math.pi / 2, math.pi / 2],
                                       [1e-4 * length, length]])
        if not isinstance(limits, (list, tuple)) or len(limits) != 3:
            raise InputError("joints.limits: expected [[q1_min, q1_max], [q2_min, q2_max], "
                             "[q3_min, q3_max]]")
        self.joint_limits = np.array([_vector(pair, f"joints.limits.q{i + 1}", 2)
                                      for i, pair in enumerate(limits)])
        for i in range(3):
            low, high = self.joint_limits[i]
            if low > high:
                raise InputError(f"joints.limits.q{i + 1}: expected min <= max, got "
                                 f"{[low, high]}")
            if not low <= self.initial_joints[i] <= high:
                raise InputError(f"joints.initial[{i}]: expected inside joints.limits.q{i + 1} "
                                 f"{[low, high]}, got {self.initial_joints[i]!r}")
        if self.joint_limits[2, 0] <= 0.0 or self.joint_limits[2, 1] > length:
            raise InputError(f"joints.limits.q3: expected 0 < q3_min <= q3_max <= tube length "
                             f"({length!r} m)")
        if abs(self.joint_limits[1]).max() >= 2 * math.pi:
            raise InputError("joints.limits.q2: expected angles within (-2 pi, 2 pi) rad")
        self.servo_time_constant = number(joints.get("servo_time_constant", 0.0),
                                           "joints.servo_time_constant", 0.0, 1.0, unit="s")

    def _read_prb(self, data, base_dir):
        prb = _section(data, "prb")
        if "dof" not in prb:
            raise InputError("prb.dof: required (PRB degrees of freedom, e.g. 30)")
        dof = prb["dof"]
        if isinstance(dof, bool) or not isinstance(dof, int) or not 1 <= dof <= 200:
            raise InputError(f"prb.dof: expected an integer in [1, 200], got {dof!r}")
        self.prb_dof = dof
        self.prb_file = None
        if prb.get("file") is not None:
            path = _resolve(prb["file"], base_dir)
            try:
                self.prb_file = resolve_prb(path if path.exists() else prb["file"])
            except InputError as err:
                raise InputError(f"prb.file: {err}") from None
        self.prb_lengths = None
        if prb.get("lengths") is not None:
            low, high, count = _vector(prb["lengths"], "prb.lengths", 3)
            if not (0.0 < low < high <= self.tube.length) or count != int(count) or count < 2:
                raise InputError(f"prb.lengths: expected [q3_min, q3_max, count] with "
                                 f"0 < q3_min < q3_max <= {self.tube.length!r} m and an integer "
                                 f"count >= 2, got {prb['lengths']!r}")
            self.prb_lengths = (low, high, int(count))

    def _read_estimator(self, data):
        estimator = _section(data, "estimator", required=False)
        self.estimator_method = _choice(estimator.get("method", "proposed"),
                                        "estimator.method", ESTIMATOR_METHODS)
        self.eta = number(estimator.get("eta", 0.5), "estimator.eta", -10.0, 10.0)
        point_contact = estimator.get("point_contact", False)
        if not isinstance(point_contact, bool):
            raise InputError(f"estimator.point_contact: expected true or false, got "
                             f"{point_contact!r}")
        self.point_contact = point_contact

    def _read_environment(self, data):
        environment = _section(data, "environment")
        if "ke" not in environment:
            raise InputError("environment.ke: required (wall stiffness, N/m)")
        self.ke = number(environment["ke"], "environment.ke", *KE_RANGE, unit="N/m")
        given = {"wall_gap", "wall_x"} & set(environment)
        if len(given) != 1:
            raise InputError("environment: give exactly one of wall_gap (m from the unloaded "
                             "tip at the initial joints) or wall_x (m, world X of the surface)")
        if "wall_x" in environment:
            self.wall_x = number(environment["wall_x"], "environment.wall_x", unit="m")
        else:
            gap = number(environment["wall_gap"], "environment.wall_gap", -0.01, 0.01, unit="m")
            self.wall_x = self.free_tip()[0] + gap

    def _read_controller(self, data):
        controller = _section(data, "controller")
        self.working_mode = _choice(controller.get("working_mode", "case1"),
                                    "controller.working_mode", tuple(WORKING_MODES))
        self.architecture = _choice(controller.get("architecture", "hybrid"),
                                    "controller.architecture", tuple(ARCHITECTURES))
        self.rate = number(controller.get("rate", 1000.0), "controller.rate", 1.0, 1e5,
                            unit="Hz")
        guess = controller.get("ke_guess")
        self.ke_guess = None if guess is None else \
            number(guess, "controller.ke_guess", *KE_RANGE, unit="N/m")
        self.contact_threshold = number(controller.get("contact_threshold", 2e-5),
                                         "controller.contact_threshold", 0.0, FORCE_CEILING,
                                         low_open=True, unit="N")
        self.approach_speed = number(controller.get("approach_speed", 2e-4),
                                      "controller.approach_speed", 0.0, TIP_SPEED,
                                      low_open=True, unit="m/s")
        weights = controller.get("joint_weights")
        self.joint_weights = None if weights is None else \
            np.array(_vector(weights, "controller.joint_weights", 3))
        if self.joint_weights is not None and np.any(self.joint_weights <= 0.0):
            raise InputError("controller.joint_weights: expected three numbers > 0")

    def _read_gains(self, data):
        gains = _section(data, "gains")
        values = {}
        for loop, keys in (("force", ("kp", "ki", "kd")), ("position", ("kp", "ki"))):
            section = gains.get(loop)
            if not isinstance(section, dict):
                raise InputError(f"gains.{loop}: required mapping {{{', '.join(keys)}}}")
            unknown = set(section) - set(keys)
            if unknown:
                raise InputError(f"gains.{loop}: unknown field(s) {sorted(unknown)}; known: "
                                 f"{list(keys)}")
            for key in keys:
                if key == "kd" and key not in section:
                    continue
                if key not in section:
                    raise InputError(f"gains.{loop}.{key}: required")
                values[f"{loop}_{key}"] = number(section[key], f"gains.{loop}.{key}", 0.0)
        values["normal_kp"] = number(gains.get("normal_kp", 0.0), "gains.normal_kp", 0.0)
        self.gains = Gains(**values)

    def _read_reference(self, data):
        reference = _section(data, "reference")
        for key in ("force", "position"):
            if key not in reference:
                raise InputError(f"reference.{key}: required trajectory")
        force = trajectory_from_dict(reference["force"], "reference.force")
        position = trajectory_from_dict(reference["position"], "reference.position")
        self.reference = ReferenceTrajectories(force, position, self.free_tip()[1])

    def _read_safety(self, data):
        safety = _section(data, "safety", required=False)
        self.safety = SafetyLimits(
            number(safety.get("force_ceiling", FORCE_CEILING), "safety.force_ceiling", 0.0,
                    low_open=True, unit="N"),
            number(safety.get("tip_speed", TIP_SPEED), "safety.tip_speed", 0.0, low_open=True,
                    unit="m/s"))
        if self.contact_threshold >= self.safety.force_ceiling:
            raise InputError("controller.contact_threshold: expected below safety.force_ceiling")
        if self.approach_speed > self.safety.tip_speed:
            raise InputError("controller.approach_speed: expected <= safety.tip_speed")

    def _read_tracker(self, data):
        tracker = _section(data, "tracker", required=False)
        self.tracker_noise = number(tracker.get("noise", 0.0), "tracker.noise", 0.0, 0.01,
                                     unit="m")
        self.tracker_angle_noise = number(tracker.get("angle_noise", 0.0),
                                           "tracker.angle_noise", 0.0, 1.0, unit="rad")
        self.tracker_latency = number(tracker.get("latency", 0.0), "tracker.latency", 0.0,
                                       1.0, unit="s")
        seed = tracker.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise InputError(f"tracker.seed: expected an integer >= 0, got {seed!r}")
        self.seed = seed

    # -- derived --------------------------------------------------------------------------------
    def free_tip(self):
        """World pose of the unloaded tip at the initial joints."""
        return np.array(Robot(self.tube).free_tip(*self.initial_joints))

    def prb_model(self, progress=False):
        """The PRB model: loaded from ``prb.file`` or fitted (once per scenario object)."""
        if self._prb_model is None:
            from ctr_estimator import prb as prb_fit
            from ctr_estimator.prb_io import load_prb

            if self.prb_file is not None:
                try:
                    model = load_prb(self.prb_file)
                except InputError as err:
                    raise InputError(f"prb.file: {err}") from None
                if model.dof != self.prb_dof:
                    raise InputError(f"prb.dof: {self.prb_dof} but prb.file holds a "
                                     f"{model.dof}-DoF model")
                if _tube_key(model.tube) != _tube_key(self.tube):
                    raise InputError(f"prb.file: fitted to another tube ({model.tube.to_dict()})"
                                     f" than the scenario's ({self.tube.to_dict()})")
            elif self.prb_lengths is not None:
                low, high, count = self.prb_lengths
                model = prb_fit.fit_variable_length(self.tube, self.prb_dof,
                                                    np.linspace(low, high, count),
                                                    progress=progress)
            else:
                q3 = float(self.initial_joints[2])
                model = prb_fit.fit_prb(self.tube.exposed(q3), self.prb_dof,
                                        progress=progress).model
            self._check_prb_range(model)
            self._prb_model = model
        return self._prb_model

    def _check_prb_range(self, model):
        moved_q3 = self.working_mode != "case1"
        low, high = (self.joint_limits[2] if moved_q3 else [self.initial_joints[2]] * 2)
        if hasattr(model, "length_range"):
            fit_low, fit_high = model.length_range
        else:
            fit_low = fit_high = model.length
        tolerance = 1e-9 * self.tube.length
        if low < fit_low - tolerance or high > fit_high + tolerance:
            what = "joints.limits.q3" if moved_q3 else "joints.initial[2]"
            raise InputError(f"{what}: the exposed lengths [{low!r}, {high!r}] m must lie in "
                             f"the PRB model's range [{fit_low!r}, {fit_high!r}] m (prb)")

    def make_plant(self):
        """The simulated robot (continuum interaction BVP, servos, tracker) at the start."""
        from ctr_sim.plant import SimulatedRobot

        return SimulatedRobot(self.tube, self.wall_x, self.ke, self.initial_joints,
                              servo_time_constant=self.servo_time_constant,
                              joint_limits=self.joint_limits, tracker_noise=self.tracker_noise,
                              tracker_angle_noise=self.tracker_angle_noise,
                              tracker_latency=self.tracker_latency, dt=1.0 / self.rate,
                              seed=self.seed)

    def make_estimator(self, method=None, point_contact=None):
        """A fresh ForceEstimator on the scenario's PRB model (arguments override the file).

        A point-contact estimator weighs the tracked position and angle by the scenario's
        tracker noise (the estimator's defaults when the tracker is noise-free).
        """
        from ctr_estimator.estimator import ForceEstimator

        options = {}
        if self.point_contact if point_contact is None else point_contact:
            options["point_contact"] = True
            if self.tracker_noise > 0.0 and self.tracker_angle_noise > 0.0:
                options["tracker_noise"] = (self.tracker_noise, self.tracker_angle_noise)
        return ForceEstimator(self.prb_model(), method=method or self.estimator_method,
                              eta=self.eta, **options)

    def make_controller(self, estimator):
        """A HybridController for this scenario, reset to the initial joints."""
        controller = HybridController(
            estimator, self.reference, self.gains, architecture=self.architecture,
            working_mode=self.working_mode, rate=self.rate, joint_limits=self.joint_limits,
            limits=self.safety, ke=self.ke if self.ke_guess is None else self.ke_guess,
            ke_known=self.ke_guess is None, contact_threshold=self.contact_threshold,
            approach_speed=self.approach_speed, joint_weights=self.joint_weights,
            tube=self.tube)
        controller.reset(self.initial_joints)
        return controller

    def with_changes(self, **sections):
        """A copy with sections replaced or updated, e.g. ``estimator={"method": "continuum"}``."""
        data = self.to_dict()
        for key, value in sections.items():
            if isinstance(value, dict) and isinstance(data.get(key), dict):
                data[key] = {**data[key], **value}
            else:
                data[key] = value
        scenario = Scenario(data, source=self.source)
        if self._prb_model is not None and scenario.prb_file == self.prb_file and \
                scenario.prb_dof == self.prb_dof and scenario.prb_lengths == self.prb_lengths:
            scenario._prb_model = self._prb_model
        return scenario

    def to_dict(self):
        """A mapping that :class:`Scenario` reads back to the same scenario (absolute paths)."""
        data = copy.deepcopy(self._data)
        data["name"] = self.name
        data["tube"] = self.tube.to_dict()
        prb = {"dof": self.prb_dof}
        if self.prb_file is not None:
            prb["file"] = str(Path(self.prb_file).resolve())
        if self.prb_lengths is not None:
            prb["lengths"] = list(self.prb_lengths)
        data["prb"] = prb
        data["environment"] = {"wall_x": float(self.wall_x), "ke": self.ke}
        data["reference"] = {"force": trajectory_to_dict(self.reference.force),
                             "position": trajectory_to_dict(self.reference.position)}
        data["duration"] = self.duration
        return data


def _tube_key(tube):
    data = tube.to_dict()
    data.pop("name", None)
    return data


def load_scenario(name_or_path):
    """A :class:`Scenario` from a shipped name (e.g. ``case1-soft-a``) or a YAML path."""
    if isinstance(name_or_path, Scenario):
        return name_or_path
    path = Path(name_or_path)
    if not path.exists() and (SCENARIO_DIR / f"{name_or_path}.yaml").exists():
        path = SCENARIO_DIR / f"{name_or_path}.yaml"
    if not path.exists():
        raise InputError(f"scenario: no file {str(name_or_path)!r} and no shipped scenario of "
                         f"that name (shipped: {', '.join(shipped_scenarios())})")
    try:
        return read_yaml(path, lambda data: Scenario(data, base_dir=path.parent,
                                                     source=str(path)))
    except InputError as err:
        # name the file, not its whole path, first: scenario files live in the package
        raise InputError(str(err).replace(str(path), path.name, 1)) from None
