"""Binary wire codec for navflow messages: no pickle, no JSON for pixel data.

Two formats, told apart by the version byte; :func:`decode` reads both. :func:`encode` writes
**format 2** (binary scalars after a constant JSON header; see the "format 2" section below) for
every type whose scalars are plain (int, float, bool, str, Literal, Optional and fixed tuples of
these: all types but ``Mask`` and ``StereoMasks``), and **format 1** (JSON scalars) for the others
or with ``version=1``. Format 1, layout of one encoded message (all integers little-endian)::

    offset  size  field
    0       3     magic b"NVF"
    3       1     format version (:data:`FORMAT_VERSION`)
    4       4     u32 header length H (bytes)
    8       4     u32 CRC-32 of the header bytes
    12      H     header: compact UTF-8 JSON (see below)
    ...           zero padding to the next multiple of 8 -> start of the data section D
                  (no padding and no data section when the message has no arrays)
    D + off nbytes  raw C-order bytes of each array, every ``off`` a multiple of 8

The header is a small self-describing JSON object::

    {"t": "Image",                       # message type name (schemas.messages.MESSAGE_TYPES)
     "v": 1,                             # the type's schema_version
     "s": {"header": {"seq": 0, ...}},   # scalar fields, nested models as nested objects
     "a": [["data", "|u1", [240, 320, 3], 0, 230400]]}   # path, dtype, shape, offset, nbytes

Nested models (``StereoPair.left`` is an :class:`~schemas.messages.Image` with its own Header)
flatten recursively; an array path joins field names with dots (``"left.data"``). Format 1
CRC-protects the header only; format 2 the header and scalars, and the arrays too when they take
at most :data:`CRC_ARRAYS_MAX` bytes (range estimates, sonar scans). A frame's pixels are left to
the transport (TCP, shared memory): checksumming 230 KB would cost more than the copy itself.

Decoding maps arrays with :func:`numpy.frombuffer` onto the payload (zero copy, read-only), checks
each array's dtype and shape against its field's :class:`~schemas.ndarray.ArraySpec` exactly (no
silent casts), then builds the model with ``model_validate`` (measured: 2.7 us for an Image,
cheaper than ``model_construct`` of the nested models, and it also checks the scalars). Any
malformed, truncated or wrong-version payload raises :class:`DecodeError`, never another type.

Examples
--------
>>> import numpy as np
>>> from schemas.messages import Image
>>> msg = Image(data=np.zeros((2, 3, 3), np.uint8))
>>> decode(encode(msg)).data.shape
(2, 3, 3)
"""

from __future__ import annotations

import json
import math
import re
import struct
import types
import typing
import zlib
from functools import cache
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from nav_core.errors import validation_errors_text
from schemas.messages import MESSAGE_TYPES, Message
from schemas.ndarray import TRUSTED_ARRAYS, ArraySpec

MAGIC = b"NVF"
#: the format written for types with plain scalars (see "format 2" below); format 1 (JSON scalars)
#: is written for the others and read always
FORMAT_VERSION = 2
#: 3 is format 2 whose scalar block ends with the CRC-32 of its arrays (a small data section,
#: :data:`CRC_ARRAYS_MAX`): written for those since session 15; a build that reads only 1 and 2
#: then says "wire format version 3" instead of misreading the payload
FORMAT_VERSIONS = (1, 2, 3)
_PREFIX = struct.Struct("<3sBII")  # format 1: magic, version, header length, header crc32
_ALIGN = 8
_PAD = bytes(_ALIGN)
MAX_HEADER_BYTES = 1 << 20  # a header is a few hundred bytes; anything near 1 MiB is corrupt

_ARRAY, _MODEL, _SCALAR = 0, 1, 2


class DecodeError(ValueError):
    """A payload that is not a valid navflow message (truncated, corrupt, unknown or wrong version)."""


def _align(n: int) -> int:
    return (n + _ALIGN - 1) & ~(_ALIGN - 1)


@cache
def _plan(cls: type[BaseModel]) -> tuple[tuple[str, int, Any], ...]:
    """How to walk a model class: (field name, kind, ArraySpec | nested class | None) per field."""
    out = []
    for name, field in cls.model_fields.items():
        spec = next((m for m in field.metadata if isinstance(m, ArraySpec)), None)
        ann = field.annotation
        if spec is not None:
            out.append((name, _ARRAY, spec))
        elif isinstance(ann, type) and issubclass(ann, BaseModel):
            out.append((name, _MODEL, ann))
        else:
            out.append((name, _SCALAR, None))
    return tuple(out)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    raise TypeError(f"field value {value!r} of type {type(value).__name__} cannot be encoded")


def _flatten(model: BaseModel, prefix: str, arrays: list) -> dict[str, Any]:
    scalars: dict[str, Any] = {}
    for name, kind, _ in _plan(type(model)):
        value = getattr(model, name)
        if kind == _ARRAY:
            arrays.append((prefix + name, value))
        elif kind == _MODEL and value is not None:
            scalars[name] = _flatten(value, prefix + name + ".", arrays)
        else:
            scalars[name] = value
    return scalars


def encode(msg: Message, version: int | None = None) -> bytes:
    """Serialise a message to navflow's binary wire format.

    Parameters
    ----------
    msg : Message
        Any registered message (a subclass of :class:`schemas.messages.Message`).
    version : 1, 2 or None
        None: format 2 (binary scalars) for types that have a format-2 codec, else format 1; a
        value format 2 cannot carry (an int beyond 64 bits, a str that is not UTF-8) falls back to
        format 1. 1: always format 1 (JSON scalars).

    Returns
    -------
    bytes
        The encoded message. Each array is copied exactly once (straight into the result); arrays
        that are not C-contiguous are made contiguous first.

    Raises
    ------
    TypeError
        ``msg`` is not a registered message, or a scalar field holds a value JSON cannot carry.
    """
    return b"".join(_encode_parts(msg, version))


