"""Random scenarios for ``ctr fuzz``: valid ones inside the documented ranges, invalid ones outside.

A case is a pure function of its seed (:func:`make_case`): ``scripts/fuzz --replay SEED``
reproduces any failure. Valid cases draw the fields :mod:`ctr_controller.scenario_sections` reads
(``SECTIONS``) from its documented ranges, narrowed for short runs: the wall a few ticks of
approach ahead of the tip, 0.05-0.3 s of simulated time, PRB models of 6-20 DoF fitted on load,
moving walls beyond their amplitude and slower than the tip can back off (the reader refuses
them otherwise). Invalid cases break one thing of a valid one: a field's range or type, a
section missing or unknown, or the file (not UTF-8, cut short, empty, a directory).
"""
import copy
import math
import random
from dataclasses import dataclass

import yaml

from ctr_controller.controller import WORKING_MODES
from ctr_controller.laws import ARCHITECTURES
from ctr_controller.safety import FORCE_CEILING, TIP_SPEED
from ctr_controller.scenario_sections import ESTIMATOR_METHODS, SECTIONS

#: Shipped tubes (ctr_sim/data/tubes) and their lengths in m: joints drawn without loading them.
SHIPPED_TUBES = {"ctr_inner": 0.027, "ctr_outer": 0.0265, "variable_curvature": 0.027,
                 "catheter": 0.050, "catheter_variable_stiffness": 0.050}
#: The shipped PRB model (ctr_estimator/data/prb) of ``ctr_inner``: dof and q3 range in m.
SHIPPED_PRB = ("ctr_inner_30dof", 30, (0.010, 0.027))
KE_LIMITS = (1.0, 1e7)              # N/m, the fuzzed wall stiffness (log-uniform)
DURATION_LIMITS = (0.05, 0.3)       # s of simulated time per run
MAX_TICKS = 400                     # ticks per run at most (duration x rate)
RATE_LIMITS = (250.0, 2000.0)       # Hz
#: The continuum estimator costs the most per tick (up to 2 ms a solve): fewer, shorter runs.
CONTINUUM_SHARE = 0.1
CONTINUUM_MAX_TICKS = 100
INVALID_FRACTION = 0.3
#: DoF of a PRB model fitted on load (fixed; variable length, a fit per length): fewer misread
#: most tubes so far that safety.check_estimator refuses them; a 20-DoF fit takes under 1 s.
FITTED_DOF = (8, 20)
VARIABLE_DOF = (6, 12)
MAX_MOTION = 2e-5                   # m, amplitude of a moving wall
#: A low-pass on the estimate may lag a force rising at k_e x tip speed by this share of the
#: ceiling (the reader refuses over half: ctr_controller.safety.filter_lag).
LAG_SHARE = 0.25
#: A moving wall starts this many amplitudes from the tip at least (it may not reach the start).
MOTION_GAP_MARGIN = 1.01
DELETE = object()                   # a mutation that removes the field


@dataclass
class Case:
    """One fuzz case.

    seed : int
        Everything below follows from it.
    valid : bool
        Whether the scenario is meant to load.
    label : str
        What was drawn (valid) or broken (invalid), e.g. ``environment.ke=-1.0``.
    data : object
        The scenario mapping (or whatever an invalid case puts in its place).
    file : str or None
        ``None``: the mapping is written as YAML and read back with ``load_scenario``;
        ``"direct"``: passed to ``Scenario(data)``; ``"binary"``, ``"truncated"``, ``"empty"``,
        ``"directory"``: the scenario file is broken that way.
    ticks : int
        Ticks the run is expected to take (for its time budget).
    """

    seed: int
    valid: bool
    label: str
    data: object
    file: str | None = None
    ticks: int = 0

    def to_dict(self):
        return {"seed": self.seed, "valid": self.valid, "label": self.label,
                "file": self.file, "ticks": self.ticks, "scenario": self.data}


def _log_uniform(rng, low, high):
    return math.exp(rng.uniform(math.log(low), math.log(high)))


