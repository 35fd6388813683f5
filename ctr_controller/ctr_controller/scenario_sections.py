"""Reading a scenario file section by section: every field checked, errors naming it.

:class:`ScenarioSections` is the reading half of :class:`ctr_controller.scenario.Scenario`;
the file format is documented there.
"""
import math
from pathlib import Path

import numpy as np

from ctr_estimator.estimator import ALL_METHODS
from ctr_estimator.prb_io import resolve_prb
from ctr_sim.robot import KE_RANGE
from ctr_sim.spatial_plant import MAX_ROTATION_ERROR, PLANT_MODELS
from ctr_sim.tracker import FIELDS as TRACKER_FIELDS
from ctr_sim.tracker import tracker_model
from ctr_sim.tube import Tube, load_tube
from ctr_sim.validate import InputError, choice, number
from ctr_sim.wall import MAX_TILT

from .controller import WORKING_MODES, working_mode_joints
from .kinematics import reachable_y
from .laws import ARCHITECTURES, Gains
from .safety import FORCE_CEILING, RETINAL_LIMIT_OPT_IN_MAX, TIP_SPEED, SafetyLimits
from .trajectory import ReferenceTrajectories, trajectory_from_dict

SECTIONS = {
    "name": None, "description": None, "tube": None, "duration": None,
    "prb": {"dof", "file", "lengths"},
    "estimator": {"method", "eta", "point_contact", "bandwidth", "wall_drift",
                  "mismatch_window", "tare", "force_tolerance"},
    "environment": {"wall_gap", "wall_x", "ke", "friction", "motion", "normal_angle"},
    "controller": {"working_mode", "architecture", "rate", "ke_guess", "contact_threshold",
                   "approach_speed", "joint_weights", "touchdown_confidence",
                   "ceiling_confidence", "force_sigma_limit"},
    "gains": {"force", "position", "normal_kp"},
    "reference": {"force", "position"},
    "safety": {"force_ceiling", "tip_speed", "above_retinal_limit"},
    "joints": {"initial", "limits", "servo_time_constant"},
    "tracker": set(TRACKER_FIELDS),
    "plant": {"ei_scale", "curvature_scale", "model", "rotation_error", "wall_tilt"},
    "evaluation": {"settle_time"},
}


# -- field readers ------------------------------------------------------------------------------
def read_section(data, name, required=True):
    if name not in data:
        if required:
            raise InputError(f"{name}: required section")
        return {}
    section = data[name]
    if not isinstance(section, dict):
        raise InputError(f"{name}: expected a mapping, got {section!r}")
    unknown = set(section) - SECTIONS[name]
    if unknown:
        raise InputError(f"{name}: unknown field(s) {sorted(unknown)}; known: "
                         f"{sorted(SECTIONS[name])}")
    return section


def _vector(value, field, size):
    if not isinstance(value, (list, tuple)) or len(value) != size:
        raise InputError(f"{field}: expected a list of {size} numbers, got {value!r}")
    return [number(v, f"{field}[{i}]") for i, v in enumerate(value)]


def _resolve(path, base):
    path = Path(path)
    return path if path.is_absolute() or base is None else (base / path)


#: The estimators a scenario may run: the deflection methods and the model-based one.
ESTIMATOR_METHODS = ALL_METHODS
#: Scale of the plant's EI and precurvature against the model's (model != reality studies).
PLANT_SCALE_RANGE = (0.5, 2.0)