def encode_into(msg: Message, out: bytearray, version: int | None = None) -> bytearray:
    """:func:`encode` written into ``out``, which is resized to the encoded length; returns ``out``.

    A sender that keeps one ``out`` per stream reuses the same memory for every message: a
    230 KB frame then costs no allocation, and no page faults on memory the allocator had given
    back to the system since the last frame (measured on the zenoh hop: a fresh ``bytes`` per
    frame faulted in its 56 pages on most frames). The bytes written are exactly
    ``encode(msg, version)``.

    Examples
    --------
    >>> import numpy as np
    >>> from schemas.messages import Image
    >>> msg = Image(data=np.zeros((2, 3, 3), np.uint8))
    >>> bytes(encode_into(msg, bytearray())) == encode(msg)
    True
    """
    if version is None:
        cls = type(msg)
        plan = _FAST2.get(cls)
        if plan is not None:
            try:
                if _encode2_into(msg, plan, out):
                    return out
            except (struct.error, OverflowError, UnicodeEncodeError):
                pass  # a value format 2 cannot carry: the general path below writes format 1
    parts = _encode_parts(msg, version)
    total = sum(map(len, parts))
    n = len(out)
    if n > total:
        del out[total:]
    elif n < total:
        out.extend(bytes(total - n))
    pos = 0
    with memoryview(out) as mv:  # a memoryview slice assignment is one memcpy (a bytearray slice
        for part in parts:  # assignment would first copy a non-bytearray value into a new one)
            k = len(part)
            mv[pos:pos + k] = part
            pos += k
    return out


def _encode_parts(msg: Message, version: int | None) -> list:
    """The pieces of the encoded message, in order (bytes, and byte memoryviews of the arrays)."""
    cls = type(msg)
    if MESSAGE_TYPES.get(cls.__name__) is not cls:
        raise TypeError(f"{cls.__name__} is not a registered navflow message type")
    if version is None:
        plan = _plan2(cls)
        if plan is not None:
            try:
                return _encode2(msg, plan)
            except (struct.error, OverflowError, UnicodeEncodeError):
                pass  # a value format 2 cannot carry: format 1 below
    elif version != 1:
        raise ValueError(f"encode: version must be 1 or None, got {version!r}")
    arrays: list[tuple[str, np.ndarray]] = []
    scalars = _flatten(msg, "", arrays)
    views = [arr if arr.flags.c_contiguous else np.ascontiguousarray(arr) for _, arr in arrays]
    key = (cls, tuple((path, arr.dtype.str, arr.shape) for (path, _), arr in zip(arrays, views)))
    tpl = _ENCODE_CACHE.get(key)
    if tpl is None:
        tpl = _encode_template(key)
    pre, post, offsets = tpl
    head = b"".join((pre, _JSON.encode(scalars).encode(), post))
    parts: list[Any] = [_PREFIX.pack(MAGIC, 1, len(head), zlib.crc32(head)), head]
    return _data_parts(parts, _PREFIX.size + len(head), offsets, views)


def _data_parts(parts: list, pos: int, offsets: tuple[int, ...], views: list[np.ndarray]) -> list:
    """``parts`` (``pos`` bytes so far) followed by the data section: padding to a multiple of 8
    and each array at its offset (copied once, when the parts are joined or written)."""
    if not views:
        return parts
    data_start = _align(pos)
    parts.append(_PAD[: data_start - pos])
    pos = data_start
    for off, arr in zip(offsets, views):
        gap = data_start + off - pos
        if gap:
            parts.append(_PAD[:gap])
        if arr.nbytes:
            parts.append(memoryview(arr).cast("B"))
        pos = data_start + off + arr.nbytes
    return parts


# The header is ``{"t":<type>,"v":<version>,"s":<scalars>,"a":<layout>}``: everything but the
# scalars depends only on (type, array paths, dtypes, shapes), so both sides cache it. The encoder
# keeps the two constant byte strings around the scalars (the bytes are exactly those of one
# ``json.dumps`` of the whole header); the decoder keys validated layouts by the constant tail.
_JSON = json.JSONEncoder(separators=(",", ":"), default=_json_default)
_CACHE_MAX = 256  # distinct (type, shapes) per process; a cache that fills up is simply cleared
_ENCODE_CACHE: dict[tuple, tuple[bytes, bytes, tuple[int, ...]]] = {}


def _head_pieces(name: str, version: Any, layout: list) -> tuple[bytes, bytes]:
    pre = f'{{"t":{_JSON.encode(name)},"v":{_JSON.encode(version)},"s":'.encode()
    return pre, f',"a":{_JSON.encode(layout)}}}'.encode()


def _encode_template(key: tuple) -> tuple[bytes, bytes, tuple[int, ...]]:
    cls, arrays = key
    layout, offsets, off = [], [], 0
    for path, dt, shape in arrays:
        nbytes = math.prod(shape) * np.dtype(dt).itemsize
        layout.append([path, dt, list(shape), off, nbytes])
        offsets.append(off)
        off = _align(off + nbytes)
    tpl = (*_head_pieces(cls.__name__, cls.schema_version, layout), tuple(offsets))
    if len(_ENCODE_CACHE) >= _CACHE_MAX:
        _ENCODE_CACHE.clear()
    _ENCODE_CACHE[key] = tpl
    return tpl


#: the dtype strings an array may declare (what ``ndarray.dtype.str`` gives for bool and numbers)
_DTYPE_STR = re.compile(r"^[<>|=]?[?biufc][1-9][0-9]?$")


def _short(value: Any, n: int = 60) -> str:
    """``repr(value)`` cut to about ``n`` characters: a foreign header's strings go into error lines."""
    r = repr(value)
    return r if len(r) <= n else f"{r[:n]}... ({len(r)} chars)"


def _fail(msg: str) -> DecodeError:
    return DecodeError(f"navflow decode: {msg}")


