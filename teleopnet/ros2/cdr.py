"""A hand path for the CDR of the hot message types, byte for byte what rosbags writes and reads.

The bridges convert at the robot's rate (``/joint_states`` up to 1 kHz in, one
``Float64MultiArray`` of efforts out per state) and the sites' telemetry at 40 Hz per side;
rosbags' message objects cost more there than the bytes themselves. This module packs and
unpacks those bytes with :mod:`struct` for:

- ``sensor_msgs/JointState``: :func:`joint_state` and :func:`decode_joint_state`;
- ``std_msgs/Float64MultiArray`` with an empty layout: :func:`float64_multi_array`;
- ``geometry_msgs/WrenchStamped``: :func:`wrench_stamped`.

The rules are XCDR1's as rosbags applies them (``rosbags.serde.cdr``): the 4-byte encapsulation
header ``00 01 00 00`` (little-endian), then each primitive aligned to its size counted from the
end of that header; a string is a uint32 length (the UTF-8 bytes and a NUL), the bytes, the NUL;
a sequence a uint32 count then its items, a ``float64[]`` padded to 8 only when it is not empty;
no padding at the end. rosbags stays the reference (``teleopnet.ros2.messages``: its objects,
its type hashes, every other type): tests/ros2/test_cdr.py checks, for random messages, that
these bytes are rosbags' and that :func:`decode_joint_state` of rosbags' bytes gives rosbags'
values.

Reading refuses what rosbags refuses, with the same reasons: more than
:data:`~teleopnet.ros2.messages.MAX_CDR_BYTES` is ``too_large``; a bad encapsulation header, a
string without its NUL or not UTF-8, a length or count past the end, or more than 3 bytes left
over is ``cdr``. A big-endian payload (header ``00 00``, legal and rare) is read by rosbags.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from functools import lru_cache
from typing import NamedTuple

import numpy as np

from teleopnet.ros2.messages import JOINT_STATE, MAX_CDR_BYTES, Ros2InputError

__all__ = ["HEADER_LE", "JointStateValues", "JointStateWriter", "decode_joint_state",
           "float64_multi_array", "joint_state", "joint_state_writer", "wrench_stamped"]

#: the encapsulation header of little-endian plain CDR (``CDR_LE``)
HEADER_LE = b"\x00\x01\x00\x00"
#: a Header's stamp: int32 seconds, uint32 nanoseconds (at offset 0: no padding before it)
_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1
_NS = 1_000_000_000


class JointStateValues(NamedTuple):
    """A decoded ``sensor_msgs/JointState``: the stamp (ns since the epoch), the header's frame,
    and ``name``/``position``/``velocity``/``effort`` as the message has them."""

    stamp_ns: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


# -- writing ------------------------------------------------------------------------------------

def _string(s: str, off: int) -> tuple[bytes, int]:
    """A string at body offset ``off`` (its padding to 4 included); (its bytes, the offset
    after it)."""
    raw = s.encode()
    pad = -off % 4
    out = b"\0" * pad + _U32.pack(len(raw) + 1) + raw + b"\0"
    return out, off + len(out)


@lru_cache(maxsize=64)
def _prefix(frame_id: str, names: tuple[str, ...]) -> tuple[bytes, int]:
    """What follows the stamp of a JointState up to ``position``'s count: the frame, the names
    (each padded to 4), and the padding to 4; (those bytes, the body offset after them).
    Cached: a bridge sends the same frame and names each time."""
    parts = []
    frame, off = _string(frame_id, _STAMP.size)
    parts.append(frame)
    pad = -off % 4
    parts.append(b"\0" * pad + _U32.pack(len(names)))
    off += pad + 4
    for n in names:
        b, off = _string(n, off)
        parts.append(b)
    pad = -off % 4
    parts.append(b"\0" * pad)
    return b"".join(parts), off + pad


@lru_cache(maxsize=256)
def _f64_seqs(off: int, counts: tuple[int, ...]) -> struct.Struct:
    """The packing of consecutive ``float64[]`` sequences of ``counts`` items from body offset
    ``off`` (4-aligned): each a uint32 count, 4 bytes of padding when the doubles would not be
    8-aligned (none when empty), the doubles."""
    fmt = ["<"]
    for n in counts:
        off += 4
        fmt.append("I")
        if n:
            pad = -off % 8
            fmt.append(f"{pad}x{n}d" if pad else f"{n}d")
            off += pad + 8 * n
    return struct.Struct("".join(fmt))


def _seq(v: Sequence[float] | np.ndarray) -> Sequence[float]:
    """``v`` as a list or tuple of numbers, what :mod:`struct` packs as doubles."""
    if isinstance(v, list | tuple):
        return v
    if isinstance(v, np.ndarray):
        return v.tolist()
    return list(v)


@lru_cache(maxsize=64)
def _joint_state_packing(frame_id: str, names: tuple[str, ...],
                         counts: tuple[int, int, int]) -> tuple[struct.Struct, bytes]:
    """One packing of a whole JointState of this frame, names and counts: the encapsulation
    header and the :func:`_prefix` bytes as ``s`` fields, the stamp, the three sequences (one
    ``pack`` call per message: what costs after a sleep is each Python call)."""
    prefix, off = _prefix(frame_id, names)
    seqs = _f64_seqs(off, counts).format.removeprefix("<")
    return struct.Struct(f"<4siI{len(prefix)}s{seqs}"), prefix


def _out_of_range(stamp_ns: int, e: struct.error) -> Exception:
    """A ValueError naming the stamp when it is the stamp that struct refused, else ``e``."""
    sec = int(stamp_ns) // _NS
    if not _INT32_MIN <= sec <= _INT32_MAX:
        return ValueError(f"stamp {stamp_ns} ns is outside a ROS Time's int32 seconds")
    return e


class JointStateWriter:
    """The CDR of JointStates of one frame, names and counts (what a bridge sends each time):
    calling it with the stamp (int ns) and the three sequences (lists or tuples of floats, of
    exactly :attr:`counts` items: not checked) is one ``pack``; :class:`struct.error` when a
    value is not a float or the stamp's seconds are not an int32. :func:`joint_state` writes
    with it, so its bytes are rosbags' (tests/ros2/test_cdr.py)."""

    __slots__ = ("_pack", "_prefix", "counts")

    def __init__(self, frame_id: str, names: tuple[str, ...], counts: tuple[int, int, int]
                 ) -> None:
        packer, self._prefix = _joint_state_packing(frame_id, names, counts)
        self._pack = packer.pack
        self.counts = counts

    def __call__(self, stamp_ns: int, position: Sequence[float], velocity: Sequence[float],
                 effort: Sequence[float]) -> bytes:
        sec, nsec = divmod(stamp_ns, _NS)
        a, b, c = self.counts
        return self._pack(HEADER_LE, sec, nsec, self._prefix, a, *position, b, *velocity, c,
                          *effort)


