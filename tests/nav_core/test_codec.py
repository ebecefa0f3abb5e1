"""Property tests of the wire codec: exact round trips of every message type, and only DecodeError on corruption."""

from __future__ import annotations

import struct
import typing
import zlib

import annotated_types
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from pydantic import BaseModel, ValidationError

from nav_core.codec import FORMAT_VERSION, FORMAT_VERSIONS, MAGIC, DecodeError, _plan2, decode, encode, encode_into
from schemas.messages import MESSAGE_TYPES, Header, Image, Mask, Message, StereoPair, Twist
from schemas.ndarray import ArraySpec

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def _scalar_strategy(field) -> st.SearchStrategy:
    ann = field.annotation
    lo = next((m.ge for m in field.metadata if isinstance(m, annotated_types.Ge)), None)
    gt = next((m.gt for m in field.metadata if isinstance(m, annotated_types.Gt)), None)
    if ann is int:
        return st.integers(min_value=lo if lo is not None else (gt + 1 if gt is not None else None))
    if ann is float:
        if lo is not None or gt is not None:
            return st.floats(min_value=lo if lo is not None else gt, exclude_min=gt is not None, allow_nan=False)
        return st.floats(allow_nan=True, allow_infinity=True)
    return st.from_type(ann)


def _array_strategy(spec: ArraySpec, n: int | None = None) -> st.SearchStrategy:
    """Arrays of ``spec``; every free dimension ``n`` long when given, else 0-6 each."""
    def shape_for(s):
        return st.tuples(*[(st.integers(0, 6) if n is None else st.just(n)) if d is None else st.just(d) for d in s])

    shapes = st.one_of(*[shape_for(s) for s in spec.shapes])
    dtype = np.dtype(spec.dtype)
    return shapes.flatmap(lambda shp: hnp.arrays(dtype, shp))


def _relates_shapes(cls: type[BaseModel]) -> bool:
    """Whether ``cls`` checks its arrays' shapes together (``Message.shape_problem``)."""
    return getattr(cls, "shape_problem", None) is not None and cls.shape_problem.__func__ is not Message.shape_problem.__func__


def _validated(cls: type[BaseModel], d: dict):
    try:
        return cls.model_validate(d)
    except ValidationError:  # arrays whose shapes do not go together (a pair of a mono and a BGR image)
        return None


def model_strategy(cls: type[BaseModel], n: int | None = None) -> st.SearchStrategy:
    """Valid instances of ``cls``. A type whose arrays' shapes go together (one score per point, a
    stereo pair's images of one size) gets one length for every free dimension of its arrays and
    nested models', drawn once per instance, and the combinations it refuses are filtered out."""
    if n is None and _relates_shapes(cls):
        return st.integers(0, 6).flatmap(lambda k: model_strategy(cls, k))
    fields = {}
    for name, field in cls.model_fields.items():
        spec = next((m for m in field.metadata if isinstance(m, ArraySpec)), None)
        if spec is not None:
            fields[name] = _array_strategy(spec, n)
        elif isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel):
            fields[name] = model_strategy(field.annotation, n)
        else:
            fields[name] = _scalar_strategy(field)
    return st.fixed_dictionaries(fields).map(lambda d: _validated(cls, d)).filter(lambda m: m is not None)


def assert_same(a, b, path="msg"):
    """Exact equality: same types, arrays equal incl. dtype and shape, floats NaN-aware."""
    assert type(a) is type(b), f"{path}: {type(a)} != {type(b)}"
    if isinstance(a, BaseModel):
        for name in type(a).model_fields:
            assert_same(getattr(a, name), getattr(b, name), f"{path}.{name}")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, f"{path}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), path
    elif isinstance(a, float):
        assert (np.isnan(a) and np.isnan(b)) or a == b, f"{path}: {a} != {b}"
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{path}[{i}]")
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            assert_same(a[k], b[k], f"{path}[{k!r}]")
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


ALL_TYPES = sorted(MESSAGE_TYPES)


def test_every_type_but_the_labelled_masks_has_format_2():
    """A type's own model validator turns format 2 off (building without pydantic would skip it):
    Message._check_shapes is the one the codec runs itself, once per header. Adding it to six types
    had sent them to format 1, 2-3x slower to decode, and unreadable to an older build's format 2."""
    assert sorted(n for n, c in MESSAGE_TYPES.items() if _plan2(c) is None) == ["Mask", "StereoMasks"]
    pair = StereoPair(left=Image(data=np.zeros((4, 5, 3), np.uint8)), right=Image(data=np.ones((4, 5, 3), np.uint8)))
    assert encode(pair)[3] == 3  # format 2 with its small data section's CRC-32