def _random_tube(rng):
    """A random valid tube mapping (the format of ctr_sim.tube)."""
    length = rng.uniform(0.012, 0.05)
    tube = {"name": "fuzz tube", "length": length}
    # EI >= ~1e-5 N m^2: softer tubes take minutes of PRB fitting on load (fuzz-findings.md)
    if rng.random() < 0.5:
        outer = rng.uniform(0.36e-3, 0.9e-3)
        tube.update({"youngs_modulus": rng.uniform(40e9, 80e9), "outer_diameter": outer,
                     "inner_diameter": outer * rng.uniform(0.0, 0.7)})
    else:
        base = _log_uniform(rng, 1.5e-5, 5e-4)
        tube["flexural_rigidity"] = base if rng.random() < 0.6 else \
            {"base": base, "tip": base * rng.uniform(0.6, 1.0)}
    shape = rng.random()
    if shape < 0.2:
        tube["radius_of_curvature"] = None
    elif shape < 0.7:
        tube["radius_of_curvature"] = rng.uniform(0.6, 5.0) * length
    else:
        tube["radius_of_curvature"] = {"base": rng.uniform(0.6, 5.0) * length,
                                       "tip": rng.uniform(0.3, 5.0) * length}
    return tube, length


def _trajectory(rng, scale, positive):
    """A random trajectory mapping (ctr_controller.trajectory) of values about ``scale``."""
    def value():
        return rng.uniform(0.0 if positive else -scale, scale)

    kind = rng.choice(("constant", "ramp", "exponential", "cosine"))
    if kind == "constant":
        return {"type": kind, "value": value()}
    if kind == "ramp":
        return {"type": kind, "start": value() * 0.1, "final": value(),
                "duration": rng.uniform(0.02, 2.0)}
    if kind == "exponential":
        return {"type": kind, "start": value() * 0.1, "final": value(),
                "time_constant": rng.uniform(0.02, 3.0)}
    return {"type": kind, "start": value() * 0.1, "amplitude": value() * 0.5,
            "period": rng.uniform(0.1, 5.0)}


def _bandwidth(rng, rate, force_rate):
    """A low-pass bandwidth (Hz) of the estimate under the reader's cap (rate / 2 pi) whose lag of
    a force rising at ``force_rate`` (N/s) the ceiling check accepts; None when none is."""
    top = 0.9 * rate / (2.0 * math.pi)
    low = max(1.0, force_rate / (2.0 * math.pi))
    share = rng.random()            # drawn either way, so that the later draws stay the same
    return None if low > top else low * (top / low) ** share


def _wall_motion(rng, tip_speed):
    """A wall motion the scenario reader accepts: peak speed 2 pi f A under the tip speed."""
    frequency = rng.uniform(0.0, 20.0)
    top = MAX_MOTION if frequency == 0.0 else \
        min(MAX_MOTION, tip_speed / (2.0 * math.pi * frequency))
    return {"amplitude": rng.uniform(0.0, top), "frequency": frequency}


def _optional(data, section, values):
    """Add the optional ``values`` to ``data[section]`` that the scenario reader has."""
    known = SECTIONS.get(section) or set()
    target = data.setdefault(section, {})
    target.update({key: value for key, value in values.items() if key in known})


def _tracker(rng, rate, method, point_contact):
    """A tracker mapping: ideal, a little noise, or a preset with fields over it."""
    tracker = {"latency": rng.randint(0, 3) / rate, "seed": rng.randint(0, 2**31)}
    kind = rng.random()
    if kind < 0.4:
        tracker.update({"noise": 0.0, "angle_noise": 0.0})
    elif kind < 0.85:
        tracker.update({"noise": _log_uniform(rng, 1e-9, 2e-6),
                        "angle_noise": rng.uniform(0.0, 1e-4)})
        if rng.random() < 0.3:
            tracker.update({"rate": rng.uniform(100.0, rate), "dropout": rng.uniform(0.0, 0.05),
                            "outlier_rate": rng.uniform(0.0, 0.01),
                            "outlier_size": rng.uniform(0.0, 1e-5)})
    else:
        # a device preset; the position-only OCT needs an estimator that does without the angle
        angle_free = method in ("known_normal", "model") or point_contact
        tracker["preset"] = rng.choice(["optical", "em"] + ["oct"] * angle_free)
    return {key: value for key, value in tracker.items() if key in (SECTIONS["tracker"] or ())}


def _gains(rng):
    def loop(kd):
        kp = rng.uniform(20.0, 300.0)
        gains = {"kp": kp, "ki": kp**2 / 4.0 * rng.uniform(0.5, 2.0)}
        if kd and rng.random() < 0.3:
            gains["kd"] = rng.uniform(0.0, 0.01)
        return gains

    return {"force": loop(True), "position": loop(False), "normal_kp": rng.uniform(0.0, 30.0)}


