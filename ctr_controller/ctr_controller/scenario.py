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
                                     # | known_normal | model (encoders + tube + wall, EKF)
                                     # point_contact: true estimates (fx, fy) with m = 0
                                     # bandwidth: null (Hz, low-pass of deflection methods)
                                     # wall_drift: 0 (m per sample, model), mismatch_window
                                     # tare: 0 (s of free-space samples before contact that
                                     # learn the tracked pose's zero-force offset)
                                     # force_tolerance: 0 (model: declared relative error of
                                     # its force, e.g. 0.02 for EI known to 2 %, in sigma)
    environment:
      wall_gap: 2.0e-5               # m (> 0) from the unloaded tip at the initial joints
                                     # (or wall_x); a start inside the wall is refused
      ke: 5.0                        # N/m, the true stiffness (the plant's)
      friction: 0.0                  # Coulomb mu of the plant's wall (model != reality)
      motion: {amplitude: 0.0, frequency: 0.0}   # m, Hz: the plant's wall moves (refused
                                     # if it reaches the start tip or 2 pi f A > tip_speed)
      normal_angle: 0.0              # rad: the plant's wall is tilted
    plant: {ei_scale: 1.0, curvature_scale: 1.0}  # plant EI, precurvature / the model's
                                     # model: spatial (ctr_sim.spatial_plant) with
                                     # rotation_error, wall_tilt (rad): one tube, its rotation
                                     # joint off, the wall tilted out of the plane
    controller:
      working_mode: case1            # case1 (q1, q2) | case2 (q2, q3) | redundant (all three)
      architecture: hybrid           # hybrid | partial_hybrid | parallel | external_loop
      rate: 1000.0                   # Hz
      ke_guess: null                 # null: k_e known; a number: estimated online from it
      contact_threshold: 2.0e-5      # N
      approach_speed: 2.0e-4         # m/s
      touchdown_confidence: 3.0      # z of the touch-down test (noise cannot fake contact)
      ceiling_confidence: 2.0        # the ceiling binds on estimate + z sigma
      force_sigma_limit: 2.5e-3      # N: hold while the estimate's sigma is above it
      joint_weights: [1.0, 1.0, 1.0] # optional, pseudo-inverse weights (redundant mode)
    gains:
      force: {kp: 100.0, ki: 2500.0, kd: 0.0}   # 1/s, 1/s^2, -
      position: {kp: 100.0, ki: 2500.0}         # 1/s, 1/s^2
      normal_kp: 10.0                           # 1/s, position loop along the force direction
    reference:                       # trajectories of the time since first contact
      force: {type: exponential, start: 2.0e-5, final: 3.0e-3, time_constant: 2.5}
      position: {type: cosine, start: 0.0, amplitude: 1.0e-4, period: 4.0}  # Y offset, m
    safety: {force_ceiling: 7.5e-3, tip_speed: 5.0e-4}   # a ceiling above 7.5 mN needs
                                     # above_retinal_limit: true (and stays <= 0.1 N); on the
                                     # estimate it binds where the estimator reads a true force
                                     # at the ceiling on the plant's tube (refused under half)
    joints:
      initial: [0.010, -0.3, 0.020]  # q1 m, q2 rad, q3 m
      limits: [[0.0, 0.03], [-1.5, 1.5], [0.010, 0.027]]
      servo_time_constant: 0.001     # s
    tracker: {noise: 0.0, angle_noise: 0.0, latency: 0.0, seed: 0}
                                     # or a preset: ideal | oct | optical | em, or
                                     # {preset: oct, noise: ...}; also rate (Hz), dropout,
                                     # outlier_rate, outlier_size (ctr_sim.tracker)
    evaluation: {settle_time: 0.1}   # s after first contact before errors count (touch-down)
    duration: 10.0                   # s