@lru_cache(maxsize=64)
def joint_state_writer(frame_id: str, names: tuple[str, ...], counts: tuple[int, int, int]
                       ) -> JointStateWriter:
    """The :class:`JointStateWriter` of this frame, names and counts (cached)."""
    return JointStateWriter(frame_id, names, counts)


def joint_state(stamp_ns: int, names: Sequence[str], position: Sequence[float] | np.ndarray,
                velocity: Sequence[float] | np.ndarray = (),
                effort: Sequence[float] | np.ndarray = (),
                frame_id: str = "") -> bytes:
    """``sensor_msgs/JointState``'s CDR: the bytes of
    :func:`teleopnet.ros2.messages.joint_state` for the same arguments."""
    p, v, e = _seq(position), _seq(velocity), _seq(effort)
    write = joint_state_writer(frame_id, tuple(names), (len(p), len(v), len(e)))
    try:
        return write(int(stamp_ns), p, v, e)
    except struct.error as err:
        raise _out_of_range(stamp_ns, err) from None


@lru_cache(maxsize=64)
def _array_packing(n: int) -> struct.Struct:
    """A Float64MultiArray of ``n`` values: the header, an empty layout (dim count 0,
    data_offset 0), then ``data`` from body offset 8."""
    return struct.Struct("<4s8x" + _f64_seqs(8, (n,)).format.removeprefix("<"))


