"""A rosbags type store that knows every message type on the graph, custom ones included.

rosbags ships the Jazzy standard types. Others (``ctr_interfaces``) are registered on first use
from their installed ``.msg`` file (``<prefix>/share/<pkg>/msg/<Name>.msg``, the prefix found from
the generated Python package or ``AMENT_PREFIX_PATH``); a type without a ``.msg`` file is described
from its generated class (fields only: constants do not change the CDR layout). Nested types are
registered first.
"""

from __future__ import annotations

import os
from pathlib import Path

import rosidl_parser.definition as idl

from ctr_tools.messages import fields, get_message, split_type_name

_MSG_PRIMITIVES = {
    "boolean": "bool",
    "octet": "byte",
    "float": "float32",
    "double": "float64",
    "long double": "float64",
}


class BagTypes:
    """rosbags ``Typestore`` (ROS 2 Jazzy) extended on demand; ``store`` is the rosbags object."""

    def __init__(self):
        from rosbags.typesys import Stores, get_typestore

        self.store = get_typestore(Stores.ROS2_JAZZY)

    def ensure(self, type_name: str) -> None:
        """Register ``pkg/msg/Name`` and the types it nests, if the store does not know them."""
        from rosbags.typesys import get_types_from_msg

        pkg, sub, name = split_type_name(type_name)
        type_name = f"{pkg}/{sub}/{name}"
        if type_name in self.store.fielddefs:
            return
        cls = get_message(type_name)
        for _, slot in fields(cls):
            nested = slot.value_type if isinstance(slot, idl.AbstractNestedType) else slot
            if isinstance(nested, idl.NamespacedType):
                self.ensure("/".join((*nested.namespaces, nested.name)))
        text = msg_file_text(pkg, name) or msg_text_from_class(cls)
        self.store.register(get_types_from_msg(text, type_name))

    def definition(self, type_name: str) -> tuple[str, str]:
        """``(message definition as rosbag2 stores it, RIHS01 type hash)`` of ``type_name``."""
        self.ensure(type_name)
        msgdef, _ = self.store.generate_msgdef(type_name, ros_version=2)
        return msgdef, self.store.hash_rihs01(type_name)


def msg_file_text(pkg: str, name: str) -> str | None:
    """Text of the installed ``<pkg>/msg/<name>.msg``, or None when it cannot be found."""
    for share in _share_dirs(pkg):
        path = share / "msg" / f"{name}.msg"
        if path.is_file():
            return path.read_text()
    return None


def _share_dirs(pkg: str):
    import importlib.util

    spec = importlib.util.find_spec(pkg)
    for location in (spec.submodule_search_locations or []) if spec else []:
        # <prefix>/lib/pythonX.Y/site-packages/<pkg>  ->  <prefix>/share/<pkg>
        yield Path(location).resolve().parents[3] / "share" / pkg
    for prefix in filter(None, os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        yield Path(prefix) / "share" / pkg


def msg_text_from_class(cls) -> str:
    """A ``.msg`` description of a generated message class (its fields, in order)."""
    return "\n".join(f"{_msg_type(slot)} {name}" for name, slot in fields(cls)) + "\n"


def _msg_type(slot) -> str:
    if isinstance(slot, idl.Array):
        return f"{_msg_type(slot.value_type)}[{slot.size}]"
    if isinstance(slot, idl.BoundedSequence):
        return f"{_msg_type(slot.value_type)}[<={slot.maximum_size}]"
    if isinstance(slot, idl.UnboundedSequence):
        return f"{_msg_type(slot.value_type)}[]"
    if isinstance(slot, idl.NamespacedType):
        return f"{slot.namespaces[0]}/{slot.name}"
    if isinstance(slot, (idl.BoundedString, idl.BoundedWString)):
        kind = "wstring" if isinstance(slot, idl.BoundedWString) else "string"
        return f"{kind}<={slot.maximum_size}"
    if isinstance(slot, idl.AbstractGenericString):
        return "wstring" if isinstance(slot, idl.AbstractWString) else "string"
    return _MSG_PRIMITIVES.get(slot.typename, slot.typename)