class ScenarioSections:
    """The section readers: each sets the attributes of its section on the scenario."""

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
        joints = read_section(data, "joints")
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
        prb = read_section(data, "prb")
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
        estimator = read_section(data, "estimator", required=False)
        self.estimator_method = choice(estimator.get("method", "proposed"),
                                        "estimator.method", ESTIMATOR_METHODS)
        self.eta = number(estimator.get("eta", 0.5), "estimator.eta", -10.0, 10.0)
        point_contact = estimator.get("point_contact", False)
        if not isinstance(point_contact, bool):
            raise InputError(f"estimator.point_contact: expected true or false, got "
                             f"{point_contact!r}")
        self.point_contact = point_contact
        bandwidth = estimator.get("bandwidth")
        self.bandwidth = None if bandwidth is None else \
            number(bandwidth, "estimator.bandwidth", 0.0, 1e4, low_open=True, unit="Hz")
        self.wall_drift = number(estimator.get("wall_drift", 0.0), "estimator.wall_drift", 0.0,
                                 1e-4, unit="m")
        self.mismatch_window = number(estimator.get("mismatch_window", 0.25),
                                      "estimator.mismatch_window", 0.01, 10.0, unit="s")
        self.tare = number(estimator.get("tare", 0.0), "estimator.tare", 0.0, 2.0, unit="s")
        self.force_tolerance = number(estimator.get("force_tolerance", 0.0),
                                      "estimator.force_tolerance", 0.0, 0.5)

    def _read_environment(self, data):
        environment = read_section(data, "environment")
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
            # a start inside the wall is refused: the force there is not controlled
            gap = number(environment["wall_gap"], "environment.wall_gap", 0.0, 0.01,
                         low_open=True, unit="m (> 0: a start inside the wall is refused)")
            self.wall_x = self.free_tip()[0] + gap
        if self.wall_x <= self.free_tip()[0]:
            raise InputError(f"environment.wall_x: the unloaded tip at joints.initial "
                             f"(X = {self.free_tip()[0]!r} m) is inside the wall; expected "
                             f"wall_x > that (a start inside the wall is refused)")
        self.friction = number(environment.get("friction", 0.0), "environment.friction", 0.0,
                               1.0)
        self.normal_angle = number(environment.get("normal_angle", 0.0),
                                   "environment.normal_angle", -0.5, 0.5, unit="rad")
        motion = environment.get("motion") or {}
        if not isinstance(motion, dict) or set(motion) - {"amplitude", "frequency"}:
            raise InputError(f"environment.motion: expected {{amplitude: m, frequency: Hz}}, "
                             f"got {motion!r}")
        self.wall_motion = (number(motion.get("amplitude", 0.0),
                                   "environment.motion.amplitude", 0.0, 1e-3, unit="m"),
                            number(motion.get("frequency", 0.0),
                                   "environment.motion.frequency", 0.0, 100.0, unit="Hz"))
        # a wall that moves onto the unloaded tip before the robot moves is a start inside it
        gap = math.cos(self.normal_angle) * (self.wall_x - self.free_tip()[0])
        if not self.wall_motion[0] < gap:
            raise InputError(f"environment.motion.amplitude: expected < {gap:.6g} m, the gap "
                             f"along the wall normal to the unloaded tip at joints.initial (a "
                             f"wall moving onto the start is refused), got {self.wall_motion[0]!r}")

    def _read_controller(self, data):
        controller = read_section(data, "controller")
        self.working_mode = choice(controller.get("working_mode", "case1"),
                                    "controller.working_mode", tuple(WORKING_MODES))
        self.architecture = choice(controller.get("architecture", "hybrid"),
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
        self.touchdown_confidence = number(controller.get("touchdown_confidence", 3.0),
                                           "controller.touchdown_confidence", 0.0, 10.0)
        self.ceiling_confidence = number(controller.get("ceiling_confidence", 2.0),
                                         "controller.ceiling_confidence", 0.0, 10.0)
        self.force_sigma_limit = number(controller.get("force_sigma_limit", 2.5e-3),
                                        "controller.force_sigma_limit", 0.0, FORCE_CEILING,
                                        low_open=True, unit="N")
        weights = controller.get("joint_weights")
        self.joint_weights = None if weights is None else \
            np.array(_vector(weights, "controller.joint_weights", 3))
        if self.joint_weights is not None and np.any(self.joint_weights <= 0.0):
            raise InputError("controller.joint_weights: expected three numbers > 0")

    def _read_gains(self, data):
        gains = read_section(data, "gains")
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
        reference = read_section(data, "reference")
        for key in ("force", "position"):
            if key not in reference:
                raise InputError(f"reference.{key}: required trajectory")
        force = trajectory_from_dict(reference["force"], "reference.force")
        position = trajectory_from_dict(reference["position"], "reference.position")
        self.reference = ReferenceTrajectories(force, position, self.free_tip()[1])
        self._check_reachable(position, self.free_tip()[1])

    def _check_reachable(self, position, origin):
        """Refuse a position reference the working mode's joints cannot reach (world Y)."""
        low, high = reachable_y(self.tube, self.joint_limits,
                                working_mode_joints(self.working_mode), self.initial_joints)
        for key in ("start", "final"):
            value = getattr(position, key, None)
            if value is not None and not low <= origin + value <= high:
                raise InputError(
                    f"reference.position.{key}: expected an offset in [{low - origin:.6g}, "
                    f"{high - origin:.6g}] m (the reachable workspace of "
                    f"{self.working_mode}), got {value!r}")
        amplitude = getattr(position, "amplitude", None)
        if amplitude is not None and not low <= origin + position.start + 2 * amplitude <= high:
            raise InputError(f"reference.position.amplitude: the peak start + 2 amplitude "
                             f"leaves the reachable workspace [{low - origin:.6g}, "
                             f"{high - origin:.6g}] m (offset), got {amplitude!r}")

    def _read_safety(self, data):
        safety = read_section(data, "safety", required=False)
        above = safety.get("above_retinal_limit", False)
        if not isinstance(above, bool):
            raise InputError(f"safety.above_retinal_limit: expected true or false, got "
                             f"{above!r}")
        # a ceiling above the retinal limit only with the explicit, named opt-in
        ceiling_high = RETINAL_LIMIT_OPT_IN_MAX if above else FORCE_CEILING
        self.safety = SafetyLimits(
            number(safety.get("force_ceiling", FORCE_CEILING), "safety.force_ceiling", 0.0,
                   ceiling_high, low_open=True,
                   unit="N" if above else "N (above the 7.5 mN retinal limit only with "
                   "safety.above_retinal_limit: true)"),
            number(safety.get("tip_speed", TIP_SPEED), "safety.tip_speed", 0.0, low_open=True,
                    unit="m/s"), wall_friction=self.friction)
        if self.contact_threshold >= self.safety.force_ceiling:
            raise InputError("controller.contact_threshold: expected below safety.force_ceiling")
        if self.approach_speed > self.safety.tip_speed:
            raise InputError("controller.approach_speed: expected <= safety.tip_speed")
        amplitude, frequency = self.wall_motion
        wall_speed = 2.0 * math.pi * frequency * amplitude
        if wall_speed > self.safety.tip_speed:
            raise InputError(f"environment.motion: expected a peak wall speed 2 pi f A <= "
                             f"safety.tip_speed {self.safety.tip_speed!r} m/s (the tip must back "
                             f"off faster than the tissue advances), got {wall_speed:.6g} m/s")

    def _read_tracker(self, data):
        spec = data.get("tracker")
        self.tracker = tracker_model(spec, "tracker")
        # the plain attributes the node parameters read
        self.tracker_noise = self.tracker.noise
        self.tracker_angle_noise = self.tracker.angle_noise or 0.0
        self.tracker_latency = self.tracker.latency
        self.seed = self.tracker.seed
        if self.tracker.position_only and self.estimator_method not in \
                ("known_normal", "model") and not self.point_contact:
            raise InputError(f"estimator.method: {self.estimator_method} reads the tip angle, "
                             "which a position-only tracker (tracker.angle_noise: null) does "
                             "not give; expected known_normal, model or point_contact: true")

    def _read_plant(self, data):
        plant = read_section(data, "plant", required=False)
        self.ei_scale = number(plant.get("ei_scale", 1.0), "plant.ei_scale",
                               *PLANT_SCALE_RANGE)
        self.curvature_scale = number(plant.get("curvature_scale", 1.0),
                                      "plant.curvature_scale", *PLANT_SCALE_RANGE)
        # the spatial plant: the planar assumptions (rotation joint, upright wall) broken
        self.plant_model = choice(plant.get("model", "planar"), "plant.model", PLANT_MODELS)
        self.rotation_error = number(plant.get("rotation_error", 0.0), "plant.rotation_error",
                                     -MAX_ROTATION_ERROR, MAX_ROTATION_ERROR, unit="rad")
        self.wall_tilt = number(plant.get("wall_tilt", 0.0), "plant.wall_tilt", -MAX_TILT,
                                MAX_TILT, unit="rad")
        if self.plant_model == "planar" and (self.rotation_error or self.wall_tilt):
            raise InputError("plant.rotation_error, plant.wall_tilt: expected 0 with "
                             "plant.model: planar (they need model: spatial)")
        if self.plant_model == "spatial":
            if self.friction != 0.0:
                raise InputError("environment.friction: expected 0 with plant.model: spatial "
                                 "(its wall is frictionless)")
            if self.tube.flexural_rigidity_base != self.tube.flexural_rigidity_tip:
                raise InputError("tube: plant.model: spatial takes a tube of constant EI")