def _joints_and_prb(rng, tube_name, length, mode):
    """Initial joints, limits and a PRB section that covers the exposed lengths the run uses."""
    use_shipped_prb = tube_name == "ctr_inner" and rng.random() < 0.7
    q3_low, q3_high = SHIPPED_PRB[2] if use_shipped_prb else (0.35 * length, length)
    q3 = rng.uniform(q3_low, q3_high)
    initial = [rng.uniform(0.0, 0.02), rng.uniform(-1.0, 0.5), q3]
    limits = [[initial[0] - rng.uniform(0.0, 0.01), initial[0] + rng.uniform(0.001, 0.02)],
              [initial[1] - rng.uniform(0.05, 0.5), initial[1] + rng.uniform(0.05, 0.5)],
              [rng.uniform(q3_low, q3), rng.uniform(q3, q3_high)]]
    if use_shipped_prb:
        prb = {"dof": SHIPPED_PRB[1], "file": SHIPPED_PRB[0]}
    elif mode == "case1":
        prb = {"dof": rng.randint(*FITTED_DOF)}
    else:   # q3 moves: a variable-length fit over the q3 limits
        low, high = limits[2]
        if high - low < 1e-4:
            limits[2] = [low, min(low + 1e-3, length)]
            high = limits[2][1]
        prb = {"dof": rng.randint(*VARIABLE_DOF), "lengths": [low, high, rng.randint(2, 3)]}
    joints = {"initial": initial, "limits": limits,
              "servo_time_constant": rng.uniform(0.0, 0.003)}
    return joints, prb


def valid_scenario(rng, seed):
    """A random scenario every field of which lies in its documented range; (data, ticks)."""
    if rng.random() < 0.6:
        tube_name = rng.choice(sorted(SHIPPED_TUBES))
        tube, length = tube_name, SHIPPED_TUBES[tube_name]
    else:
        tube_name = None
        tube, length = _random_tube(rng)
    mode = rng.choice(sorted(WORKING_MODES))
    joints, prb = _joints_and_prb(rng, tube_name, length, mode)
    ceiling = rng.uniform(1e-3, FORCE_CEILING)
    tip_speed = rng.uniform(1e-4, TIP_SPEED)
    approach = rng.uniform(0.3, 1.0) * tip_speed
    method = "continuum" if rng.random() < CONTINUUM_SHARE else \
        rng.choice([m for m in ESTIMATOR_METHODS if m != "continuum"])
    rate = rng.uniform(*RATE_LIMITS)
    max_ticks = CONTINUUM_MAX_TICKS if method == "continuum" else MAX_TICKS
    duration = min(rng.uniform(*DURATION_LIMITS), max_ticks / rate)
    ke = _log_uniform(rng, *KE_LIMITS)
    controller = {"working_mode": mode, "architecture": rng.choice(sorted(ARCHITECTURES)),
                  "rate": rate, "contact_threshold": rng.uniform(5e-6, 0.2 * ceiling),
                  "approach_speed": approach,
                  "ke_guess": None if rng.random() < 0.6 else
                  min(max(ke * 10 ** rng.uniform(-1.0, 1.0), KE_LIMITS[0]), KE_LIMITS[1])}
    if mode == "redundant" and rng.random() < 0.5:
        controller["joint_weights"] = [rng.uniform(0.1, 10.0) for _ in range(3)]
    point_contact = rng.random() < 0.2
    above = rng.random() < 0.1
    if above:   # the named opt-in above the retinal limit
        ceiling = rng.uniform(FORCE_CEILING, 3.0 * FORCE_CEILING)
    data = {
        "name": f"fuzz-{seed}", "description": "ctr fuzz case", "duration": duration,
        "prb": prb,
        "estimator": {"method": method, "eta": rng.uniform(0.0, 1.0),
                      "point_contact": point_contact},
        # the wall a fraction of the run's approach travel ahead: most runs touch it
        "environment": {"wall_gap": approach * duration * rng.uniform(0.0, 0.6), "ke": ke},
        "controller": controller,
        "gains": _gains(rng),
        "reference": {"force": _trajectory(rng, 1.5 * ceiling, positive=True),
                      "position": _trajectory(rng, 2e-4, positive=False)},
        "safety": {"force_ceiling": ceiling, "tip_speed": tip_speed},
        "joints": joints,
        "tracker": _tracker(rng, rate, method, point_contact),
        "evaluation": {"settle_time": rng.uniform(0.0, 0.1)},
    }
    _optional(data, "estimator", {
        "bandwidth": None if rng.random() < 0.5 else
        _bandwidth(rng, rate, ke * tip_speed / (LAG_SHARE * ceiling)),
        "wall_drift": rng.uniform(0.0, 1e-5) if rng.random() < 0.3 else 0.0,
        "mismatch_window": rng.uniform(0.05, 1.0)})
    _optional(data, "environment", {
        "friction": rng.uniform(0.0, 0.5) if rng.random() < 0.3 else 0.0,
        "normal_angle": rng.uniform(-0.3, 0.3) if rng.random() < 0.3 else 0.0,
        "motion": _wall_motion(rng, tip_speed) if rng.random() < 0.2 else
        {"amplitude": 0.0, "frequency": 0.0}})
    environment = data["environment"]
    if "motion" in environment:   # the wall's nearest excursion is the gap the approach sees
        environment["wall_gap"] += environment["motion"]["amplitude"] * MOTION_GAP_MARGIN / \
            math.cos(environment.get("normal_angle", 0.0))
    _optional(data, "controller", {
        "touchdown_confidence": rng.uniform(0.5, 5.0),
        "ceiling_confidence": rng.uniform(0.0, 10.0),
        "force_sigma_limit": min(rng.uniform(0.1, 1.0) * ceiling, FORCE_CEILING)})
    _optional(data, "safety", {"above_retinal_limit": above})
    if rng.random() < 0.15:   # a plant unlike the model the estimator was fitted to; small, as
        # the wall gap is from the model's tip and a plant tip inside the wall is refused
        _optional(data, "plant", {"ei_scale": rng.uniform(0.99, 1.01),
                                  "curvature_scale": rng.uniform(0.995, 1.005)})
    data["tube"] = tube   # last, so that a file cut short always loses a required section
    _check_fields(data)
    return data, int(round(duration * rate))


