"""Message types by name, and messages to/from plain values (what rosidl_runtime_py offers).

``rosidl_runtime_py`` is not among the ROS wheels, so this is the small equivalent: type lookup by
``pkg/msg/Name``, a recursive field setter that validates as it goes (generated messages do not
check field types by default in Jazzy), and conversion to ordered dicts for YAML, CSV and JSON.
No rclpy node is needed here; only the generated message packages are imported.
"""

from __future__ import annotations

import array
import importlib
import math
from typing import Any, Callable, Iterator

import numpy as np
import rosidl_parser.definition as idl

from ctr_sim.validate import InputError

_INT_RANGES = {
    "int8": (-(2**7), 2**7 - 1),
    "uint8": (0, 2**8 - 1),
    "int16": (-(2**15), 2**15 - 1),
    "uint16": (0, 2**16 - 1),
    "int32": (-(2**31), 2**31 - 1),
    "uint32": (0, 2**32 - 1),
    "int64": (-(2**63), 2**63 - 1),
    "uint64": (0, 2**64 - 1),
    "octet": (0, 255),
    "char": (0, 255),
}
_FLOAT_TYPES = {"float", "double", "long double"}


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``'pkg/msg/Name'`` or ``'pkg/Name'`` -> ``('pkg', 'msg', 'Name')``."""
    parts = type_name.strip().split("/")
    if len(parts) == 2:
        parts.insert(1, "msg")
    if len(parts) != 3 or not all(parts) or parts[1] != "msg":
        raise InputError(
            f"message type {type_name!r}: expected 'package/msg/Name' "
            "(e.g. ctr_interfaces/msg/TaskReference)"
        )
    return parts[0], parts[1], parts[2]


def get_message(type_name: str) -> type:
    """The generated message class of ``pkg/msg/Name`` (or ``pkg/Name``).

    Raises
    ------
    InputError
        When the package or the message is not installed.
    """
    pkg, sub, name = split_type_name(type_name)
    try:
        module = importlib.import_module(f"{pkg}.{sub}")
    except ModuleNotFoundError as err:
        raise InputError(
            f"message type {type_name!r}: package {pkg!r} is not installed ({err})"
        ) from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type) or not hasattr(cls, "get_fields_and_field_types"):
        known = sorted(n for n in dir(module) if not n.startswith("_") and n[:1].isupper())
        raise InputError(
            f"message type {type_name!r}: no message {name!r} in {pkg}/{sub} "
            f"(known: {', '.join(known) or 'none'})"
        )
    return cls


def type_name_of(msg_or_cls) -> str:
    """``'pkg/msg/Name'`` of a message instance or class."""
    cls = msg_or_cls if isinstance(msg_or_cls, type) else type(msg_or_cls)
    pkg, sub = cls.__module__.split(".")[:2]
    return f"{pkg}/{sub}/{cls.__name__}"


def fields(cls) -> Iterator[tuple[str, Any]]:
    """``(field name, rosidl_parser type)`` of a message class, in declaration order."""
    return zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES)


def class_of(namespaced: idl.NamespacedType) -> type:
    """Message class of a nested field type."""
    return get_message("/".join((*namespaced.namespaces, namespaced.name)))


# ----------------------------------------------------------------------------- message -> values
def message_to_ordereddict(
    msg, *, truncate_length: int | None = None, no_arr: bool = False, no_str: bool = False
) -> dict:
    """Field values of ``msg`` as nested (insertion-ordered) dicts, lists and scalars.

    ``truncate_length`` shortens strings and sequences (an ``'...'`` marks the cut), ``no_arr`` and
    ``no_str`` replace arrays/strings with a ``<sequence type: ..., length: N>`` note, as
    ``ros2 topic echo`` does.
    """
    out = {}
    for name, slot in fields(type(msg)):
        out[name] = _value(getattr(msg, name), slot, truncate_length, no_arr, no_str)
    return out


def _value(value, slot, truncate_length, no_arr, no_str):
    if isinstance(slot, idl.NamespacedType):
        return message_to_ordereddict(
            value, truncate_length=truncate_length, no_arr=no_arr, no_str=no_str
        )
    if isinstance(slot, idl.AbstractNestedType):
        if no_arr:
            kind, element = _sequence_kind(slot), _element_name(slot.value_type)
            return f"<{kind} type: {element}, length: {len(value)}>"
        items = list(value.tolist() if isinstance(value, np.ndarray) else value)
        cut = truncate_length is not None and len(items) > truncate_length
        if cut:
            items = items[:truncate_length]
        items = [_value(v, slot.value_type, truncate_length, no_arr, no_str) for v in items]
        return items + ["..."] if cut else items
    if isinstance(slot, idl.AbstractGenericString):
        if no_str:
            return f"<string length: {len(value)}>"
        if truncate_length is not None and len(value) > truncate_length:
            return value[:truncate_length] + "..."
        return value
    if isinstance(value, bytes):  # octet fields hold a 1-byte bytes object
        return value[0] if len(value) == 1 else list(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def _sequence_kind(slot) -> str:
    return "array" if isinstance(slot, idl.Array) else "sequence"


def _element_name(slot) -> str:
    if isinstance(slot, idl.NamespacedType):
        return "/".join((*slot.namespaces, slot.name))
    if isinstance(slot, idl.AbstractGenericString):
        return "string"
    return getattr(slot, "typename", type(slot).__name__)


def values_to_yaml(values) -> str:
    """YAML block text of message values, field order kept (what ``ros2 topic echo`` prints)."""
    import yaml

    dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)  # libyaml: 4x faster, same text
    text = yaml.dump(
        values,
        Dumper=dumper,
        sort_keys=False,
        allow_unicode=True,
        default_flow_style=False,
        width=1 << 30,
    )
    return text[:-4] if text.endswith("\n...\n") else text  # a lone scalar gets a document end mark


def values_to_csv(values) -> str:
    """All leaf values, depth first, joined by commas (``ros2 topic echo --csv``)."""
    return ",".join(str(v) for v in _leaves(values))


def _leaves(value):
    if isinstance(value, dict):
        value = list(value.values())
    if isinstance(value, list):
        for v in value:
            yield from _leaves(v)
    else:
        yield value


def jsonable(value):
    """``value`` with non-finite floats as None, so ``json.dumps`` writes valid JSON."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, list):
        return [jsonable(v) for v in value]
    return value