@pytest.mark.parametrize("name", ALL_TYPES)
def test_every_type_round_trips(name):
    cls = MESSAGE_TYPES[name]

    reused = bytearray(b"stale bytes of an earlier message")

    @SETTINGS
    @given(model_strategy(cls))
    def check(msg):
        for version in (None, 1):  # format 2 where the type has a codec for it (else 1), and format 1
            buf = encode(msg, version=version)
            assert encode_into(msg, reused, version=version) is reused and reused == buf
            assert buf[:3] == MAGIC and buf[3] in FORMAT_VERSIONS
            if version == 1 or _plan2(cls) is None:  # (format 2 also falls back for a value it cannot carry)
                assert buf[3] == 1
            out = decode(buf)
            assert_same(msg, out)
            for _, value in out:
                if isinstance(value, np.ndarray):
                    assert not value.flags.writeable

    check()


@pytest.mark.parametrize("version", [None, 1])
def test_arrays_are_zero_copy_views_and_aligned(version):
    img = Image(data=np.arange(240 * 320 * 3, dtype=np.uint8).reshape(240, 320, 3))
    buf = encode(img, version=version)
    out = decode(buf)
    assert out.data.base is not None and not out.data.flags.owndata
    if buf[3] == 1:
        (hlen,) = struct.unpack_from("<I", buf, 4)
        start = (12 + hlen + 7) & ~7
    else:
        hlen, blen = struct.unpack_from("<II", buf, 4)
        start = (16 + hlen + blen + 7) & ~7
    assert start % 8 == 0 and bytes(buf[start : start + 16]) == img.data.tobytes()[:16]


def test_non_contiguous_and_nested_arrays():
    base = np.random.default_rng(1).integers(0, 256, (8, 10, 3), dtype=np.uint8)
    pair = StereoPair(
        header=Header(seq=5, stamp_ns=-7, frame_id="rig"),
        left=Image(header=Header(seq=1), data=base[:, ::2]),
        right=Image(data=base[:, 1::2]),
    )
    out = decode(encode(pair))
    assert_same(pair, out)
    assert out.left.data.flags.c_contiguous and out.right.data.flags.c_contiguous
    mono = Mask(data=base[::2, ::2, 1])  # a strided 2-D view
    assert_same(mono, decode(encode(mono)))


def test_mask_labels_keep_int_keys():
    m = Mask(data=np.zeros((2, 2), np.uint8), labels={1: "red", 255: "blue"})
    assert decode(encode(m)).labels == {1: "red", 255: "blue"}


@pytest.mark.parametrize("src", [bytearray, memoryview])
def test_accepts_other_buffers(src):
    img = Image(data=np.ones((3, 4), np.uint8))
    out = decode(src(encode(img)))
    assert_same(img, out)
    assert not out.data.flags.writeable


@pytest.mark.parametrize("version", [None, 1])
@pytest.mark.parametrize("src", [bytearray, lambda b: memoryview(bytearray(b)), lambda b: memoryview(bytearray(b)).toreadonly()],
                         ids=["bytearray", "memoryview", "readonly-memoryview"])
def test_arrays_of_a_mutable_buffer_stay_read_only_and_keep_it_exported(src, version):
    # a decoded array must hold the caller's buffer exported: the buffer cannot be resized (which
    # would leave the array pointing at freed memory) and the array cannot be made writeable
    img = Image(data=np.full((6, 8, 3), 7, np.uint8))
    buf = src(encode(img, version=version))
    out = decode(buf)
    with pytest.raises(ValueError):
        out.data.flags.writeable = True
    owner = buf.obj if isinstance(buf, memoryview) else buf
    with pytest.raises(BufferError):
        owner.extend(b"\0" * 4096)
    assert_same(img, out)


def _reencode(buf: bytes, mutate) -> bytes:
    """Rewrite the JSON header of an encoded message (valid CRC), keeping the data section."""
    import json

    (hlen,) = struct.unpack_from("<I", buf, 4)
    meta = json.loads(buf[12 : 12 + hlen])
    data = buf[(12 + hlen + 7) & ~7 :]
    mutate(meta)
    head = json.dumps(meta).encode()
    pre = struct.pack("<3sBII", MAGIC, 1, len(head), zlib.crc32(head)) + head
    return pre + bytes(-len(pre) % 8) + data


@pytest.mark.parametrize(
    "mutate, words",
    [
        (lambda m: m.__setitem__("v", 99), "schema_version"),
        (lambda m: m.__setitem__("t", "NoSuchType"), "unknown message type"),
        (lambda m: m["a"][0].__setitem__(1, "|i1"), "dtype int8"),
        (lambda m: m["a"][0].__setitem__(2, [5, 5]), "needs"),
        (lambda m: m["a"][0].__setitem__(2, [1, 30, 3]), "shape"),
        (lambda m: m["a"][0].__setitem__(3, 8), "beyond"),
        (lambda m: m["a"].clear(), "missing"),
        (lambda m: m["s"].__setitem__("extra", 1), "validate"),
        (lambda m: m["s"]["header"].__setitem__("seq", -1), "validate"),
        (lambda m: m["a"][0].__setitem__(1, "O"), "not a plain numeric dtype"),
        (lambda m: m["a"][0].__setitem__(1, ","), "not a plain numeric dtype"),  # numpy: SyntaxError
        (lambda m: m["a"][0].__setitem__(1, "u1," * 1000), "not a plain numeric dtype"),  # slow to parse
        (lambda m: m["a"][0].__setitem__(2, [0, 10**40, 3]), "shape"),
    ],
)
def test_semantic_corruption_is_named(mutate, words):
    buf = encode(Image(data=np.zeros((4, 5, 3), np.uint8)), version=1)
    with pytest.raises(DecodeError, match=words):
        decode(_reencode(buf, mutate))