def _check_layout(entry: Any, payload_len: int) -> tuple[str, np.dtype, tuple[int, ...], int, int]:
    if not (isinstance(entry, list) and len(entry) == 5):
        raise _fail(f"array layout entry {entry!r} is not [path, dtype, shape, offset, nbytes]")
    path, dt, shape, off, nbytes = entry
    if not isinstance(path, str) or not isinstance(dt, str):
        raise _fail(f"array layout entry {entry!r}: path and dtype must be strings")
    if not isinstance(shape, list) or len(shape) > 32 or not all(type(n) is int and 0 <= n < 2**48 for n in shape):
        raise _fail(f"array {path!r}: shape {shape!r} is not a list of non-negative integers")
    if type(off) is not int or type(nbytes) is not int or off < 0 or nbytes < 0 or off % _ALIGN:
        raise _fail(f"array {path!r}: bad offset {off!r} / nbytes {nbytes!r}")
    if not _DTYPE_STR.match(dt):  # a plain number type ('|u1', '<f4'): no structured or sub-array dtypes
        raise _fail(f"array {_short(path)}: dtype {_short(dt)} is not a plain numeric dtype")
    try:
        dtype = np.dtype(dt)
    except Exception as e:  # TypeError, and numpy's parser raises SyntaxError on some strings
        raise _fail(f"array {_short(path)}: unknown dtype {_short(dt)}") from e
    if dtype.hasobject or dtype.itemsize == 0:
        raise _fail(f"array {path!r}: dtype {dt!r} cannot travel on the wire")
    if math.prod(shape) * dtype.itemsize != nbytes:
        raise _fail(f"array {path!r}: shape {shape} x {dtype} needs {math.prod(shape) * dtype.itemsize} bytes, header says {nbytes}")
    if off + nbytes > payload_len:
        raise _fail(f"array {path!r}: bytes {off}..{off + nbytes} lie beyond the {payload_len}-byte payload (truncated?)")
    return path, dtype, tuple(shape), off, nbytes


