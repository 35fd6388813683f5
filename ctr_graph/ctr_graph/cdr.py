"""CDR bytes of a message shape, filled and read in place (:class:`Layout`), and a message held
as its values until it is sent (:class:`Packed`).

A :class:`Layout` serializes a template once with rclpy, finds where each numeric field sits in the
bytes (by writing distinct sentinel values), and then packs or unpacks only those fields.
Unpacking checks that everything else in the bytes (encapsulation, frame, names, sequence lengths)
equals the template, except the alignment padding, which serializers leave undefined (found once
per layout: the bytes whose change the deserializer does not see); a message that differs (another
frame, other joint names, another length) is not misread: :meth:`Layout.unpack` returns None and
the caller deserializes it the ordinary way (``rclpy.serialization.deserialize_message``)."""
import contextlib
import os
import struct
import sys

from rclpy.serialization import deserialize_message, serialize_message

_KINDS = {float: "<d", int: "<I", bool: "<?"}
#: Serializations tried to tell a bool's byte from padding that changed with it.
BOOL_TRIES = 8


def _sentinel(kind, i):
    """A value of field ``i`` whose byte pattern occurs nowhere else in the message (None for a
    bool: one byte cannot be told apart, it is found by flipping it)."""
    if kind is bool:
        return None
    return 1234567.0 + 0.001 * (i + 1) if kind is float else 0x5A3C0000 + i


@contextlib.contextmanager
def _native_stderr_silenced():
    """File descriptor 2 to /dev/null for the block (C code prints there, not to sys.stderr)."""
    sys.stderr.flush()
    saved = os.dup(2)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


def resolve_field(msg, path):
    """(parent object, attribute or index) of a dotted path like ``pose.position.x`` or
    ``position[2]``."""
    *parents, last = path.split(".")
    obj = msg
    for name in parents:
        if name.endswith("]"):
            name, index = name[:-1].split("[")
            obj = getattr(obj, name)[int(index)]
        else:
            obj = getattr(obj, name)
    if last.endswith("]"):
        name, index = last[:-1].split("[")
        return getattr(obj, name), int(index)
    return obj, last


def _set(msg, path, value):
    parent, key = resolve_field(msg, path)
    if isinstance(key, int):
        parent[key] = value
    else:
        setattr(parent, key, value)