def pick_field(values: dict, path: str | None):
    """``values`` or the member at the dotted ``path`` (``header.stamp``), for ``echo --field``."""
    if not path:
        return values
    node = values
    for i, key in enumerate(path.split(".")):
        if not isinstance(node, dict) or key not in node:
            here = ".".join(path.split(".")[:i]) or "the message"
            known = ", ".join(node) if isinstance(node, dict) else "none"
            raise InputError(f"--field {path!r}: {here} has no field {key!r} (fields: {known})")
        node = node[key]
    return node


# ----------------------------------------------------------------------------- values -> message
def set_message_fields(
    msg, values: dict | None, *, now: Callable[[], Any] | None = None, _path: str = ""
):
    """Set the fields of ``msg`` from a (YAML-loaded) mapping; unset fields keep their defaults.

    Nested messages take mappings, sequences take lists, numbers are range-checked for their type.
    As in ``ros2 topic pub``, a ``std_msgs/Header`` given as ``'auto'`` gets the current time stamp
    and a ``builtin_interfaces/Time`` given as ``'now'`` the current time, both from ``now()``
    (a callable returning a ``builtin_interfaces/Time``).

    Raises
    ------
    InputError
        Naming the field path, the expected type and the value given.
    """
    if values is None:
        return msg
    if not isinstance(values, dict):
        raise InputError(f"{_path or 'message'}: expected a mapping of field names, got {values!r}")
    slots = dict(fields(type(msg)))
    for name, value in values.items():
        path = f"{_path}.{name}" if _path else str(name)
        if name not in slots:
            raise InputError(
                f"{path}: {type_name_of(msg)} has no such field (fields: {', '.join(slots)})"
            )
        setattr(msg, name, _converted(getattr(msg, name), slots[name], value, path, now))
    return msg


def _converted(current, slot, value, path, now):
    if isinstance(slot, idl.NamespacedType):
        type_name = "/".join((*slot.namespaces, slot.name))
        if isinstance(value, str) and now is not None:
            if value == "auto" and type_name == "std_msgs/msg/Header":
                return class_of(slot)(stamp=now())
            if value == "now" and type_name == "builtin_interfaces/msg/Time":
                return now()
        if not isinstance(value, dict):
            raise InputError(f"{path}: expected a mapping for {type_name}, got {value!r}")
        return set_message_fields(class_of(slot)(), value, now=now, _path=path)
    if isinstance(slot, idl.AbstractNestedType):
        return _sequence(current, slot, value, path, now)
    return _scalar(slot, value, path)


def _sequence(current, slot, value, path, now):
    if isinstance(value, (str, bytes)) and not isinstance(
        slot.value_type, idl.AbstractGenericString
    ):
        if isinstance(value, bytes) and _element_name(slot.value_type) in ("octet", "uint8"):
            value = list(value)
        else:
            raise InputError(f"{path}: expected a list, got {value!r}")
    if not isinstance(value, (list, tuple)):
        raise InputError(f"{path}: expected a list, got {value!r}")
    if isinstance(slot, idl.Array) and len(value) != slot.size:
        raise InputError(f"{path}: expected exactly {slot.size} values, got {len(value)}")
    if isinstance(slot, idl.BoundedSequence) and len(value) > slot.maximum_size:
        raise InputError(f"{path}: expected at most {slot.maximum_size} values, got {len(value)}")
    items = [_converted(None, slot.value_type, v, f"{path}[{i}]", now) for i, v in enumerate(value)]
    if isinstance(current, np.ndarray):
        return np.array(items, dtype=current.dtype)
    if isinstance(current, array.array):
        return array.array(current.typecode, items)
    if isinstance(current, bytes):
        return bytes(items)
    return items


def _scalar(slot, value, path):
    if isinstance(slot, idl.AbstractGenericString):
        if not isinstance(value, str):
            if isinstance(value, (bool, int, float)):
                value = str(value)  # YAML reads 'frame_id: 1' as a number
            else:
                raise InputError(f"{path}: expected a string, got {value!r}")
        if (
            isinstance(slot, (idl.BoundedString, idl.BoundedWString))
            and len(value) > slot.maximum_size
        ):
            raise InputError(
                f"{path}: expected at most {slot.maximum_size} characters, got {len(value)}"
            )
        return value
    kind = slot.typename
    if kind == "boolean":
        if not isinstance(value, bool):
            raise InputError(f"{path}: expected true or false, got {value!r}")
        return value
    if kind in _FLOAT_TYPES:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(f"{path}: expected a number ({kind}), got {value!r}")
        return float(value)
    if kind in _INT_RANGES:
        if kind in ("octet", "char") and isinstance(value, str) and len(value) == 1:
            value = ord(value)
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if isinstance(value, bool) or not isinstance(value, int):
            raise InputError(f"{path}: expected an integer ({kind}), got {value!r}")
        low, high = _INT_RANGES[kind]
        if not low <= value <= high:
            raise InputError(f"{path}: {value} is out of range for {kind} [{low}, {high}]")
        return bytes([value]) if kind == "octet" else value
    raise InputError(f"{path}: fields of type {kind} are not supported")