def test_wrong_version_and_magic():
    buf = bytearray(encode(Twist(v=1.0)))
    bad = bytes(buf[:3]) + bytes([max(FORMAT_VERSIONS) + 1]) + bytes(buf[4:])
    with pytest.raises(DecodeError, match="format version"):
        decode(bad)
    with pytest.raises(DecodeError, match="magic"):
        decode(b"XYZ" + bytes(buf[3:]))
    with pytest.raises(DecodeError, match="bytes-like"):
        decode(12)  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ALL_TYPES)
def test_encode_into_after_another_message_of_the_class(name):
    """encode_into's layout memo comes from the class's last encoded message: a second message
    (other strings, scalars, array contents, perhaps the same array layout) is still encoded
    exactly as encode() encodes it on its own."""
    cls = MESSAGE_TYPES[name]
    out = bytearray()

    @SETTINGS
    @given(model_strategy(cls), model_strategy(cls))
    def check(first, second):
        encode(first)  # the memo now holds first's layout
        got = bytes(encode_into(second, out))
        assert got == encode(second)
        assert_same(second, decode(got))
        # the same arrays (so the same layout) under another header: a longer, non-ASCII frame id
        h = second.header
        third = second.model_copy(update={"header": Header(seq=h.seq + 1, stamp_ns=h.stamp_ns + 7,
                                                            frame_id=h.frame_id + "_lidar_é")})
        got = bytes(encode_into(third, out))
        assert got == encode(third)
        assert_same(third, decode(got))

    check()


def test_encode_into_resizes_and_reuses_the_buffer():
    big = Image(data=np.arange(6 * 8 * 3, dtype=np.uint8).reshape(6, 8, 3))
    small = Twist(header=Header(seq=1), v=1.0, omega=0.0)
    out = bytearray()
    for msg in (big, small, big, big, small):  # grows, shrinks, same size again
        assert encode_into(msg, out) == encode(msg)
        assert_same(msg, decode(bytes(out)))
    with pytest.raises(TypeError):
        encode_into(object(), out)  # type: ignore[arg-type]


SAMPLES = [
    Twist(header=Header(seq=3, stamp_ns=10, frame_id="base"), v=0.5, omega=-0.1),
    Image(data=np.random.default_rng(0).integers(0, 256, (6, 8, 3), dtype=np.uint8)),
    StereoPair(left=Image(data=np.zeros((4, 4, 3), np.uint8)), right=Image(data=np.ones((4, 4, 3), np.uint8))),
    MESSAGE_TYPES["SonarScan"](
        ranges=np.linspace(0, 1, 8), poses=np.zeros((8, 3)), valid=np.ones(8, bool), fire_time_ns=np.arange(8)
    ),
]


@pytest.mark.parametrize("version", [None, 1])
@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
@SETTINGS
@given(data=st.data())
def test_truncation_raises_decode_error_only(msg, version, data):
    buf = encode(msg, version=version)
    cut = data.draw(st.integers(0, len(buf) - 1))
    with pytest.raises(DecodeError):
        decode(buf[:cut])


@pytest.mark.parametrize("version", [None, 1])
@pytest.mark.parametrize("msg", SAMPLES, ids=lambda m: type(m).__name__)
@SETTINGS
@given(data=st.data())
def test_byte_flips_raise_decode_error_or_decode(msg, version, data):
    orig = encode(msg, version=version)
    buf = bytearray(orig)
    flips = data.draw(st.lists(st.tuples(st.integers(0, len(buf) - 1), st.integers(1, 255)), min_size=1, max_size=4))
    for i, x in flips:
        buf[i] ^= x
    if orig[3] == 1:
        (hlen,) = struct.unpack_from("<I", orig, 4)
        checked = 12 + hlen
        unchecked = range(checked, len(orig))  # the alignment padding and the arrays
    else:
        hlen, blen = struct.unpack_from("<II", orig, 4)
        covered = orig[3] == 3  # a small data section: its CRC-32 ends the scalar block
        checked = 16 + hlen + blen  # prefix, header and scalar block are CRC-checked
        unchecked = range(checked, ((checked + 7) & ~7) if covered else len(orig))
    flipped = [i for i in range(len(orig)) if buf[i] != orig[i]]
    try:
        out = decode(bytes(buf))
    except DecodeError:
        return
    # a flip can only go unnoticed in the alignment padding, or in a large (unchecksummed) data section
    assert all(i in unchecked for i in flipped), (flipped, unchecked)
    assert type(out) is type(msg)