def _check_fields(data):
    """Refuse to generate a field the scenario reader does not have (it was renamed)."""
    unknown = [key for key in data if key not in SECTIONS]
    unknown += [f"{key}.{name}" for key, value in data.items()
                if isinstance(value, dict) and SECTIONS.get(key) is not None
                for name in set(value) - SECTIONS[key]]
    if unknown:
        raise RuntimeError(f"fuzz_cases generates fields the scenario reader lacks: "
                           f"{sorted(unknown)} (see ctr_controller.scenario_sections)")


# -- invalid cases ------------------------------------------------------------------------------
def _bad_numbers(low=None, high=None):
    """Values a number field in [low, high] must refuse."""
    values = [math.nan, math.inf, -math.inf, "abc", None, True, [1.0], {"a": 1}]
    if low is not None:
        values += [low - abs(low) - 1.0, low - 1e-3 * max(abs(low), 1e-9)]
    if high is not None:
        values += [high * 10.0 + 1.0, 1e300]
    return values


#: (field path, values it must refuse). A path of one key is a top-level field.
MUTATIONS = (
    (("environment", "ke"), _bad_numbers(1e-3, 1e9) + [0.0]),
    (("environment", "wall_gap"), _bad_numbers(None, 0.01) + [-1e-3, -1e-5, 0.02]),
    (("environment", "wall_x"), [math.nan, "far", None]),
    (("safety", "force_ceiling"), _bad_numbers(0.0, FORCE_CEILING) + [7.5e3, 0.1, 0.0]),
    (("safety", "above_retinal_limit"), ["yes", 1, None]),
    # null is a valid bandwidth (unfiltered)
    (("estimator", "bandwidth"), [v for v in _bad_numbers(0.0, 1e4) if v is not None] + [0.0]),
    (("estimator", "wall_drift"), _bad_numbers(0.0, 1e-4)),
    (("estimator", "mismatch_window"), _bad_numbers(0.01, 10.0) + [0.0]),
    (("environment", "friction"), _bad_numbers(0.0, 1.0)),
    (("environment", "normal_angle"), _bad_numbers(-0.5, 0.5)),
    (("environment", "motion"), ["fast", {"amplitude": 1e-2, "frequency": 1.0},
                                 {"amplitude": 1e-5, "frequency": -1.0},
                                 {"amplitude": 1e-5, "period": 1.0},
                                 # onto the start tip; faster than the tip can back off
                                 {"amplitude": 5e-4, "frequency": 0.1},
                                 {"amplitude": 1e-4, "frequency": 50.0}]),
    (("controller", "touchdown_confidence"), _bad_numbers(0.0, 10.0)),
    (("controller", "force_sigma_limit"), _bad_numbers(0.0, FORCE_CEILING) + [0.0]),
    (("tracker", "preset"), ["xray", None, 3]),
    (("tracker", "rate"), [0.0, -10.0, 1e6, "fast", math.nan]),
    (("tracker", "dropout"), [1.0, -0.1, math.nan]),
    (("tracker", "outlier_rate"), [1.5, -0.1]),
    (("tracker", "outlier_size"), [1.0, -1e-3]),
    (("tracker",), ["xray", 5, [1.0]]),
    (("plant", "ei_scale"), [0.1, 5.0, 0.0, math.nan, "x"]),
    (("plant", "curvature_scale"), [0.49, 2.01, None]),
    (("plant", "mass"), [1.0]),
    (("safety", "tip_speed"), _bad_numbers(0.0) + [0.0, -1e-4]),
    (("controller", "rate"), _bad_numbers(1.0, 1e5) + [0.0]),
    (("controller", "working_mode"), ["case3", 1, None]),
    (("controller", "architecture"), ["serial", [], None]),
    (("controller", "contact_threshold"), _bad_numbers(0.0, FORCE_CEILING) + [0.0]),
    (("controller", "approach_speed"), _bad_numbers(0.0, TIP_SPEED) + [0.0]),
    (("controller", "ke_guess"), [math.nan, math.inf, "abc", True, [1.0], 0.0, -5.0, 1e10]),
    (("controller", "joint_weights"), [[1.0, 1.0], [1.0, -1.0, 1.0], [0.0, 1.0, 1.0], "1"]),
    (("controller", "speed"), [1.0]),
    (("gains", "force", "kp"), _bad_numbers(0.0) + [DELETE]),
    (("gains", "position", "ki"), _bad_numbers(0.0) + [DELETE]),
    (("gains", "force", "kx"), [1.0]),
    (("gains", "normal_kp"), _bad_numbers(0.0)),
    (("gains", "force"), [None, 5.0, [1, 2]]),
    (("reference", "force", "type"), ["sine", None, 3]),
    (("reference", "position"), [None, 1.0, {"type": "cosine", "start": 0.0}, DELETE]),
    (("reference", "force", "start"), [math.nan, "x", None]),
    (("reference", "position", "start"), [1.0, -1.0, 0.1]),   # outside the workspace
    (("joints", "initial"), [[0.0, 0.0], [0.01, -0.3, 1.0], [0.01, math.nan, 0.02], DELETE,
                             "0.01 0 0.02"]),
    (("joints", "limits"), [[[0.0, 0.03]], [[0.03, 0.0], [-1.0, 1.0], [0.01, 0.027]],
                            [[0.0, 0.03], [-7.0, 7.0], [0.01, 0.027]],
                            [[0.0, 0.03], [-1.0, 1.0], [0.0, 0.027]],
                            [[0.0, 0.03], [-1.0, 1.0], [0.01, 10.0]], "wide"]),
    (("joints", "servo_time_constant"), _bad_numbers(0.0, 1.0)),
    (("prb", "dof"), [0, 201, 2.5, True, "30", -3, DELETE]),
    (("prb", "file"), ["no_such_model", "/", "ctr_inner"]),
    (("prb", "lengths"), [[0.02, 0.01, 3], [0.01, 0.02, 1], [0.01, 0.02, 2.5], [0.0, 0.02, 3],
                          [0.01, 10.0, 3], [0.01, 0.02]]),
    (("estimator", "method"), ["kalman", None, 0]),
    (("estimator", "eta"), _bad_numbers(-10.0, 10.0)),
    (("estimator", "point_contact"), ["yes", 1, None]),
    (("tracker", "noise"), _bad_numbers(0.0, 0.01)),
    (("tracker", "angle_noise"), _bad_numbers(0.0, 1.0)),
    (("tracker", "latency"), _bad_numbers(0.0, 1.0)),
    (("tracker", "seed"), [-1, 1.5, "0", True, None]),
    (("evaluation", "settle_time"), _bad_numbers(0.0, 60.0)),
    (("duration",), _bad_numbers(0.0, 3600.0) + [0.0, DELETE]),
    (("tube",), [None, 5, [], "no_such_tube", "/", {"length": 0.02},
                 {"length": -0.02, "flexural_rigidity": 1e-5},
                 {"length": 0.02, "flexural_rigidity": 1e-5, "colour": "red"},
                 {"length": 0.02, "youngs_modulus": 7e10, "outer_diameter": 4e-4,
                  "inner_diameter": 5e-4},
                 {"length": 0.02, "flexural_rigidity": 1e-5, "radius_of_curvature": 0.0},
                 {"length": 0.02, "flexural_rigidity": {"base": 1e-5}},
                 {"length": 0.02, "flexural_rigidity": 1e-5, "youngs_modulus": 7e10}]),
    (("environment",), [DELETE, None, [1.0]]),
    (("controller",), [DELETE, "fast"]),
    (("joints",), [DELETE]),
    (("colour",), ["red"]),
)
FILE_BREAKS = ("binary", "truncated", "empty", "directory", "not_a_mapping")