def float64_multi_array(data: Sequence[float] | np.ndarray) -> bytes:
    """``std_msgs/Float64MultiArray`` with an empty layout: the bytes of
    :func:`teleopnet.ros2.messages.float64_multi_array`."""
    d = _seq(data)
    return _array_packing(len(d)).pack(HEADER_LE, len(d), *d)


@lru_cache(maxsize=16)
def _wrench_packing(frame_id: str) -> tuple[struct.Struct, bytes]:
    """A WrenchStamped in ``frame_id``: the header, the stamp, the frame string, the six
    doubles (padded to 8)."""
    frame, off = _string(frame_id, _STAMP.size)
    return struct.Struct(f"<4siI{len(frame)}s{-off % 8}x6d"), frame


def wrench_stamped(stamp_ns: int, frame_id: str, force: Sequence[float],
                   torque: Sequence[float] = (0.0, 0.0, 0.0)) -> bytes:
    """``geometry_msgs/WrenchStamped``: the bytes of
    :func:`teleopnet.ros2.messages.wrench_stamped`."""
    packer, frame = _wrench_packing(frame_id)
    sec, nsec = divmod(int(stamp_ns), _NS)
    f, t = force, torque
    try:
        return packer.pack(HEADER_LE, sec, nsec, frame, float(f[0]), float(f[1]),
                           float(f[2]), float(t[0]), float(t[1]), float(t[2]))
    except struct.error as err:
        raise _out_of_range(stamp_ns, err) from None


# -- reading ------------------------------------------------------------------------------------

class _Bad(Exception):
    """Not the CDR of the type (becomes a ``cdr`` :class:`Ros2InputError`)."""


def _read_string(data: bytes, pos: int) -> tuple[str, int]:
    """The string at body offset ``pos`` (already 4-aligned) of ``data`` (header included);
    (it, the offset after it). rosbags' ``check_string``: length ≥ 1, inside, NUL-ended."""
    if pos + 8 > len(data):
        raise _Bad(f"string length at offset {pos} past the end")
    (size,) = _U32.unpack_from(data, pos + 4)
    end = pos + 4 + size
    if size < 1 or end + 4 > len(data):
        raise _Bad(f"invalid string length {size} at offset {pos}")
    if data[end + 3] != 0:
        raise _Bad(f"missing string terminator at offset {end - 1}")
    try:
        return data[pos + 8:end + 3].decode(), end
    except UnicodeDecodeError:
        raise _Bad(f"string at offset {pos} is not UTF-8") from None


def _read_names(data: bytes, pos: int) -> tuple[tuple[str, ...], int]:
    """The ``string[]`` at body offset ``pos`` (4-aligned)."""
    (count,) = _U32.unpack_from(data, pos + 4)
    pos += 4
    if pos + 5 * count > len(data) - 4:  # rosbags' check_sequence: 5 bytes a string at least
        raise _Bad(f"invalid sequence length {count} at offset {pos}")
    out = []
    for _ in range(count):
        s, pos = _read_string(data, pos + (-pos % 4))
        out.append(s)
    return tuple(out), pos


class _Layout(NamedTuple):
    """The newest JointState read: the same bytes from the frame's length to ``position``'s
    count (``prefix``), the same counts and the same size mean the same layout, so the next one
    is read with one unpack of its stamp and one of its sequences."""

    prefix: bytes
    frame_id: str
    name: tuple[str, ...]
    off: int  #: body offset of ``position``'s count
    counts: tuple[int, int, int]
    seqs: struct.Struct  #: the three sequences (:func:`_f64_seqs`)
    size: int  #: the whole payload's