def test_cached_header_is_byte_identical_to_one_json_dump():
    """The encoder's cached header pieces reproduce exactly the documented JSON header."""
    import json

    msg = StereoPair(
        header=Header(seq=3, frame_id="rig"),
        left=Image(header=Header(seq=1), data=np.zeros((4, 5, 3), np.uint8)),
        right=Image(header=Header(seq=2), data=np.ones((4, 5, 3), np.uint8)),
    )
    for _ in range(2):  # first call builds the template, the second uses it
        buf = encode(msg, version=1)
        hlen = struct.unpack_from("<I", buf, 4)[0]
        meta = json.loads(buf[12 : 12 + hlen])
        assert buf[12 : 12 + hlen] == json.dumps(meta, separators=(",", ":")).encode()
        assert [a[0] for a in meta["a"]] == ["left.data", "right.data"]


def test_known_layout_path_checks_like_the_full_path():
    """After a layout is cached, corrupt scalars, a nested model replaced by a scalar and a short
    payload still raise DecodeError, and the result equals a cold decode."""
    import nav_core.codec as codec

    msg = Image(header=Header(seq=7, stamp_ns=5, frame_id="cam"), data=np.arange(24, dtype=np.uint8).reshape(2, 4, 3))
    buf = encode(msg, version=1)
    codec._DECODE_CACHE.clear()
    cold = decode(buf)
    assert codec._DECODE_CACHE, "a canonical header is cached after a full decode"
    warm = decode(buf)
    assert warm.header == cold.header and np.array_equal(warm.data, cold.data) and not warm.data.flags.writeable

    def rebuilt(head: bytes) -> bytes:
        hlen = struct.unpack_from("<I", buf, 4)[0]
        start = (12 + hlen + 7) & ~7
        pad = (-(12 + len(head))) % 8
        return struct.pack("<3sBII", MAGIC, 1, len(head), zlib.crc32(head)) + head + bytes(pad) + buf[start:]

    hlen = struct.unpack_from("<I", buf, 4)[0]
    head = buf[12 : 12 + hlen]
    lo, hi = head.find(b',"s":') + 5, head.rfind(b',"a":')
    for scalars in (b'{"header":{"seq":-1}}', b'{"header":1}', b"[1]", b'{"header":{}},"x":{', b"{"):
        with pytest.raises(DecodeError):
            decode(rebuilt(head[:lo] + scalars + head[hi:]))
    ok = decode(rebuilt(head[:lo] + b'{"header":{"seq":9}}' + head[hi:]))
    assert ok.header.seq == 9 and np.array_equal(ok.data, msg.data)
    with pytest.raises(DecodeError):
        decode(buf[:-1])


# --- format 2 (binary scalars) -------------------------------------------------------------------
def _v2_parts(buf: bytes):
    """(header, scalar block, data section) of a format-2 payload; the block of a format-3 one
    (a small data section) is returned without its last 4 bytes, the data section's CRC-32."""
    hlen, blen = struct.unpack_from("<II", buf, 4)
    covered = buf[3] == 3
    head, block = buf[16 : 16 + hlen], buf[16 + hlen : 16 + hlen + blen]
    data = buf[(16 + hlen + blen + 7) & ~7 :]
    if covered:
        assert struct.unpack("<I", block[-4:])[0] == zlib.crc32(data)
        block = block[:-4]
    return head, block, data


def _v2_build(head: bytes, block: bytes, data: bytes) -> bytes:
    """A format-2 payload: no CRC of the data section (every build writes it for large data
    sections, builds before session 15 for all, and this one reads it)."""
    pre = struct.pack("<3sBIII", MAGIC, 2, len(head), len(block), zlib.crc32(head + block)) + head + block
    return pre + bytes(-len(pre) % 8) + data


def test_format2_layout_is_the_documented_one():
    import json

    msg = Image(header=Header(seq=7, stamp_ns=-5, frame_id="cam"), data=np.zeros((2, 3), np.uint8))
    buf = encode(msg)
    assert buf[3] == 3  # format 2 with the CRC of its small data section
    head, block, data = _v2_parts(buf)
    meta = json.loads(head)
    assert meta == {"t": "Image", "v": 1, "f": [["header.seq", "q"], ["header.stamp_ns", "q"], ["header.frame_id", "s"]],
                    "a": [["data", "|u1", [2, 3], 0, 6]]}
    assert head == json.dumps(meta, separators=(",", ":")).encode()
    assert block == struct.pack("<qqI", 7, -5, 3) + b"cam" and data == bytes(6)
    hlen, blen = struct.unpack_from("<II", buf, 4)  # a 6-byte data section: checksummed too
    assert blen == len(block) + 4 and buf[16 + hlen + len(block):][:4] == struct.pack("<I", zlib.crc32(data))
    assert encode(msg) == buf  # the cached template gives the same bytes


