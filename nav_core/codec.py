"""Binary wire codec for navflow messages: no pickle, no JSON for pixel data.

Layout of one encoded message (all integers little-endian)::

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
flatten recursively; an array path joins field names with dots (``"left.data"``). Only the small
header is CRC-protected: the pixel payload is protected by the transport (TCP, shared memory), and
checksumming 230 KB would cost more than the copy itself.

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
import struct
import zlib
from functools import cache
from typing import Any

import numpy as np
from pydantic import BaseModel, ValidationError

from schemas.messages import MESSAGE_TYPES, Message
from schemas.ndarray import TRUSTED_ARRAYS, ArraySpec

MAGIC = b"NVF"
FORMAT_VERSION = 1
_PREFIX = struct.Struct("<3sBII")  # magic, version, header length, header crc32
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


def encode(msg: Message) -> bytes:
    """Serialise a message to navflow's binary wire format.

    Parameters
    ----------
    msg : Message
        Any registered message (a subclass of :class:`schemas.messages.Message`).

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
    cls = type(msg)
    if MESSAGE_TYPES.get(cls.__name__) is not cls:
        raise TypeError(f"{cls.__name__} is not a registered navflow message type")
    arrays: list[tuple[str, np.ndarray]] = []
    scalars = _flatten(msg, "", arrays)
    views = [arr if arr.flags.c_contiguous else np.ascontiguousarray(arr) for _, arr in arrays]
    key = (cls, tuple((path, arr.dtype.str, arr.shape) for (path, _), arr in zip(arrays, views)))
    tpl = _ENCODE_CACHE.get(key)
    if tpl is None:
        tpl = _encode_template(key)
    pre, post, offsets = tpl
    head = b"".join((pre, _JSON.encode(scalars).encode(), post))
    parts: list[Any] = [_PREFIX.pack(MAGIC, FORMAT_VERSION, len(head), zlib.crc32(head)), head]
    if not views:
        return b"".join(parts)
    pos = _PREFIX.size + len(head)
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
    return b"".join(parts)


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
    try:
        dtype = np.dtype(dt)
    except TypeError as e:
        raise _fail(f"array {path!r}: unknown dtype {dt!r}") from e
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
        return _decode(buf)
    except DecodeError:
        raise
    except (ValueError, TypeError, KeyError, IndexError, OverflowError, RecursionError, MemoryError, struct.error) as e:
        raise _fail(f"malformed payload ({type(e).__name__}: {e})") from e


def _decode(buf: bytes | bytearray | memoryview) -> Message:
    try:
        mv = memoryview(buf)
    except TypeError as e:
        raise _fail(f"expected bytes-like, got {type(buf).__name__}") from e
    if mv.ndim != 1 or mv.itemsize != 1:
        mv = mv.cast("B")
    mv = mv.toreadonly()
    n = len(mv)
    if n < _PREFIX.size:
        raise _fail(f"{n} bytes is shorter than the {_PREFIX.size}-byte prefix (truncated?)")
    magic, version, hlen, crc = _PREFIX.unpack_from(mv, 0)
    if magic != MAGIC:
        raise _fail(f"bad magic {bytes(magic)!r}, expected {MAGIC!r} (not a navflow message)")
    if version != FORMAT_VERSION:
        raise _fail(f"wire format version {version}, this build reads version {FORMAT_VERSION}")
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
    try:
        meta = json.loads(head)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:
        raise _fail(f"header is not valid JSON: {e}") from e
    if not isinstance(meta, dict) or set(meta) != {"t", "v", "s", "a"}:
        raise _fail("header is not an object with keys t, v, s, a")
    name, schema_version, scalars, layout = meta["t"], meta["v"], meta["s"], meta["a"]
    cls = MESSAGE_TYPES.get(name) if isinstance(name, str) else None
    if cls is None:
        raise _fail(f"unknown message type {name!r}")
    if schema_version != cls.schema_version:
        raise _fail(f"{name} schema_version {schema_version!r} on the wire, this build has {cls.schema_version}")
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
        raise _fail(f"{name} fields do not validate: {e}") from e
    _remember(head, cls, layout)
    return msg


def _array(data: memoryview, dtype: np.dtype, shape: tuple[int, ...], off: int, nbytes: int) -> np.ndarray:
    if nbytes:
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
        raise _fail(f"{cls.__name__} fields do not validate: {e}") from e
