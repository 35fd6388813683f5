"""The PRB model file that ``ctr prb fit -o`` writes and the estimator loads.

One YAML file carries everything an estimator needs, SI units throughout::

    format: ctr-prb/1
    kind: fixed                  # or variable_length
    tube: {length: 0.027, flexural_rigidity: 8.88e-05, radius_of_curvature: 0.027}
    dof: 20
    # kind: fixed
    segment_lengths: [...]       # m
    stiffness: [...]             # N m/rad, k_1..k_n
    rest_angles: [...]           # rad, relative joint angles at no load
    tip_offset: 0.0              # rad, phi_{n+1}
    # kind: variable_length
    length_range: [0.01, 0.027]  # m, exposed lengths q3 the power laws were fitted on
    tip_joint: false             # true: last joint elastic at the tip, with power_law.k_tip
    power_law: {k1: {kappa: .., sigma: ..}, k2: {kappa: .., sigma: ..}}   # k = kappa q3^-sigma
    samples: {lengths: [...], k1: [...], k2: [...]}                       # the fitted points
    fit: {...}                   # optional: errors (Eq. 2.17, %), load grid, timing
"""
from pathlib import Path

import numpy as np

from ctr_sim.tube import Tube
from ctr_sim.validate import InputError, number, read_yaml, shipped_names, shipped_or_path

from .prb import PowerLaw, PRBModel, VariableLengthPRB, check_dof

#: PRB models shipped with the package, usable by name (e.g. ``ctr_inner_30dof``).
PRB_DIR = Path(__file__).parent / "data" / "prb"


def shipped_prb_models() -> list:
    """Names of the shipped PRB model files."""
    return shipped_names(PRB_DIR)


def resolve_prb(name_or_path) -> Path:
    """The file of a PRB model given by path or by the name of a shipped one."""
    return shipped_or_path(name_or_path, PRB_DIR, "prb file", "model")

FORMAT = "ctr-prb/1"


def to_dict(model, fit_info=None):
    """The YAML mapping of a PRBModel or VariableLengthPRB (plain floats and lists)."""
    data = {"format": FORMAT}
    if isinstance(model, PRBModel):
        data.update({"kind": "fixed", "tube": model.tube.to_dict(), "dof": model.dof,
                     "segment_lengths": [float(v) for v in model.segment_lengths],
                     "stiffness": [float(v) for v in model.stiffness],
                     "rest_angles": [float(v) for v in model.rest_angles],
                     "tip_offset": float(model.tip_offset)})
    elif isinstance(model, VariableLengthPRB):
        data.update({"kind": "variable_length", "tube": model.tube.to_dict(), "dof": model.dof,
                     "length_range": [float(v) for v in model.length_range],
                     "tip_joint": model.tip_joint,
                     "power_law": {name: {"kappa": float(law.kappa), "sigma": float(law.sigma)}
                                   for name, law in (("k1", model.k1_law), ("k2", model.k2_law),
                                                     ("k_tip", model.tip_law))
                                   if law is not None},
                     "samples": {key: [float(v) for v in model.samples[key]]
                                 for key in ("lengths", "k1", "k2", "k_tip")
                                 if key in model.samples}})
    else:
        raise InputError(f"model: expected a PRBModel or VariableLengthPRB, got "
                         f"{type(model).__name__}")
    if fit_info:
        data["fit"] = fit_info
    return data


def save_prb(path, model_or_variable, fit_info=None):
    """Write the model (and optional fit information) as YAML."""
    import yaml

    with open(path, "w", encoding="utf-8") as stream:
        yaml.safe_dump(to_dict(model_or_variable, fit_info), stream, sort_keys=False)


def _field(data, name, where):
    if name not in data:
        raise InputError(f"{where}{name}: required")
    return data[name]


def _numbers(value, name, size=None):
    try:
        array = np.asarray(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a list of numbers, got {value!r}") from None
    if array.size == 0 or not np.all(np.isfinite(array)):
        raise InputError(f"{name}: expected a non-empty list of finite numbers")
    if size is not None and array.size != size:
        raise InputError(f"{name}: expected {size} numbers (one per DoF), got {array.size}")
    return array


def from_dict(data):
    """Build the model from the YAML mapping; every field is checked with a named error."""
    if not isinstance(data, dict):
        raise InputError("prb file: expected a mapping")
    if data.get("format") != FORMAT:
        raise InputError(f"format: expected {FORMAT!r}, got {data.get('format')!r}")
    tube_data = _field(data, "tube", "")
    try:
        tube = Tube.from_dict(tube_data)
    except InputError as err:
        raise InputError(f"tube.{err}") from None
    try:
        dof = check_dof(_field(data, "dof", ""))
    except InputError as err:
        raise InputError(str(err)) from None
    kind = _field(data, "kind", "")
    if kind == "fixed":
        return PRBModel(tube, _numbers(_field(data, "segment_lengths", ""), "segment_lengths",
                                       dof),
                        _numbers(_field(data, "stiffness", ""), "stiffness", dof),
                        _numbers(_field(data, "rest_angles", ""), "rest_angles", dof),
                        number(_field(data, "tip_offset", ""), "tip_offset"))
    if kind == "variable_length":
        laws = _field(data, "power_law", "")
        if not isinstance(laws, dict):
            raise InputError("power_law: expected {k1: {kappa, sigma}, k2: {kappa, sigma}}")
        tip_joint = data.get("tip_joint", False)
        if not isinstance(tip_joint, bool):
            raise InputError(f"tip_joint: expected true or false, got {tip_joint!r}")
        parsed = {"k_tip": None}
        for name in ("k1", "k2", "k_tip") if tip_joint else ("k1", "k2"):
            law = _field(laws, name, "power_law.")
            if not isinstance(law, dict):
                raise InputError(f"power_law.{name}: expected {{kappa: number, sigma: number}}")
            kappa = number(_field(law, "kappa", f"power_law.{name}."),
                            f"power_law.{name}.kappa")
            if kappa <= 0.0:
                raise InputError(f"power_law.{name}.kappa: expected a number > 0, got {kappa!r}")
            parsed[name] = PowerLaw(kappa, number(_field(law, "sigma", f"power_law.{name}."),
                                                   f"power_law.{name}.sigma"))
        length_range = _numbers(_field(data, "length_range", ""), "length_range", 2)
        samples = data.get("samples") or {}
        return VariableLengthPRB(tube, dof, parsed["k1"], parsed["k2"], tuple(length_range),
                                 {k: list(v) for k, v in samples.items()}
                                 if isinstance(samples, dict) else {}, parsed["k_tip"])
    raise InputError(f"kind: expected 'fixed' or 'variable_length', got {kind!r}")


def load_prb(path):
    """Read a model file written by :func:`save_prb` (``ctr prb fit -o``), or a shipped one by
    name."""
    return read_yaml(resolve_prb(path), from_dict)