@pytest.mark.parametrize(
    "mutate, words",
    [
        (lambda m: m.__setitem__("v", 99), "schema_version"),
        (lambda m: m.__setitem__("t", "NoSuchType"), "unknown message type"),
        (lambda m: m["f"][0].__setitem__(1, "d"), "do not match"),
        (lambda m: m["a"][0].__setitem__(1, "|i1"), "dtype int8"),
        (lambda m: m["a"][0].__setitem__(2, [5, 5]), "needs"),
        (lambda m: m["a"][0].__setitem__(3, 8), "beyond"),
        (lambda m: m["a"].clear(), "arrays"),
        (lambda m: m.__setitem__("x", 1), "keys"),
    ],
)
def test_format2_header_corruption_is_named(mutate, words):
    import json

    head, block, data = _v2_parts(encode(Image(data=np.zeros((4, 5, 3), np.uint8))))
    meta = json.loads(head)
    mutate(meta)
    with pytest.raises(DecodeError, match=words):
        decode(_v2_build(json.dumps(meta).encode(), block, data))


def test_format2_scalars_are_checked_every_message():
    """With the header already cached, a block with a negative seq (Header.seq >= 0), a unit
    outside the Literal, a str that is not UTF-8 or a wrong length still raises DecodeError."""
    from schemas.messages import TrackCommand

    img = Image(header=Header(seq=1, frame_id="ab"), data=np.zeros((2, 2), np.uint8))
    head, block, data = _v2_parts(encode(img))
    decode(encode(img))  # cache the header
    seq_neg = struct.pack("<qqI", -1, 0, 2) + b"ab"
    with pytest.raises(DecodeError, match="seq must be >= 0"):
        decode(_v2_build(head, seq_neg, data))
    with pytest.raises(DecodeError, match="UTF-8"):
        decode(_v2_build(head, struct.pack("<qqI", 1, 0, 2) + b"\xff\xfe", data))
    with pytest.raises(DecodeError, match="runs past"):
        decode(_v2_build(head, struct.pack("<qqI", 1, 0, 9) + b"ab", data))
    with pytest.raises(DecodeError, match="left over"):
        decode(_v2_build(head, struct.pack("<qqI", 1, 0, 1) + b"ab", data))
    ok = decode(_v2_build(head, struct.pack("<qqI", 9, 4, 2) + b"xy", data))
    assert ok.header == Header(seq=9, stamp_ns=4, frame_id="xy")
    cmd = encode(TrackCommand(left=1.0, right=2.0, unit="volt"))
    h2, b2, _ = _v2_parts(cmd)
    bad = b2.replace(b"volt", b"watt")
    with pytest.raises(DecodeError, match="unit must be one of"):
        decode(_v2_build(h2, bad, b""))


def test_format2_streams_whose_headers_have_one_length_alternate():
    """The decoder keeps the last header of each length (the per-message path): two streams whose
    headers differ in one byte but not in length, decoded in turn, each get their own shape and
    values; under a kept header, a corrupt block, a corrupt header byte and a header with a valid
    CRC but a shape its field does not allow still raise DecodeError."""
    import json

    a = Image(header=Header(seq=1), data=np.arange(18, dtype=np.uint8).reshape(2, 3, 3))
    b = Image(header=Header(seq=2, frame_id="cam"), data=np.arange(24, dtype=np.uint8).reshape(2, 4, 3))
    ea, eb = encode(a), encode(b)
    assert struct.unpack_from("<I", ea, 4) == struct.unpack_from("<I", eb, 4)  # same header length
    assert _v2_parts(ea)[0] != _v2_parts(eb)[0]
    for _ in range(3):
        da, db = decode(ea), decode(eb)
        assert da.header == a.header and np.array_equal(da.data, a.data)
        assert db.header == b.header and np.array_equal(db.data, b.data)
        twice = decode(eb)  # the same header again, right after itself
        assert twice.header == b.header and twice.data.shape == (2, 4, 3)
    bad_block = bytearray(eb)
    bad_block[16 + len(_v2_parts(eb)[0])] ^= 1  # a bit of seq flipped, CRC left alone
    with pytest.raises(DecodeError, match="checksum"):
        decode(bytes(bad_block))
    bad_head = bytearray(eb)
    bad_head[20] ^= 1  # a header byte, same length
    with pytest.raises(DecodeError):
        decode(bytes(bad_head))
    head, block, data = _v2_parts(eb)
    meta = json.loads(head)
    meta["a"][0][2] = [2, 4, 4]  # a valid JSON header of the same length: 4 channels, not 3
    meta["a"][0][4] = 32
    forged = json.dumps(meta, separators=(",", ":")).encode()
    assert len(forged) == len(head)
    with pytest.raises(DecodeError, match="shape"):
        decode(_v2_build(forged, block, data + bytes(8)))
    assert decode(eb).data.shape == (2, 4, 3)  # and the real stream still decodes