Every field is checked on load; an error names the field and what was expected.
:func:`apply_overrides` sets dotted keys (``tracker.noise=1e-6``) before the check, as
``ctr sim run --set`` does.
"""
import copy
from pathlib import Path

import numpy as np

from ctr_sim.robot import Robot
from ctr_sim.validate import InputError, number, read_yaml, shipped_names, shipped_or_path

from .controller import HybridController
from .scenario_sections import SECTIONS, ScenarioSections, read_section
from .trajectory import trajectory_to_dict

SCENARIO_DIR = Path(__file__).parent / "data" / "scenarios"
STUDIES = ("case1-soft-a", "case1-soft-b", "case1-hard", "case2-soft", "case2-harder")


def shipped_scenarios():
    """Names of the scenario files shipped in ctr_controller/data/scenarios."""
    return shipped_names(SCENARIO_DIR)


class Scenario(ScenarioSections):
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
        unknown = set(data) - set(SECTIONS)
        if unknown:
            raise InputError(f"scenario: unknown section(s) {sorted(unknown)}; known: "
                             f"{sorted(SECTIONS)}")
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
        self._read_plant(data)
        evaluation = read_section(data, "evaluation", required=False)
        self.settle_time = number(evaluation.get("settle_time", 0.1), "evaluation.settle_time",
                                   0.0, 60.0, unit="s")
        self.duration = number(data.get("duration"), "duration", 0.0, 3600.0, low_open=True,
                                unit="s")
        self._prb_model = None
        self._checked_limits = {}       # estimator configuration -> (its model, limits)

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

    def plant_tube(self):
        """The plant's tube: the model's with EI and precurvature scaled (``plant``)."""
        if self.ei_scale == 1.0 and self.curvature_scale == 1.0:
            return self.tube
        from ctr_sim.tube import Tube

        tube = self.tube
        radius = None if tube.radius_base is None else \
            (tube.radius_base / self.curvature_scale, tube.radius_tip / self.curvature_scale)
        return Tube(tube.length, tube.flexural_rigidity_base * self.ei_scale,
                    tube.flexural_rigidity_tip * self.ei_scale, *(radius or (None, None)),
                    name=f"{tube.name} (plant)")

    def wall(self):
        """The plant's wall (:class:`ctr_sim.wall.Wall`, or a spatial one: ``plant.model``)."""
        from ctr_sim.spatial_plant import plant_wall
        from ctr_sim.wall import Wall

        return plant_wall(Wall(self.wall_x, self.ke, self.friction, *self.wall_motion,
                               self.normal_angle, float(self.free_tip()[1])),
                          self.plant_model, self.rotation_error, self.wall_tilt)

    def make_plant(self):
        """The simulated robot (continuum interaction BVP, servos, tracker) at the start.

        Refuses a start with the tip already pressed into the wall.
        """
        from ctr_sim.plant import SimulatedRobot

        return SimulatedRobot(self.plant_tube(), self.wall_x, self.ke, self.initial_joints,
                              servo_time_constant=self.servo_time_constant,
                              joint_limits=self.joint_limits, tracker=self.tracker,
                              dt=1.0 / self.rate, wall=self.wall(),
                              refuse_initial_contact=True)

    @property
    def noise(self):
        """(position m, angle rad or None) of the tracker, for the estimators' covariances."""
        return (self.tracker.noise, self.tracker.angle_noise)

    def estimator_options(self, method=None, point_contact=None) -> dict:
        """Keyword arguments of the scenario's estimator besides its model and method (JSON-ready:
        the estimator node builds its estimator from them, ``ctr_bringup.parameters``).

        A point-contact estimator weighs the tracked position and angle by the scenario's
        tracker noise (the estimator's defaults when the tracker is noise-free).
        """
        noise = [float(self.noise[0]), self.noise[1]]
        if (method or self.estimator_method) == "model":
            known = self.ke_guess is None
            rate = self.rate if self.tracker.rate is None else min(self.tracker.rate, self.rate)
            return {"ke": float(self.ke if known else self.ke_guess), "ke_known": known,
                    "noise": noise, "contact_threshold": float(self.contact_threshold),
                    "touchdown_confidence": float(self.touchdown_confidence),
                    "sample_rate": float(rate), "mismatch_window": float(self.mismatch_window),
                    "wall_drift": float(self.wall_drift), "tare": float(self.tare),
                    "force_tolerance": float(self.force_tolerance)}
        options = {"noise": noise, "bandwidth": self.bandwidth, "rate": float(self.rate),
                   "tare": float(self.tare)}
        if self.point_contact if point_contact is None else point_contact:
            options["point_contact"] = True
            if self.tracker_noise > 0.0 and self.tracker_angle_noise > 0.0:
                options["tracker_noise"] = [float(self.tracker_noise),
                                            float(self.tracker_angle_noise)]
        return options

    def make_estimator(self, method=None, point_contact=None):
        """A fresh estimator on the scenario's PRB model (arguments override the file), or the
        model-based one on its tube, with :meth:`estimator_options`."""
        method = method or self.estimator_method
        options = self.estimator_options(method, point_contact)
        if method == "model":
            from ctr_estimator.model_based import ModelBasedEstimator

            return ModelBasedEstimator(self.tube, **options)
        from ctr_estimator.estimator import ForceEstimator

        return ForceEstimator(self.prb_model(), method=method, eta=self.eta, **options)

    def make_controller(self, estimator):
        """A HybridController for this scenario, reset to the initial joints."""
        controller = HybridController(
            estimator, self.reference, self.gains, architecture=self.architecture,
            working_mode=self.working_mode, rate=self.rate, joint_limits=self.joint_limits,
            limits=self.checked_limits(estimator),
            ke=self.ke if self.ke_guess is None else self.ke_guess,
            ke_known=self.ke_guess is None, contact_threshold=self.contact_threshold,
            approach_speed=self.approach_speed, joint_weights=self.joint_weights,
            tube=self.tube, touchdown_confidence=self.touchdown_confidence,
            ceiling_confidence=self.ceiling_confidence, force_sigma_limit=self.force_sigma_limit,
            guard=self.guard_channel(estimator))
        controller.reset(self.initial_joints)
        return controller

    def checked_limits(self, estimator):
        """The safety limits with the ceiling on the estimate where ``estimator`` reads a true
        force at the ceiling on the plant's tube over the joint limits
        (:func:`ctr_controller.safety.check_estimator`); InputError for an estimator that reads
        it under half, and less what its low-pass lags a force rising at k_e x the tip-speed
        limit (:func:`~ctr_controller.safety.filter_lag`). The model-based estimator (a filter
        over time) is not checked. Kept per estimator configuration."""
        from ctr_estimator.estimator import ForceEstimator

        from .safety import check_angles, check_estimator, filter_lag, validated_limits

        if not isinstance(estimator, ForceEstimator):
            return self.safety
        key = (estimator.method, estimator.eta, estimator.point_contact, id(estimator.model),
               repr(estimator.noise), estimator.bandwidth)
        checked = self._checked_limits
        if key not in checked:
            q3_values = [self.initial_joints[2]] if self.working_mode == "case1" else \
                sorted({*self.joint_limits[2].tolist(), float(self.initial_joints[2])})
            check = check_estimator(estimator, self.plant_tube(),
                                    check_angles(self.joint_limits[1], self.initial_joints[1]),
                                    q3_values, self.safety.force_ceiling, self.friction,
                                    self.normal_angle)
            lag = filter_lag(estimator.bandwidth, self.ke, self.safety.tip_speed)
            checked[key] = (estimator.model, validated_limits(
                self.safety, check, f"estimator.method: {estimator.method} "
                f"({self.prb_dof}-DoF PRB)", lag, estimator.bandwidth))
        return checked[key][1]

    def guard_channel(self, estimator):
        """Beside the model-based estimator, a deflection estimator on the scenario's PRB model
        as a second reading for the ceiling (:class:`ctr_controller.safety.GuardChannel`,
        checked as :meth:`checked_limits` does); None beside a deflection estimator (its own
        reading is checked) or when the PRB model misreads the tube."""
        from ctr_estimator.estimator import ForceEstimator

        from .safety import GuardChannel

        if isinstance(estimator, ForceEstimator):
            return None
        method = "known_normal" if self.tracker.position_only else "proposed"
        # read unfiltered (estimate, not observe): no low-pass lag to allow for
        second = ForceEstimator(self.prb_model(), method=method, eta=self.eta,
                                **{**self.estimator_options(method), "bandwidth": None})
        try:
            limit = self.checked_limits(second).estimate_limit
        except InputError:
            return None
        return GuardChannel(second, limit, self.touchdown_confidence)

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
        environment = {key: value for key, value in data.get("environment", {}).items()
                       if key not in ("wall_gap", "wall_x")}
        data["environment"] = {**environment, "wall_x": float(self.wall_x), "ke": self.ke}
        data["reference"] = {"force": trajectory_to_dict(self.reference.force),
                             "position": trajectory_to_dict(self.reference.position)}
        data["duration"] = self.duration
        return data


