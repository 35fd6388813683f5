"""The tracker and wall of a plant from text, as the simulator node's parameters give them."""
import json

from .tracker import TrackerModel, tracker_model
from .validate import InputError
from .wall import Wall


def named_or_mapping(text: str, field: str):
    """A name, a mapping (text starting with ``{``: JSON) or None (empty text)."""
    if not text.startswith("{"):
        return text or None
    try:
        return json.loads(text)
    except ValueError as err:
        raise InputError(f"{field}: not a JSON mapping ({err})") from None


#: Keys of the simulator's ``wall`` mapping that choose the plant's model, not the wall's fields
#: (``plant.model``, ``plant.rotation_error``, ``plant.wall_tilt`` of a scenario).
PLANT_KEYS = ("model", "rotation_error", "wall_tilt")


def plant_options(tracker: str, wall: str, wall_x: float, ke: float):
    """(TrackerModel or None, wall) of a tracker preset name or JSON mapping of its fields
    (:func:`ctr_sim.tracker.tracker_model`; empty: None) and a JSON mapping of the wall's fields
    besides ``wall_x`` and ``ke`` (:class:`ctr_sim.wall.Wall`; empty: a still plate), with
    :data:`PLANT_KEYS` for a spatial plant (:func:`ctr_sim.spatial_plant.plant_wall`)."""
    from .spatial_plant import plant_wall

    spec = named_or_mapping(tracker, "tracker")
    model: TrackerModel | None = None if spec is None else tracker_model(spec)
    fields = named_or_mapping(wall, "wall") or {}
    if not isinstance(fields, dict):
        raise InputError(f"wall: expected a JSON mapping of the wall's fields, got {wall!r}")
    plant = {key: fields.pop(key) for key in PLANT_KEYS if key in fields}
    try:
        return model, plant_wall(Wall(float(wall_x), float(ke), **fields), **plant)
    except TypeError as err:
        raise InputError(f"wall: {err}") from None