def test_format2_strings_empty_and_not_decode_in_turn():
    """One empty str (a Header's usual frame_id) takes a short path; it and a non-empty one of the
    same type decode in turn to their own values."""
    for frame_id in ("", "camera", "", "é", ""):
        msg = Twist(header=Header(seq=3, stamp_ns=-4, frame_id=frame_id), v=0.5, omega=-1.5)
        got = decode(encode(msg))
        assert got == msg and got.header.frame_id == frame_id


def test_format2_falls_back_to_format1_for_values_it_cannot_carry():
    big = Image(header=Header(seq=2**70), data=np.zeros((1, 1), np.uint8))
    buf = encode(big)
    assert buf[3] == 1 and decode(buf).header.seq == 2**70
    assert encode(Mask(data=np.zeros((1, 1), np.uint8), labels={1: "x"}))[3] == 1  # dict field: format 1
    with pytest.raises(ValueError):
        encode(big, version=3)


# --- review of format 2: crafted scalar blocks with a valid CRC ---------------------------------
FORMAT2_TYPES = [n for n in ALL_TYPES if _plan2(MESSAGE_TYPES[n]) is not None]


def _minimal(cls: type[BaseModel]) -> BaseModel:
    """A message of ``cls`` with default scalars and 1-long arrays (every None dimension 1)."""
    kw = {}
    for name, field in cls.model_fields.items():
        spec = next((m for m in field.metadata if isinstance(m, ArraySpec)), None)
        if spec is not None:
            kw[name] = np.zeros(tuple(1 if d is None else d for d in spec.shapes[0]), spec.dtype)
        elif isinstance(field.annotation, type) and issubclass(field.annotation, BaseModel) and field.is_required():
            kw[name] = _minimal(field.annotation)
    return cls(**kw)


def _field_dict(m: BaseModel) -> dict:
    return {k: _field_dict(v) if isinstance(v, BaseModel) else v for k, v in m.__dict__.items()}


@pytest.mark.parametrize("name", FORMAT2_TYPES)
@SETTINGS
@given(data=st.data())
def test_format2_crafted_block_decodes_to_a_valid_message_or_raises(name, data):
    """Any struct values in the scalar block (valid CRC, cached header) give DecodeError or a
    message whose fields pass strict pydantic validation of its class (no None in a bool field)."""
    cls = MESSAGE_TYPES[name]
    plan = _plan2(cls)
    head, _, arrays = _v2_parts(encode(_minimal(cls)))
    draw = {
        "q": st.integers(-(2**63), 2**63 - 1),
        "d": st.floats(allow_nan=True, allow_infinity=True),
        "?": st.booleans(),
        "I": st.integers(0, 3),
    }
    vals = [data.draw(draw[c]) for c in plan.fmt.format[1:]]
    # each str slot holds its byte length; fill it with UTF-8 text or a Literal's choice
    strs = b"".join(data.draw(st.sampled_from([b"volt", "éé".encode(), b"abc"]))[: vals[k]].ljust(vals[k], b"x")
                    for k in plan.str_slots)
    try:
        out = decode(_v2_build(head, plan.fmt.pack(*vals) + strs, arrays))
    except DecodeError:
        return
    cls.model_validate(_field_dict(out), strict=True)


def test_format2_plain_bool_has_no_presence_flag():
    """A bool field (not Optional) is one '?' slot: a block without a presence flag decodes."""
    from schemas.messages import Collision

    msg = Collision(header=Header(seq=1, frame_id="b"), colliding=True, other="box", count=3)
    head, block, _ = _v2_parts(encode(msg))
    assert block == struct.pack("<qqI?Iq", 1, 0, 1, True, 3, 3) + b"b" + b"box"
    out = decode(_v2_build(head, struct.pack("<qqI?Iq", 1, 0, 1, False, 3, 3) + b"bbox", b""))
    assert out.colliding is False and out == Collision.model_validate(_field_dict(out), strict=True)


def test_format2_tuple_of_str_keeps_format1():
    """struct's "s" is one byte of bytes, not a str: a tuple of str fields has no format-2 codec
    (a crafted format-2 block would otherwise put bytes into a str field)."""

    class Labels(BaseModel):
        pair: tuple[str, str] = ("a", "b")

    assert _plan2(Labels) is None


def test_format2_infinite_bound_is_checked():
    """A constraint bound without a Python literal (inf) is checked, not a NameError at decode."""
    from pydantic import Field

    class Bounded(BaseModel):
        x: float = Field(0.0, lt=float("inf"))

    plan = _plan2(Bounded)
    assert plan.build((1.5,), [], []).x == 1.5
    with pytest.raises(DecodeError, match="must be <"):
        plan.build((float("inf"),), [], [])