#: what a robot's broadcaster sends each time (same frame, names and joint count); one entry,
#: replaced whole (one assignment), so a reader in another thread sees an old or a new one
_layout: _Layout | None = None


def _fast(data: bytes, lay: _Layout) -> JointStateValues | None:
    """``data`` read with ``lay``, or None when its counts are not ``lay``'s."""
    v = lay.seqs.unpack_from(data, lay.off + 4)
    a, b, c = lay.counts
    if v[0] != a or v[a + 1] != b or v[a + b + 2] != c:
        return None
    sec, nsec = _STAMP.unpack_from(data, 4)
    return JointStateValues(sec * _NS + nsec, lay.frame_id, lay.name, v[1:a + 1],
                            v[a + 2:a + b + 2], v[a + b + 3:])


def _read_f64s(data: bytes, pos: int) -> tuple[tuple[float, ...], int]:
    """A ``float64[]`` at body offset ``pos`` (padded to 4 here)."""
    pos += -pos % 4
    if pos + 8 > len(data):
        raise _Bad(f"sequence count at offset {pos} past the end")
    (count,) = _U32.unpack_from(data, pos + 4)
    pos += 4
    if not count:
        return (), pos
    pos += -pos % 8
    end = pos + 8 * count
    if end + 4 > len(data):
        raise _Bad(f"invalid sequence length {count} at offset {pos}")
    return struct.unpack_from(f"<{count}d", data, pos + 4), end


def decode_joint_state(data: bytes) -> JointStateValues:
    """The values of a ``sensor_msgs/JointState``'s CDR ``data``; :class:`Ros2InputError`
    (``too_large``, ``cdr``) when rosbags would refuse it (module doc)."""
    n = len(data)
    if n > MAX_CDR_BYTES:
        raise Ros2InputError("too_large", f"{JOINT_STATE} of {n} bytes, more than "
                                          f"{MAX_CDR_BYTES}")
    if data[:2] != HEADER_LE[:2]:
        return _by_rosbags(data)
    global _layout
    lay = _layout
    if lay is not None and n == lay.size and data.startswith(lay.prefix, 12):
        got = _fast(data, lay)
        if got is not None:
            return got
    try:
        if n < 12:
            raise _Bad("shorter than a header")
        sec, nsec = _STAMP.unpack_from(data, 4)
        frame_id, pos = _read_string(data, 8)  # body offsets: the body starts at byte 4
        name, pos = _read_names(data, pos + (-pos % 4))
        off = pos + (-pos % 4)
        position, pos = _read_f64s(data, off)
        velocity, pos = _read_f64s(data, pos)
        effort, pos = _read_f64s(data, pos)
        if pos + 4 + 3 < n:
            raise _Bad(f"{n - 4 - pos} bytes after the message")
    except (_Bad, struct.error) as e:
        raise Ros2InputError("cdr", f"not the CDR of a {JOINT_STATE} ({e})") from None
    counts = (len(position), len(velocity), len(effort))
    seqs = _f64_seqs(off, counts)
    if off + seqs.size == pos:  # (always: the same rules) the layout of the next ones
        _layout = _Layout(data[12:off + 4], frame_id, name, off, counts, seqs, pos + 4)
    return JointStateValues(sec * _NS + nsec, frame_id, name, position, velocity, effort)


def _by_rosbags(data: bytes) -> JointStateValues:
    """A payload that is not little-endian CDR: rosbags reads it (or refuses it, ``cdr``)."""
    from teleopnet.ros2 import messages

    m = messages.decode(data, JOINT_STATE)
    st = m.header.stamp
    return JointStateValues(int(st.sec) * _NS + int(st.nanosec), m.header.frame_id,
                            tuple(m.name), tuple(float(x) for x in m.position),
                            tuple(float(x) for x in m.velocity),
                            tuple(float(x) for x in m.effort))