def _mutate(data, path, value):
    target = data
    for key in path[:-1]:
        if not isinstance(target.get(key), dict):
            target[key] = {}
        target = target[key]
    if value is DELETE:
        target.pop(path[-1], None)
    else:
        target[path[-1]] = value


def _exists(path):
    """A mutation of a field the reader has (or of a field meant to be unknown)."""
    if path[0] not in SECTIONS:
        return path == ("colour",)
    fields = SECTIONS[path[0]]
    return len(path) == 1 or fields is None or path[1] in fields or \
        path in (("controller", "speed"), ("plant", "mass")) or path[0] == "gains"


def invalid_case(rng, seed):
    """A valid scenario with one thing broken (a field, a section or the file)."""
    data, ticks = valid_scenario(rng, seed)
    if rng.random() < 0.1:
        kind = rng.choice(FILE_BREAKS)
        if kind == "not_a_mapping":
            return Case(seed, False, f"file:{kind}", rng.choice([[1, 2], "scenario", 3.0]))
        return Case(seed, False, f"file:{kind}", data, file=kind)
    path, values = rng.choice([m for m in MUTATIONS if _exists(m[0])])
    value = rng.choice(values)
    _mutate(data, path, value)
    if path == ("safety", "force_ceiling"):   # above the retinal limit: invalid without the
        data["safety"].pop("above_retinal_limit", None)   # opt-in
    shown = "<deleted>" if value is DELETE else repr(value)
    # most through a YAML file as `ctr sim run` reads it; some straight to Scenario (YAML
    # cannot carry every Python value, e.g. a NaN read back is still NaN but a dict key order is)
    return Case(seed, False, f"{'.'.join(path)}={shown}", data,
                file="direct" if rng.random() < 0.3 else None, ticks=ticks)


def make_case(seed: int) -> Case:
    """The fuzz case of ``seed`` (valid with probability 1 - INVALID_FRACTION)."""
    rng = random.Random(seed)
    if rng.random() < INVALID_FRACTION:
        return invalid_case(rng, seed)
    data, ticks = valid_scenario(rng, seed)
    label = (f"{data['controller']['working_mode']}/{data['controller']['architecture']}/"
             f"{data['estimator']['method']} k_e={data['environment']['ke']:.3g}")
    return Case(seed, True, label, data, file="direct" if rng.random() < 0.5 else None,
                ticks=ticks)


def scenario_bytes(case: Case) -> bytes:
    """The scenario file of ``case`` (YAML, or broken as ``case.file`` says)."""
    text = yaml.safe_dump(copy.deepcopy(case.data), sort_keys=False)
    if case.file == "binary":
        return b"\xff\xfe\x00name: \x80\x81" + text.encode()[:40]
    if case.file == "truncated":
        # everything before the last section (tube) at most: a required section is lost
        cut = text.rindex("\ntube:")
        return text.encode()[:random.Random(case.seed).randint(0, cut)]
    if case.file == "empty":
        return b""
    return text.encode()