def test_array_fields_refuse_a_conversion_that_changes_values():
    """same_kind let narrowing casts through: a uint16 frame's 300 became 44 in a uint8 Image, an int64
    region 2**31 + 5 became negative, 1e40 became inf as float32 (a data audit)."""
    from pydantic import ValidationError

    from schemas.messages import Image

    with pytest.raises(ValidationError, match="do not fit uint8"):
        Image(data=np.array([[[300, 65535, 256]]], np.uint16))
    ok = Image(data=np.array([[[3, 255, 0]]], np.uint16))  # values that fit are converted
    assert ok.data.dtype == np.uint8 and ok.data.tolist() == [[[3, 255, 0]]]
    from schemas.ndarray import ArraySpec

    with pytest.raises(ValueError, match="would become inf as float32"):
        ArraySpec("float32", ((None,),)).check(np.array([1.0, 1e40]))
    assert ArraySpec("float32", ((None,),)).check(np.array([1.0, np.inf, np.nan])).dtype == np.float32  # no loss
    with pytest.raises(ValueError, match="do not fit int32"):
        ArraySpec("int32", ((None,),)).check(np.array([2**31 + 5], np.int64))
    with pytest.raises(ValueError, match="do not fit int64"):
        ArraySpec("int64", ((None,),)).check(np.array([2**63 + 1], np.uint64))


@pytest.mark.parametrize("version", [1, None])
def test_unaligned_array_offset_is_refused(version):
    """Every array offset is a multiple of 8 (module docstring): a header naming offset 4, with a
    valid CRC and enough bytes behind it, is refused by name, not mapped onto the unaligned bytes.
    The same payload with the array moved to offset 8 decodes (only the alignment is wrong)."""
    import json

    msg = Image(header=Header(seq=2), data=np.arange(60, dtype=np.uint8).reshape(4, 5, 3))
    buf = encode(msg, version=version)
    assert buf[3] == (version or 3)  # 60 array bytes: format 3 (format 2 with their CRC-32)

    def with_offset(off: int) -> bytes:
        if version == 1:
            def mutate(m):
                m["a"][0][3] = off

            out = _reencode(buf, mutate)
            return out + bytes(8)  # room for 60 bytes at any offset up to 8
        head, block, data = _v2_parts(buf)
        meta = json.loads(head)
        meta["a"][0][3] = off
        return _v2_build(json.dumps(meta, separators=(",", ":")).encode(), block, data + bytes(8))

    def shifted(payload: bytes, off: int) -> bytes:  # the 60 array bytes really placed at ``off``
        start = len(payload) - 68
        return payload[:start] + bytes(off) + payload[start:start + 60] + bytes(8 - off)

    ok = decode(shifted(with_offset(8), 8))
    assert ok.header == msg.header and np.array_equal(ok.data, msg.data)
    with pytest.raises(DecodeError, match=r"array 'data': bad offset 4 / nbytes 60"):
        decode(shifted(with_offset(4), 4))


def test_format2_truncation_under_a_known_header_is_named():
    """Once a format-2 header is known (kept per length, or in the layout cache), a payload cut
    inside its data section is refused by its own check, naming both sizes and 'truncated' — not
    left to fail inside numpy and come out as the catch-all 'malformed payload (...)'."""
    import re

    import nav_core.codec as codec

    msg = Image(header=Header(seq=3, frame_id="cam"), data=np.arange(60, dtype=np.uint8).reshape(4, 5, 3))
    buf = encode(msg)
    assert type(buf) is bytes and buf[3] == 3  # format 2 with its small data section's CRC-32
    hlen, blen = struct.unpack_from("<II", buf, 4)
    need = ((16 + hlen + blen + 7) & ~7) + 60  # the documented layout: aligned data section, 60 bytes
    assert need == len(buf)
    for known in ("kept header", "layout cache"):
        assert decode(buf).header == msg.header  # the header is known now
        if known == "layout cache":
            codec._HEAD2_BY_LEN.clear()  # only the layout cache knows it
        for cut in (1, 31, 60):
            for payload in (buf[:-cut], bytearray(buf[:-cut])):  # the bytes path and the memoryview path
                words = f"{need - cut}-byte payload is shorter than its {need} bytes of header and arrays (truncated?)"
                with pytest.raises(DecodeError, match=re.escape(words)):
                    decode(payload)
    codec._HEAD2_BY_LEN.clear()
    codec._DECODE2_CACHE.clear()
    with pytest.raises(DecodeError, match=r"lie beyond the \d+-byte payload \(truncated\?\)"):
        decode(buf[:-1])  # a header never seen: its layout check names the truncation


def _pair_of(left: np.ndarray, right: np.ndarray, build=StereoPair) -> StereoPair:
    return build(left=Image(data=left), right=Image(data=right))