def _fill(cls: type[BaseModel], scalars: Any, prefix: str, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """Rebuild the field dict of ``cls``: scalars from the header, arrays checked against their spec."""
    if not isinstance(scalars, dict):
        raise _fail(f"fields of {prefix or cls.__name__!r} are not an object")
    out = dict(scalars)
    for name, kind, extra in _plan(cls):
        if kind == _ARRAY:
            path = prefix + name
            arr = arrays.pop(path, None)
            if arr is None:
                raise _fail(f"array {path!r} of {cls.__name__} is missing from the payload")
            spec: ArraySpec = extra
            if arr.dtype != np.dtype(spec.dtype):
                raise _fail(f"array {path!r} has dtype {arr.dtype}, {cls.__name__}.{name} needs {spec.describe()}")
            if not any(arr.ndim == len(s) and all(d is None or d == n for d, n in zip(s, arr.shape)) for s in spec.shapes):
                raise _fail(f"array {path!r} has shape {arr.shape}, {cls.__name__}.{name} needs {spec.describe()}")
            out[name] = arr
        elif kind == _MODEL and name in out and out[name] is not None:
            out[name] = _fill(extra, out[name], prefix + name + ".", arrays)
    return out


def decode(buf: bytes | bytearray | memoryview) -> Message:
    """Rebuild a message from navflow's binary wire format.

    Parameters
    ----------
    buf : bytes-like
        One encoded message. Arrays of the result are read-only views into ``buf`` (zero copy):
        keep ``buf`` unmodified while they are in use.

    Returns
    -------
    Message
        An instance of the type named in the header, validated.

    Raises
    ------
    DecodeError
        The payload is truncated, corrupt, of another format version, of an unknown message type
        or of another ``schema_version``, or its arrays do not match the fields' specs.
    """
    try:
        if type(buf) is bytes and buf[3:4] in _V23 and len(buf) >= 16 and buf[:3] == MAGIC:
            return _decode2b(buf)  # format 2 or 3 in bytes (every zenoh sample): the short path
        return _decode(buf)
    except DecodeError:
        raise
    except Exception as e:  # any other failure on foreign bytes is a malformed payload (numpy's dtype
        raise _fail(f"malformed payload ({type(e).__name__}: {e})") from e  # parser raises SyntaxError)


_V23 = (b"\x02", b"\x03")


def _decode(buf: bytes | bytearray | memoryview) -> Message:
    try:
        mv = memoryview(buf)
    except TypeError as e:
        raise _fail(f"expected bytes-like, got {type(buf).__name__}") from e
    if mv.ndim != 1 or mv.itemsize != 1:
        mv = mv.cast("B")
    if not mv.readonly:  # bytes (what zenoh's to_bytes gives) are read-only already
        mv = mv.toreadonly()
    n = len(mv)
    if n < _PREFIX.size:
        raise _fail(f"{n} bytes is shorter than the {_PREFIX.size}-byte prefix (truncated?)")
    magic, version, hlen, crc = _PREFIX.unpack_from(mv, 0)
    if magic != MAGIC:
        raise _fail(f"bad magic {bytes(magic)!r}, expected {MAGIC!r} (not a navflow message)")
    if version == 2 or version == 3:
        return _decode2(mv)
    if version != 1:
        raise _fail(f"wire format version {version}, this build reads versions 1, 2 and 3")
    if hlen > MAX_HEADER_BYTES or _PREFIX.size + hlen > n:
        raise _fail(f"header of {hlen} bytes does not fit in a {n}-byte payload (truncated?)")
    head = mv[_PREFIX.size : _PREFIX.size + hlen]
    if zlib.crc32(head) != crc:
        raise _fail("header checksum mismatch (corrupt payload)")
    head = bytes(head)
    data_start = _align(_PREFIX.size + hlen)
    lo, hi = head.find(b',"s":') + 5, head.rfind(b',"a":')
    known = _DECODE_CACHE.get((head[:lo], head[hi:])) if 5 <= lo <= hi else None
    if known is not None:
        return _decode_known(mv, head[lo:hi], data_start, known)
    meta, cls = _header_type(head, ("t", "v", "s", "a"))
    name, scalars, layout = meta["t"], meta["s"], meta["a"]
    if not isinstance(layout, list):
        raise _fail("array layout is not a list")
    if layout and n < data_start:
        raise _fail(f"{n}-byte payload ends before its data section at byte {data_start} (truncated?)")
    data = mv[data_start:]
    arrays: dict[str, np.ndarray] = {}
    for entry in layout:
        path, dtype, shape, off, nbytes = _check_layout(entry, len(data))
        if path in arrays:
            raise _fail(f"array {path!r} appears twice")
        arrays[path] = _array(data, dtype, shape, off, nbytes)
    fields = _fill(cls, scalars, "", arrays)
    if arrays:
        raise _fail(f"arrays {sorted(arrays)} are not fields of {name}")
    try:
        msg = cls.model_validate(fields)
    except ValidationError as e:
        raise _fail(f"{name} fields do not validate: {validation_errors_text(e)}") from e
    _remember(head, cls, layout)
    return msg


def _header_type(head: bytes, keys: tuple[str, ...]) -> tuple[dict, type]:
    """Parse a header seen for the first time: a JSON object with exactly ``keys``, naming a
    registered message type (``t``) of this build's schema version (``v``)."""
    try:
        meta = json.loads(head)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise _fail(f"header is not valid JSON: {e}") from e
    if not isinstance(meta, dict) or set(meta) != set(keys):
        raise _fail(f"header is not an object with keys {', '.join(keys)}")
    name, version = meta["t"], meta["v"]
    cls = MESSAGE_TYPES.get(name) if isinstance(name, str) else None
    if cls is None:
        raise _fail(f"unknown message type {name!r}")
    if version != cls.schema_version:
        raise _fail(f"{name} schema_version {version!r} on the wire, this build has {cls.schema_version}")
    return meta, cls


def _array(data: memoryview, dtype: np.dtype, shape: tuple[int, ...], off: int, nbytes: int) -> np.ndarray:
    if nbytes:
        if type(data.obj) is bytes:  # one constructor call (frombuffer + reshape is two); read-only
            return np.ndarray(shape, dtype, data, off)
        # np.ndarray(buffer=memoryview) keeps the memoryview's owner as base and releases the export:
        # a bytearray owner could then be made writeable through the array, or resized under it
        return np.frombuffer(data, dtype, nbytes // dtype.itemsize, off).reshape(shape)
    arr = np.empty(shape, dtype)
    arr.flags.writeable = False
    return arr


# (constant head, constant tail) -> (class, [(path split at dots, dtype, shape, off, nbytes)], data bytes)
_DECODE_CACHE: dict[tuple[bytes, bytes], tuple[type, tuple, int]] = {}


def _remember(head: bytes, cls: type, layout: list) -> None:
    """Cache a layout that just decoded and validated, if its header is in the encoder's form."""
    pre, post = _head_pieces(cls.__name__, cls.schema_version, layout)
    if not (head.startswith(pre) and head.endswith(post) and len(pre) + len(post) < len(head)):
        return  # not canonical (other key order or spacing): keep taking the full path
    entries = tuple((tuple(p.split(".")), np.dtype(dt), tuple(shape), off, nb) for p, dt, shape, off, nb in layout)
    if len(_DECODE_CACHE) >= _CACHE_MAX:
        _DECODE_CACHE.clear()
    _DECODE_CACHE[(pre, post)] = (cls, entries, max((off + nb for *_, off, nb in entries), default=0))


def _decode_known(mv: memoryview, scalars_json: bytes, data_start: int, known: tuple) -> Message:
    """Decode a header whose type and array layout were validated before: only the scalars vary.

    The header is ``pre + scalars_json + post`` with ``pre`` and ``post`` byte-identical to those
    of a header that passed every check of the full path, so parsing ``scalars_json`` alone is
    equivalent to parsing the whole header (a middle that is not one JSON value fails either way).
    """
    cls, entries, data_len = known
    try:
        fields = json.loads(scalars_json)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise _fail(f"header is not valid JSON: {e}") from e
    if not isinstance(fields, dict):
        raise _fail(f"fields of {cls.__name__!r} are not an object")
    n = len(mv)
    if entries and n < data_start + data_len:
        raise _fail(f"{n}-byte payload is shorter than its {data_start + data_len} bytes of header and arrays (truncated?)")
    data = mv[data_start:]
    for parts, dtype, shape, off, nbytes in entries:
        d = fields
        for part in parts[:-1]:
            d = d.get(part) if isinstance(d, dict) else None
            if not isinstance(d, dict):
                raise _fail(f"fields of {part!r} holding array {'.'.join(parts)!r} are not an object")
        d[parts[-1]] = _array(data, dtype, shape, off, nbytes)
    try:  # the scalars are validated; the arrays' dtype and shape were when the layout was cached
        return cls.model_validate(fields, context=TRUSTED_ARRAYS)
    except ValidationError as e:
        raise _fail(f"{cls.__name__} fields do not validate: {validation_errors_text(e)}") from e


# --- format 2: binary scalars ---------------------------------------------------------------------
# For message types whose scalar fields are all int / float / bool / str / Literal[str], Optional of
# one of these, or fixed tuples of them (every type but Mask and StereoMasks, whose label map is a
# dict), the scalars travel as one struct-packed block after a constant JSON header:
#
#     0   3  magic b"NVF"      3  1  version 2      4  4  u32 header length H
#     8   4  u32 block length S                     12 4  u32 CRC-32 of header + block
#     16  H  header: {"t": name, "v": schema_version, "f": [[path, code], ...], "a": [array layout]}
#     16+H S block: struct "<codes" (q int64, d float64, ? bool, I byte length of a str; an Optional
#            is a "?" presence flag before its slot), then the UTF-8 bytes of the str fields in order
#     ...      zero padding to a multiple of 8, then the arrays exactly as format 1
#
# The header is constant for a stream (type, field codes, array dtypes and shapes), so a receiver
# checks it once and afterwards only looks it up: no JSON parse, no pydantic call per message. The
# scalars are still checked per message against the fields' constraints (Ge, Gt, Le, Lt, Literal
# choices), and the message is built directly from the values (they have the field types by
# construction). Format 1 (JSON scalars) is still read, and written for the other types.
_PREFIX2 = struct.Struct("<3sBIII")
#: a message whose data section (its arrays) is at most this long has it checksummed too: the
#: CRC-32 of the data section is the scalar block's last 4 bytes (so the prefix's CRC covers it),
#: and the version byte is 3. A range estimate or a sonar scan whose array
#: bytes were damaged decoded as valid (0.8 m read as 1.4e308 m: "no obstacle"). Larger sections
#: (camera frames, masks, disparity maps) are left to the link's own checksums (TCP): a CRC-32 of
#: a 230 KB frame costs ~45 us on each side of a hop, a pixel flip steers nothing by itself
CRC_ARRAYS_MAX = 64 << 10
_CRC4 = struct.Struct("<I")
_CODES = {int: "q", float: "d", bool: "?", str: "s"}
_BOUNDS = {"Ge": ">=", "Gt": ">", "Le": "<=", "Lt": "<"}


def _leaf_code(ann: Any) -> tuple[str, tuple[str, ...] | None] | None:
    """(code, Literal choices) of a plain scalar annotation, or None."""
    if ann in _CODES:
        return _CODES[ann], None
    origin, args = typing.get_origin(ann), typing.get_args(ann)
    if origin is typing.Literal and args and all(isinstance(a, str) for a in args):
        return "s", tuple(args)
    if origin in (typing.Union, types.UnionType) and len(args) == 2 and type(None) in args:
        inner = _leaf_code(args[0] if args[1] is type(None) else args[1])
        if inner is not None and not inner[0].startswith(("?", "t")):
            return "?" + inner[0], inner[1]
    if origin is tuple and args and Ellipsis not in args and all(a in _CODES and a is not str for a in args):
        return "t" + "".join(_CODES[a] for a in args), None
    return None


class _Plan2:
    """Format-2 codec of one message class: generated extract / build functions (see :func:`_plan2`)."""

    __slots__ = ("fields", "fmt", "extract", "build", "array_paths", "specs", "str_slots", "memo")


@cache
def _plan2(cls: type[BaseModel]) -> _Plan2 | None:
    """The format-2 codec of ``cls``, or None if a field needs format 1 (see the section comment).

    Two functions are generated once per class (straight-line code over its fields, from the
    field names of the pydantic model): ``extract(msg) -> (struct values, str bytes, arrays)`` and
    ``build(values, strs, arrays) -> msg`` with the constraint checks inlined.
    """
    fields: list[list[str]] = []
    arrays: list[tuple[str, ArraySpec]] = []
    ex: list[str] = []  # lines of extract
    bd: list[str] = []  # lines of build
    fmt = ["<"]
    env: dict[str, Any] = {"_onew": object.__new__, "_set": object.__setattr__, "_fail": _fail}
    counter = {"v": 0, "s": 0, "o": 0}
    str_slots: list[int] = []

    def walk(c: type[BaseModel], obj: str, path: str) -> str | None:
        d = c.__pydantic_decorators__
        # the one model validator built without: Message._check_shapes, which _learn2 runs once per header
        own = [v for v in d.model_validators.values() if v.func is not Message._check_shapes]
        if (d.field_validators or own or d.validators or d.root_validators or c.__private_attributes__
                or c.model_post_init is not BaseModel.model_post_init or c.__new__ is not object.__new__):
            return None  # building without pydantic would skip these
        me = f"o{counter['o']}"
        counter["o"] += 1
        items = []
        for name, kind, extra in _plan(c):
            fpath, src = path + name, f"{obj}.{name}"
            if kind == _ARRAY:
                items.append(f"{name!r}: A[{len(arrays)}]")
                arrays.append((fpath, extra))
                continue
            if kind == _MODEL:
                sub = walk(extra, src, fpath + ".")
                if sub is None:
                    return None
                items.append(f"{name!r}: {sub}")
                continue
            field = c.model_fields[name]
            leaf = _leaf_code(field.annotation)
            if leaf is None:
                return None
            code, choices = leaf
            checks = []
            for m in field.metadata:
                op = _BOUNDS.get(type(m).__name__)
                if op is None:
                    return None
                checks.append((op, getattr(m, type(m).__name__.lower())))
            fields.append([fpath, code])
            x = f"x{len(fields)}"
            ex.append(f"    {x} = {src}")
            if code.startswith("t"):  # a fixed tuple: one slot per element
                if checks:
                    return None
                n = len(code) - 1
                vs = []
                for k in range(n):
                    ex.append(f"    V.append({x}[{k}])")
                    vs.append(f"V[{counter['v']}]")
                    counter["v"] += 1
                fmt.append(code[1:])
                val = "(" + ", ".join(vs) + ("," if n == 1 else "") + ")"
            else:
                opt = len(code) == 2 and code[0] == "?"  # "?" alone is a plain bool, "?q" an Optional int
                base = code[-1]
                if opt:
                    ex.append(f"    V.append({x} is not None)")
                    fmt.append("?")
                    flag = f"V[{counter['v']}]"
                    counter["v"] += 1
                if base == "s":
                    b = f"b{counter['s']}"
                    ex.append(f"    {b} = {x}.encode() if {x} is not None else b''")
                    ex.append(f"    S.append({b}); V.append(len({b}))")
                    fmt.append("I")
                    str_slots.append(counter["v"])
                    val = f"T[{counter['s']}]"
                    counter["s"] += 1
                    counter["v"] += 1
                else:
                    zero = {"q": "0", "d": "0.0", "?": "False"}[base]
                    ex.append(f"    V.append({x} if {x} is not None else {zero})" if opt else f"    V.append({x})")
                    fmt.append(base)
                    val = f"V[{counter['v']}]"
                    counter["v"] += 1
                guard = f" and {flag}" if opt else ""
                for op, bound in checks:
                    why = f"{c.__name__}.{name} must be {op} {bound!r}"
                    bname = f"B_{len(env)}"  # a constant of env: repr(inf) is no Python literal
                    env[bname] = bound
                    bd.append(f"    if not ({val} {op} {bname}){guard}: raise _fail({why!r})")
                if choices is not None:
                    cname = f"C_{len(env)}"
                    env[cname] = frozenset(choices)
                    why = f"{c.__name__}.{name} must be one of {sorted(choices)!r}"
                    bd.append(f"    if {val} not in {cname}{guard}: raise _fail({why!r})")
                if opt:
                    val = f"({val} if {flag} else None)"
            items.append(f"{name!r}: {val}")
        env[f"K_{me}"] = c
        # _new inlined (one call less per model): the instance, then its four pydantic slots; the
        # fields-set is a set display of the constant names (no set() over the dict)
        names = ", ".join(repr(name) for name, _, _ in _plan(c)) or "*()"  # {*()}: an empty set
        bd.append(f"    {me} = _onew(K_{me}); _set({me}, '__dict__', {{{', '.join(items)}}}); "
                  f"_set({me}, '__pydantic_fields_set__', {{{names}}}); "
                  f"_set({me}, '__pydantic_extra__', None); _set({me}, '__pydantic_private__', None)")
        return me

    top = walk(cls, "m", "")
    if top is None:
        return None
    src_ex = "def extract(m):\n    V = []\n    S = []\n" + "\n".join(l for l in ex if l) + \
        "\n    return V, S, (" + "".join(f"m.{p}, " for p, _ in arrays) + ")\n"
    src_bd = "def build(V, T, A):\n" + "\n".join(bd) + f"\n    return {top}\n"
    exec(compile(src_ex + src_bd, f"<navflow codec: {cls.__name__}>", "exec"), env)  # noqa: S102 - our own field names
    plan = _Plan2()
    plan.fields = fields
    plan.fmt = struct.Struct("".join(fmt))
    plan.extract, plan.build = env["extract"], env["build"]
    plan.array_paths = tuple(p for p, _ in arrays)
    plan.specs = tuple(s for _, s in arrays)
    plan.str_slots = tuple(str_slots)
    plan.memo = None
    return plan


def _new(cls: type[BaseModel], fields: dict) -> BaseModel:
    """An instance of ``cls`` holding ``fields`` as they are (every field present, already typed)."""
    obj = cls.__new__(cls)
    _set(obj, "__dict__", fields)
    _set(obj, "__pydantic_fields_set__", set(fields))
    _set(obj, "__pydantic_extra__", None)
    _set(obj, "__pydantic_private__", None)
    return obj


_set = object.__setattr__
# (class, dtypes and shapes) -> (header bytes, CRC-32 of the header, array offsets)
_ENCODE2_CACHE: dict[tuple, tuple[bytes, int, tuple[int, ...]]] = {}
# header bytes -> (plan, array entries, data bytes)
_DECODE2_CACHE: dict[bytes, tuple[_Plan2, tuple, int]] = {}
# header length -> (the last header of that length decoded, its CRC-32, plan, array entries, data
# bytes): the per-message path of :func:`_decode2b` (a stream repeats its header)
_HEAD2_BY_LEN: dict[int, tuple[bytes, int, _Plan2, tuple, int]] = {}


def _encode2(msg: Message, plan: _Plan2) -> list:
    vals, strs, arrays = plan.extract(msg)
    views = [a if a.flags.c_contiguous else np.ascontiguousarray(a) for a in arrays]
    cls = type(msg)
    key = (cls, tuple((a.dtype.str, a.shape) for a in views))
    tpl = _ENCODE2_CACHE.get(key)
    if tpl is None:
        layout, offsets, off = [], [], 0
        for path, a in zip(plan.array_paths, views):
            layout.append([path, a.dtype.str, list(a.shape), off, a.nbytes])
            offsets.append(off)
            off = _align(off + a.nbytes)
        head = _JSON.encode({"t": cls.__name__, "v": cls.schema_version, "f": plan.fields, "a": layout}).encode()
        if len(_ENCODE2_CACHE) >= _CACHE_MAX:
            _ENCODE2_CACHE.clear()
        tpl = _ENCODE2_CACHE[key] = (head, zlib.crc32(head), tuple(offsets))
    head, hcrc, offsets = tpl
    if MESSAGE_TYPES.get(cls.__name__) is cls:
        _remember2(plan, cls, views, head, hcrc, offsets)
    block = plan.fmt.pack(*vals)
    if strs:
        block = b"".join((block, *strs))
    acrc = _data_crc(offsets, views)
    if acrc is not None:
        block += _CRC4.pack(acrc)
    parts: list[Any] = [_PREFIX2.pack(MAGIC, 2 if acrc is None else 3, len(head), len(block), zlib.crc32(block, hcrc)),
                        head, block]
    return _data_parts(parts, _PREFIX2.size + len(head) + len(block), offsets, views)


def _data_crc(offsets: tuple[int, ...], views: list) -> int | None:
    """CRC-32 of the data section :func:`_data_parts` writes for ``views`` (each array at its
    offset, zero gaps between), or None: no arrays, or more than :data:`CRC_ARRAYS_MAX` bytes."""
    if not views:
        return None
    end = offsets[-1] + views[-1].nbytes
    if end > CRC_ARRAYS_MAX:
        return None
    crc, pos = 0, 0
    for off, arr in zip(offsets, views):
        if off > pos:
            crc = zlib.crc32(_PAD[:off - pos], crc)
        if arr.nbytes:
            crc = zlib.crc32(memoryview(arr).cast("B"), crc)
        pos = off + arr.nbytes
    return crc


# registered class -> its format-2 plan, once :func:`_encode2` encoded one of its messages: the
# fast path of :func:`encode_into` (the class check of ``_encode_parts`` passed for it then)
_FAST2: dict[type, _Plan2] = {}


def _remember2(plan: _Plan2, cls: type, views: list, head: bytes, hcrc: int, offsets: tuple[int, ...]) -> None:
    """Keep the layout just encoded as the plan's one-entry memo: ``(dtypes, shapes, strides,
    header, header CRC, [(array offset, nbytes, zero bytes before it)], data bytes, array offsets)``. A later
    message whose arrays have the same dtype objects, shapes and C-contiguous strides has this
    exact header (:func:`_encode2_into` checks that per message)."""
    if any(not v.flags.c_contiguous for v in views):
        return
    slots, pos = [], 0
    for off, v in zip(offsets, views):
        slots.append((off, v.nbytes, off - pos))
        pos = off + v.nbytes
    plan.memo = (tuple(v.dtype for v in views), tuple(v.shape for v in views), tuple(v.strides for v in views),
                 head, hcrc, tuple(slots), pos, tuple(offsets))
    _FAST2[cls] = plan


def _encode2_into(msg: Message, plan: _Plan2, out: bytearray) -> bool:
    """Write ``msg`` into ``out`` exactly as ``encode`` would, if its array layout is the plan's
    memo (False, nothing written, otherwise): straight into the buffer, no list of parts."""
    vals, strs, arrays = plan.extract(msg)
    dtypes, shapes, strides, head, hcrc, slots, data_len, offsets = plan.memo
    k = 0
    for a in arrays:  # same dtype object, shape and strides: the same C-contiguous layout
        if a.dtype is not dtypes[k] or a.shape != shapes[k] or a.strides != strides[k]:
            return False
        k += 1
    if k != len(dtypes):
        return False
    block = plan.fmt.pack(*vals)
    if strs:
        block = b"".join((block, *strs))
    acrc = _data_crc(offsets, arrays)  # of the same bytes as written below, or None (format 2)
    covered = acrc is not None
    if covered:  # the data section's CRC-32 ends the block
        block += _CRC4.pack(acrc)
    hlen, blen = len(head), len(block)
    pos = 16 + hlen + blen  # _PREFIX2.size
    if arrays:
        ds = (pos + 7) & -8  # _align
        total = ds + data_len
    else:
        total = pos
    n = len(out)
    if n > total:
        del out[total:]
    elif n < total:
        out.extend(bytes(total - n))
    with memoryview(out) as mv:
        _PREFIX2.pack_into(mv, 0, MAGIC, 3 if covered else 2, hlen, blen, zlib.crc32(block, hcrc))
        mv[16:16 + hlen] = head
        mv[16 + hlen:pos] = block
        if arrays:
            mv[pos:ds] = _PAD[:ds - pos]
            k = 0
            for off, nb, gap in slots:
                at = ds + off
                if gap:
                    mv[at - gap:at] = bytes(gap)
                if nb:
                    mv[at:at + nb] = memoryview(arrays[k]).cast("B")
                k += 1
    return True


def _scalars2(buf: bytes | memoryview, plan: _Plan2, base: int, blen: int, end: int) -> tuple[tuple, list[str]]:
    """The scalar block of a format-2 payload (``buf[base:end]``, ``blen`` bytes): the struct-packed
    values, then the UTF-8 strings whose lengths they hold; every length checked."""
    fmt = plan.fmt
    size = fmt.size
    if blen < size:
        raise _fail(f"scalar block of {blen} bytes, {size} needed")
    vals = fmt.unpack_from(buf, base)
    pos = base + size
    slots = plan.str_slots
    if len(slots) == 1 and vals[slots[0]] == 0:  # one empty string (a Header's usual frame_id): no slice
        strs: list[str] | tuple[str, ...] = ("",)
    else:
        strs = []
        for k in slots:
            ln = vals[k]
            if pos + ln > end:
                raise _fail("a string field runs past the scalar block (corrupt payload)")
            try:
                strs.append(str(buf[pos:pos + ln], "utf-8"))
            except UnicodeDecodeError as e:
                raise _fail(f"a string field is not UTF-8: {e}") from e
            pos += ln
    if pos != end:
        raise _fail(f"scalar block has {end - pos} bytes left over (corrupt payload)")
    return vals, strs


def _decode2b(b: bytes) -> Message:
    """:func:`_decode2` of a ``bytes`` payload (what zenoh's ``to_bytes`` gives), same checks,
    without the memoryview: arrays are read-only views of ``b``.

    A stream's header repeats on every message, so the last header seen with each length is kept
    with its CRC-32 (:data:`_HEAD2_BY_LEN`): ``b.startswith(head, 16)`` recognises it without a
    copy of the header or a dict lookup, and the checksum then only runs over the scalar block
    (``crc32(block, crc32(head))`` is ``crc32(head + block)``). Everything else is the checked
    path of a first header. Per message this runs right after a thread wake-up, when every step
    costs ~10x what it costs in a loop: it is written for few steps (one array, the usual Image,
    is one constructor call)."""
    n = len(b)
    _, version, hlen, blen, crc = _PREFIX2.unpack_from(b, 0)
    covered = version == 3  # the block ends with the data section's CRC-32
    base = 16 + hlen  # _PREFIX2.size
    end = base + blen
    if hlen > MAX_HEADER_BYTES or blen > MAX_HEADER_BYTES or end > n:
        raise _fail(f"header of {hlen} + {blen} bytes does not fit in a {n}-byte payload (truncated?)")
    last = _HEAD2_BY_LEN.get(hlen)
    if last is not None and b.startswith(last[0], 16):
        _, hcrc, plan, entries, data_len = last
        if zlib.crc32(b[base:end], hcrc) != crc:
            raise _fail("header checksum mismatch (corrupt payload)")
    else:
        if zlib.crc32(b[16:end]) != crc:
            raise _fail("header checksum mismatch (corrupt payload)")
        head = b[16:base]
        known = _DECODE2_CACHE.get(head)
        if known is None:
            known = _learn2(head, n - _align(end))
        plan, entries, data_len = known
        if len(_HEAD2_BY_LEN) >= _CACHE_MAX:
            _HEAD2_BY_LEN.clear()
        _HEAD2_BY_LEN[hlen] = (head, zlib.crc32(head), plan, entries, data_len)
    data_start = (end + 7) & -8  # _align
    if entries and n < data_start + data_len:
        raise _fail(f"{n}-byte payload is shorter than its {data_start + data_len} bytes of header and arrays (truncated?)")
    if covered:
        end = _check_data_crc(b, blen, end, data_start, data_len)
        blen -= 4
    vals, strs = _scalars2(b, plan, base, blen, end)
    if len(entries) == 1:  # one array (an Image): one constructor call, read-only (b is bytes)
        dt, shape, off, nb = entries[0]
        arrays = [np.ndarray(shape, dt, b, data_start + off) if nb else _array(None, dt, shape, off, nb)]
    else:
        arrays = []
        for dt, shape, off, nb in entries:
            arrays.append(np.ndarray(shape, dt, b, data_start + off) if nb else _array(None, dt, shape, off, nb))
    return plan.build(vals, strs, arrays)


def _check_data_crc(b: bytes | memoryview, blen: int, end: int, data_start: int, data_len: int) -> int:
    """Check a covered payload's data section against the CRC-32 that ends its scalar block
    (:data:`CRC_ARRAYS_MAX`); returns where the scalars end (before those 4 bytes)."""
    if blen < 4:
        raise _fail(f"scalar block of {blen} bytes cannot hold the arrays' checksum (corrupt payload)")
    (want,) = _CRC4.unpack_from(b, end - 4)
    got = zlib.crc32(memoryview(b)[data_start:data_start + data_len]) if data_len else 0
    if got != want:
        raise _fail("array data checksum mismatch (corrupt payload)")
    return end - 4


def _decode2(mv: memoryview) -> Message:
    n = len(mv)
    if n < _PREFIX2.size:
        raise _fail(f"{n} bytes is shorter than the {_PREFIX2.size}-byte prefix (truncated?)")
    _, version, hlen, blen, crc = _PREFIX2.unpack_from(mv, 0)
    covered = version == 3  # the block ends with the data section's CRC-32
    end = _PREFIX2.size + hlen + blen
    if hlen > MAX_HEADER_BYTES or blen > MAX_HEADER_BYTES or end > n:
        raise _fail(f"header of {hlen} + {blen} bytes does not fit in a {n}-byte payload (truncated?)")
    if zlib.crc32(mv[_PREFIX2.size:end]) != crc:
        raise _fail("header checksum mismatch (corrupt payload)")
    head = mv[_PREFIX2.size:_PREFIX2.size + hlen].tobytes()
    known = _DECODE2_CACHE.get(head)
    if known is None:
        known = _learn2(head, n - _align(end))
    plan, entries, data_len = known
    data_start = _align(end)
    if entries and n < data_start + data_len:
        raise _fail(f"{n}-byte payload is shorter than its {data_start + data_len} bytes of header and arrays (truncated?)")
    base = _PREFIX2.size + hlen
    if covered:
        end = _check_data_crc(mv, blen, end, data_start, data_len)
        blen -= 4
    vals, strs = _scalars2(mv, plan, base, blen, end)
    data = mv[data_start:]
    arrays = [_array(data, dt, shape, off, nb) for dt, shape, off, nb in entries]
    return plan.build(vals, strs, arrays)


def _learn2(head: bytes, data_len_avail: int) -> tuple[_Plan2, tuple, int]:
    """Check a format-2 header seen for the first time and cache what decoding it needs."""
    meta, cls = _header_type(head, ("t", "v", "f", "a"))
    name, fields, layout = meta["t"], meta["f"], meta["a"]
    plan = _plan2(cls)
    if plan is None or fields != plan.fields:
        raise _fail(f"{name} scalar fields on the wire {fields!r} do not match this build's")
    if not isinstance(layout, list) or len(layout) != len(plan.array_paths):
        raise _fail(f"{name} needs {len(plan.array_paths)} arrays, the header lists {layout!r}")
    entries = []
    for entry, path, spec in zip(layout, plan.array_paths, plan.specs):
        p, dtype, shape, off, nbytes = _check_layout(entry, max(data_len_avail, 0))
        if p != path:
            raise _fail(f"array {p!r} where {name} has {path!r}")
        if dtype != np.dtype(spec.dtype):
            raise _fail(f"array {path!r} has dtype {dtype}, {name} needs {spec.describe()}")
        if not any(len(shape) == len(s) and all(d is None or d == k for d, k in zip(s, shape)) for s in spec.shapes):
            raise _fail(f"array {path!r} has shape {shape}, {name} needs {spec.describe()}")
        entries.append((dtype, shape, off, nbytes))
    shapes = dict(zip(plan.array_paths, (e[1] for e in entries)))
    problem = cls.shape_problem(shapes.__getitem__)  # the arrays together: once per header, not per message
    if problem:
        raise _fail(problem)
    known = (plan, tuple(entries), max((off + nb for _, _, off, nb in entries), default=0))
    if len(_DECODE2_CACHE) >= _CACHE_MAX:
        _DECODE2_CACHE.clear()
    _DECODE2_CACHE[head] = known
    return known