def _tube_key(tube):
    data = tube.to_dict()
    data.pop("name", None)
    return data


def _override_value(text):
    """A --set value: a number ('1e-6' too), true/false, null, a JSON list or mapping, or text."""
    import json

    if text in ("null", "~", "None"):
        return None
    if text in ("true", "True", "false", "False"):
        return text.lower() == "true"
    try:
        return json.loads(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def apply_overrides(data: dict, assignments) -> dict:
    """A copy of scenario ``data`` with ``KEY=VALUE`` assignments (dotted keys) applied.

    ``tracker.noise=1e-6`` sets a field of a section (a tracker preset name becomes
    ``{preset: NAME}`` first); ``duration=2`` a top-level key. The result is checked as a file
    is, so an error names the field and its range.
    """
    data = copy.deepcopy(data)
    for assignment in assignments or ():
        key, sep, text = str(assignment).partition("=")
        parts = key.strip().split(".")
        if not sep or not all(parts):
            raise InputError(f"--set: expected KEY=VALUE with a dotted KEY (e.g. "
                             f"tracker.noise=1e-6), got {assignment!r}")
        if parts[0] not in SECTIONS:
            raise InputError(f"--set {key}: unknown section {parts[0]!r}; known: "
                             f"{sorted(SECTIONS)}")
        target = data
        for depth, part in enumerate(parts[:-1]):
            child = target.get(part)
            if isinstance(child, str) and depth == 0 and part == "tracker":
                child = {"preset": child}
            if child is None:
                child = {}
            if not isinstance(child, dict):
                raise InputError(f"--set {key}: {'.'.join(parts[:depth + 1])} is not a "
                                 f"mapping")
            target[part] = child
            target = child
        target[parts[-1]] = _override_value(text.strip())
    return data


def load_scenario(name_or_path, overrides=None):
    """A :class:`Scenario` from a shipped name (e.g. ``case1-soft-a``) or a YAML path.

    ``overrides``: ``KEY=VALUE`` strings applied before the check (:func:`apply_overrides`).
    """
    if isinstance(name_or_path, Scenario):
        if overrides:
            data = apply_overrides(name_or_path.to_dict(), overrides)
            try:
                return Scenario(data, source=name_or_path.source)
            except InputError as err:
                raise InputError(f"--set: {err}") from None
        return name_or_path
    path = shipped_or_path(name_or_path, SCENARIO_DIR, "scenario", "scenario")
    try:
        return read_yaml(path, lambda data: Scenario(apply_overrides(data, overrides),
                                                     base_dir=path.parent, source=str(path)))
    except InputError as err:
        # name the file, not its whole path, first: scenario files live in the package
        raise InputError(str(err).replace(str(path), path.name, 1)) from None