class Layout:
    """Pack/unpack the numeric ``fields`` of messages shaped like ``template``.

    Parameters
    ----------
    template : message
        A message with the constant parts (frame, names, sequence lengths) set.
    fields : sequence of str
        Dotted paths of float64, int32, uint32 or bool fields (``header.stamp.sec`` is int32 but
        holds non-negative times here and is packed as unsigned), in the order of pack/unpack
        values.
    readable : bool
        False for a layout only ever packed: skips finding the padding, which :meth:`unpack`
        needs (costly for big messages).
    """

    def __init__(self, template, fields, readable=True):
        self.msg_type = type(template)
        self.frame_id = getattr(getattr(template, "header", None), "frame_id", None)
        self.fields = tuple(fields)
        kinds = []
        for i, path in enumerate(self.fields):
            parent, key = resolve_field(template, path)
            current = parent[key] if isinstance(key, int) else getattr(parent, key)
            kind = bool if isinstance(current, bool) else \
                float if isinstance(current, float) else int
            kinds.append(kind)
            # distinct values whose 4/8-byte patterns occur nowhere else in the message
            _set(template, path, False if kind is bool else _sentinel(kind, i))
        data = serialize_message(template)
        self.offsets = [self._locate(template, data, path, kind, _sentinel(kind, i))
                        for i, (path, kind) in enumerate(zip(self.fields, kinds))]
        self.structs = [struct.Struct(_KINDS[kind]) for kind in kinds]
        for path, kind in zip(self.fields, kinds):
            _set(template, path, kind(0))
        data = bytearray(serialize_message(template))
        self.size = len(data)
        fields = set()
        for offset, packer in zip(self.offsets, self.structs):
            fields.update(range(offset, offset + packer.size))
        padding = set()
        if readable:
            with _native_stderr_silenced():  # the C deserializer prints on corrupted lengths
                padding = self._padding(data, [i for i in range(self.size) if i not in fields],
                                        template)
        for i in padding:
            data[i] = 0
        meaningful = [i for i in range(self.size) if i not in fields and i not in padding]
        self.template = bytes(data)
        # runs of bytes that must equal the template for the fast unpack to apply
        self.constant = []
        for i in meaningful:
            if self.constant and self.constant[-1][1] == i:
                self.constant[-1][1] = i + 1
            else:
                self.constant.append([i, i + 1])
        self.constant = [(begin, end, self.template[begin:end]) for begin, end in self.constant]
        self.readable = readable
        self.key = (self.msg_type, self.fields, self.template)   # layouts that read each other
        self._buffer = bytearray(self.template)
        self._runs, self._by_offset, self._by_field = self._merged_runs()

    def _merged_runs(self):
        """Fields next to each other as one Struct each (pad bytes for the zero bytes between),
        so a message packs and unpacks in a few calls instead of one per field.

        Returns ``(((offset, Struct, first, stop), ...), by_offset, by_field)``: values
        ``first:stop`` of the fields sorted by offset go to ``offset``; ``by_offset`` puts values
        in ``fields`` order into that order and ``by_field`` back (both None when the two orders
        are the same).
        """
        order = sorted(range(len(self.fields)), key=self.offsets.__getitem__)
        runs = []
        for position, index in enumerate(order):
            offset, code = self.offsets[index], self.structs[index].format[1:]
            if runs:
                _, codes, end, _ = runs[-1]
                gap = self.template[end:offset]
                if offset >= end and not any(gap):  # packing writes pad bytes as zeros
                    codes.append(f"{len(gap)}x{code}" if gap else code)
                    runs[-1][2] = offset + self.structs[index].size
                    continue
            runs.append([offset, [code], offset + self.structs[index].size, position])
        stops = [run[3] for run in runs[1:]] + [len(order)]
        merged = tuple((start, struct.Struct("<" + "".join(codes)), first, stop)
                       for (start, codes, _, first), stop in zip(runs, stops))
        if order == list(range(len(order))):
            return merged, None, None
        return merged, tuple(order), tuple(order.index(i) for i in range(len(order)))

    def _locate(self, template, data, path, kind, sentinel):
        """Byte offset of field ``path`` in ``data`` (the template serialized with sentinels)."""
        if kind is bool:
            # the one byte that is 0 unset and 1 set; the padding is undefined and may change
            # between two serializations, so until one byte is left, again with fresh ones
            candidates = None
            for _ in range(BOOL_TRIES):
                unset = serialize_message(template)
                _set(template, path, True)
                flipped = serialize_message(template)
                _set(template, path, False)
                found = {i for i, (a, b) in enumerate(zip(unset, flipped)) if (a, b) == (0, 1)}
                candidates = found if candidates is None else candidates & found
                if len(flipped) != len(unset) or len(candidates) <= 1:
                    break
            offset = min(candidates) if len(candidates) == 1 and len(flipped) == len(data) \
                else -1
        else:
            pattern = struct.pack(_KINDS[kind], sentinel)
            offset = data.find(pattern)
            if data.find(pattern, offset + 1) >= 0:
                offset = -1
        if offset < 0:
            raise ValueError(f"{self.msg_type.__name__}.{path}: cannot locate it in the "
                             "serialized template")
        return offset

    def _padding(self, data, candidates, reference):
        """The bytes among ``candidates`` that the deserializer ignores (alignment padding).

        Flips a group of bytes at once and splits it only when the message changes, so a
        message of n bytes takes O(runs log n) deserializations, not n.
        """
        padding = set()

        def unchanged(group):
            mutated = bytearray(data)
            for i in group:
                mutated[i] ^= 0xFF
            try:
                return deserialize_message(bytes(mutated), self.msg_type) == reference
            except Exception:  # a corrupted length: these bytes matter
                return False

        def probe(group):
            if unchanged(group):
                padding.update(group)
            elif len(group) > 1:
                probe(group[:len(group) // 2])
                probe(group[len(group) // 2:])

        runs, run = [], []
        for i in candidates:
            if run and i != run[-1] + 1:
                runs.append(run)
                run = []
            run.append(i)
        if run:
            runs.append(run)
        for run in runs:
            probe(run)
        return padding

    def message(self, *values) -> "Packed":
        """A message of ``values`` (``fields`` order) that is packed when it is sent."""
        return Packed(self, values)

    def pack(self, *values):
        """CDR bytes of the template with ``values`` in ``fields`` order."""
        if self._by_offset is not None:
            values = [values[i] for i in self._by_offset]
        buffer = self._buffer
        for offset, packer, first, stop in self._runs:
            packer.pack_into(buffer, offset, *values[first:stop])
        return bytes(buffer)

    def unpack(self, data):
        """The field values of ``data`` (a tuple), or None when its layout is not the template's.

        ``data`` may be a :class:`Packed` message: of a layout like this one, its values as
        they are."""
        if not self.readable:
            raise TypeError(f"this {self.msg_type.__name__} layout is for packing only")
        if type(data) is Packed:
            if data.layout.key == self.key:
                return data.values
            data = bytes(data)
        if len(data) != self.size:
            return None
        for begin, end, expected in self.constant:
            if data[begin:end] != expected:
                return None
        values = ()
        for offset, packer, _, _ in self._runs:
            values += packer.unpack_from(data, offset)
        return values if self._by_field is None else tuple(values[i] for i in self._by_field)


class Packed:
    """A message of a :class:`Layout` held as its values and packed only when it is sent
    (``bytes(message)``, :class:`ctr_graph.runtime.Sender`). A node in the same process takes
    it by call (``ctr_bringup.composed.Tee``) and reads the values without unpacking
    (:meth:`Layout.unpack`): a composed loop packs its hand-overs in the slack after its pass,
    for the topics, and never unpacks them."""

    __slots__ = ("layout", "values")

    def __init__(self, layout: Layout, values: tuple):
        self.layout, self.values = layout, values

    def __bytes__(self) -> bytes:
        return self.layout.pack(*self.values)