@pytest.mark.parametrize("version", [None, 1])  # format 2 (the default) and 1
def test_arrays_that_do_not_go_together_are_refused_locally_and_on_the_wire(version):
    # a user's driver (or another program on the key) sent a 320x240 left and 160x120 right
    # image: the stereo chain measured a confident range from it ("valid": true)
    big, small = np.zeros((240, 320, 3), np.uint8), np.zeros((120, 160, 3), np.uint8)
    with pytest.raises(ValueError, match=r"StereoPair: the right image is 160x120 bgr8 but the left image is 320x240 bgr8"):
        _pair_of(big, small)
    with pytest.raises(ValueError, match=r"the right image is 320x240 mono8 but the left image is 320x240 bgr8"):
        _pair_of(big, big[..., 0])  # a mono right camera beside a colour left one
    foreign = StereoPair.model_construct(left=Image(data=big), right=Image(data=small))  # built without checks
    buf = encode(foreign, version=version)
    assert buf[3] == (2 if version is None else 1)
    for _ in range(2):  # the first decode learns the header, the second takes the cached path
        with pytest.raises(DecodeError, match=r"StereoPair: the right image is 160x120 bgr8 but the left image is 320x240 bgr8"):
            decode(buf)
    good = _pair_of(big, big)
    assert_same(good, decode(encode(good, version=version)))
    from schemas.messages import Correspondences, InterestPoints, SonarScan, StereoInterestPoints

    f32 = np.float32
    with pytest.raises(ValueError, match="Correspondences: right has 2 entries but left has 3"):
        Correspondences(left=np.zeros((3, 2), f32), right=np.zeros((2, 2), f32), score=np.zeros(3, f32))
    with pytest.raises(ValueError, match="InterestPoints: region has 2 entries but points has 3"):
        InterestPoints(points=np.zeros((3, 2), f32), scores=np.zeros(3, f32), region=np.zeros(2, np.int32))
    InterestPoints(points=np.zeros((3, 2), f32), scores=np.zeros(3, f32))  # no regions: fine
    with pytest.raises(ValueError, match="SonarScan: valid has 23 entries but ranges has 24"):
        SonarScan(ranges=np.zeros(24), poses=np.zeros((24, 3)), valid=np.ones(23, bool), fire_time_ns=np.zeros(24, np.int64))
    bad_left = InterestPoints.model_construct(points=np.zeros((3, 2), f32), scores=np.zeros(1, f32),
                                              region=np.zeros(0, np.int32), split_u=None)
    ok = InterestPoints(points=np.zeros((1, 2), f32), scores=np.zeros(1, f32))
    foreign_pts = StereoInterestPoints.model_construct(left=bad_left, right=ok)
    # one line, naming the side: format 2 checks the shapes of the header ("StereoInterestPoints:
    # left.scores ..."), format 1 validates the fields ("left: InterestPoints: scores ...")
    with pytest.raises(DecodeError, match=r"^[^\n]*left(: InterestPoints: |\.)scores has 1 entries but (left\.)?points "
                                          r"has 3[^\n]*$"):
        decode(encode(foreign_pts, version=version))


def test_a_damaged_array_of_a_small_message_is_refused_and_a_frame_is_left_to_the_link():
    """An audit flipped bits in the array bytes of encoded messages: ~340 of 3,000 damaged
    RangeEstimates decoded as valid, one reading its 0.8 m obstacle as 1.4e308 m ('no obstacle')
    with valid=True. A data section up to CRC_ARRAYS_MAX bytes is checksummed now (every bit of it);
    a camera frame's is not (a CRC-32 of 230 KB costs ~45 us a side; TCP checks it on the wire), and
    payloads without the checksum (earlier builds') still decode."""
    from nav_core.codec import CRC_ARRAYS_MAX
    from schemas.messages import RangeEstimate

    m = RangeEstimate(header=Header(seq=1, stamp_ns=1, frame_id="x"), method="m", valid=True, ranges=np.array([0.8]),
                      bearings=np.array([0.1]), lateral=np.array([0.0]), free_left_m=0.3, free_right_m=0.2,
                      depths=np.array([0.8] * 4))
    buf = encode(m)
    assert bytes(encode_into(m, bytearray())) == buf  # the per-stream fast path writes the same checksum
    head, block, data = _v2_parts(buf)
    start = len(buf) - len(data)
    for bit in range(len(data) * 8):
        bad = bytearray(buf)
        bad[start + bit // 8] ^= 1 << bit % 8
        for payload in (bytes(bad), bad):  # the bytes path and the memoryview path
            with pytest.raises(DecodeError, match="array data checksum mismatch"):
                decode(payload)
    old = decode(_v2_build(head, block, data))  # as a build before the checksum wrote it
    assert np.array_equal(old.ranges, m.ranges) and old.valid
    frame = Image(data=np.zeros((240, 320, 3), np.uint8))
    assert frame.data.nbytes > CRC_ARRAYS_MAX
    fb = bytearray(encode(frame))
    assert fb[3] == 2  # format 2: no checksum of the pixels
    fb[-1] ^= 1
    assert decode(bytes(fb)).data[-1, -1, -1] == 1
