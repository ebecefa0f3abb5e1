"""Image-folder, video and camera sources on the opencv-doc sample data."""

from __future__ import annotations

import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from drivers.sources.camera import CameraSource, CameraTimeout
from drivers.sources.folder import ImageFolder, read_image
from drivers.sources.video import VideoSource
from nav_core.plugin import Context, EndOfStream

DATA = Path("/usr/share/doc/opencv-doc/examples/data")
needs_data = pytest.mark.skipif(not (DATA / "left01.jpg").exists(), reason="opencv-doc examples not installed")


@needs_data
def test_folder_pairs_with_sidecar(tmp_path):
    (tmp_path / "cam.yaml").write_text("width: 640\nheight: 480\nK: [[530, 0, 320], [0, 530, 240], [0, 0, 1]]\n"
                                       "dist: [-0.26, 0.1, 0, 0, 0]\n")
    node = ImageFolder({"pattern": str(DATA / "left[0-9][0-9].jpg"), "right_pattern": str(DATA / "right[0-9][0-9].jpg"),
                        "camera": "cam.yaml", "rate_hz": 2.0}, Context(base_dir=tmp_path))
    node.setup()
    assert node.camera["K"].shape == (3, 3)
    outs = []
    with pytest.raises(EndOfStream):
        while True:
            outs.append(node.process())
    assert len(outs) == len(list(DATA.glob("left[0-9][0-9].jpg"))) >= 10
    first = outs[0]["stereo"]
    assert first.left.data.shape == (480, 640, 3)
    assert np.array_equal(first.right.data, cv2.imread(str(DATA / "right01.jpg")))
    assert [o["image"].stamp_ns for o in outs[:3]] == [0, 500_000_000, 1_000_000_000]
    found, _ = cv2.findChessboardCorners(cv2.cvtColor(first.left.data, cv2.COLOR_BGR2GRAY), (9, 6))
    assert found


def test_a_grey_photo_read_as_colour_is_warned_about_once(tmp_path, capsys):
    """A folder of grey PNGs into a colour pipeline gave "no object pixels" on every frame and exit
    0, without a word: the first frame's three equal channels are said once (not for a colour one)."""
    grey = np.random.default_rng(0).integers(0, 256, (24, 32), dtype=np.uint8)
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"g{i}.png"), grey)
    node = ImageFolder({"pattern": str(tmp_path / "g*.png")}, Context(node_id="camera"))
    node.setup()
    for _ in range(3):
        assert node.process()["image"].data.shape == (24, 32, 3)
    err = capsys.readouterr().err.splitlines()
    assert err == [f"navflow: warning: node 'camera': {tmp_path / 'g0.png'} is a grey image (its three channels are "
                   "equal): a colour threshold finds no object in it; for grey photos set grayscale: true and use a "
                   "pipeline without colour stages"], err
    colour = np.dstack([grey, grey, 255 - grey])
    cv2.imwrite(str(tmp_path / "c0.png"), colour)
    node = ImageFolder({"pattern": str(tmp_path / "c*.png")}, Context(node_id="camera"))
    node.setup()
    node.process()
    node = ImageFolder({"pattern": str(tmp_path / "g*.png"), "grayscale": True}, Context(node_id="camera"))
    node.setup()
    node.process()
    assert capsys.readouterr().err == ""


def test_a_camera_sidecar_is_read_as_the_pipeline_files_are(tmp_path):
    """Exponent notation is a number there too, and a malformed sidecar is one line at its line:col
    (PyYAML's own error was four lines, out of setup)."""
    from drivers.sources.folder import load_camera_sidecar

    side = tmp_path / "cam.yaml"
    side.write_text("width: 320\nheight: 240\nK: [[2.6e2, 0, 160], [0, 2.6e2, 120], [0, 0, 1]]\npixel_m: 6e-6\n")
    cam = load_camera_sidecar(side)
    assert cam["K"][0, 0] == 260.0 and cam["pixel_m"] == 6e-6
    side.write_text("width: 320\nK: [[1, 0, 0], [0, 1, 0]\nheight: 240\n")
    with pytest.raises(ValueError, match=rf"^camera sidecar {re.escape(str(side))}:3:1: invalid YAML: expected ',' or ']'[^\n]*$"):
        load_camera_sidecar(side)


@needs_data
def test_folder_loops_and_checks_size(tmp_path):
    node = ImageFolder({"pattern": str(DATA / "left0[12].jpg"), "loop": True, "grayscale": True}, Context())
    node.setup()
    imgs = [node.process()["image"].data for _ in range(5)]
    assert np.array_equal(imgs[0], imgs[2]) and imgs[0].ndim == 2
    (tmp_path / "cam.yaml").write_text("width: 320\nheight: 240\n")
    node = ImageFolder({"pattern": str(DATA / "left01.jpg"), "camera": str(tmp_path / "cam.yaml")}, Context())
    node.setup()
    with pytest.raises(ValueError, match="left01.jpg.*640x480.*320x240"):
        node.process()


def test_folder_errors_name_the_file(tmp_path):
    (tmp_path / "a.png").write_bytes(b"not a png at all")
    node = ImageFolder({"pattern": "*.png"}, Context(base_dir=tmp_path))
    node.setup()
    with pytest.raises(ValueError, match=r"a\.png"):
        node.process()
    with pytest.raises(FileNotFoundError, match="nothing.*relative to"):
        ImageFolder({"pattern": "nothing*.jpg"}, Context(base_dir=tmp_path)).setup()
    with pytest.raises(FileNotFoundError, match=r"nothing\*\.jpg'$"):  # absolute: no base folder named
        ImageFolder({"pattern": str(tmp_path / "nothing*.jpg")}, Context(base_dir=tmp_path)).setup()
    (tmp_path / "l1.png").write_bytes(cv2.imencode(".png", np.zeros((4, 4, 3), np.uint8))[1].tobytes())
    with pytest.raises(ValueError, match="1 left files.*0 right"):
        ImageFolder({"pattern": "l*.png", "right_pattern": "r*.png"}, Context(base_dir=tmp_path)).setup()


@pytest.mark.skipif(not (DATA / "vtest.avi").exists(), reason="vtest.avi not installed")
def test_video_source_reads_frames():
    node = VideoSource({"path": str(DATA / "vtest.avi")}, Context())
    node.setup()
    try:
        frames = [node.process()["image"] for _ in range(5)]
    finally:
        node.teardown()
        node.teardown()
    ref = cv2.VideoCapture(str(DATA / "vtest.avi"))
    ok, f0 = ref.read()
    ref.release()
    assert ok and np.array_equal(frames[0].data, f0)
    assert frames[1].stamp_ns == int(round(1e9 / node.fps)) and frames[4].seq == 4


def test_video_end_of_stream_and_loop(tmp_path):
    path = tmp_path / "v.avi"
    w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (32, 24))
    for k in range(3):
        w.write(np.full((24, 32, 3), 60 * k, np.uint8))
    w.release()
    node = VideoSource({"path": str(path)}, Context())
    node.setup()
    for _ in range(3):
        node.process()
    with pytest.raises(EndOfStream):
        node.process()
    node.teardown()
    node = VideoSource({"path": str(path), "loop": True}, Context())
    node.setup()
    means = [node.process()["image"].data.mean() for _ in range(5)]
    node.teardown()
    assert means[3] == pytest.approx(means[0], abs=2)
    with pytest.raises(FileNotFoundError, match="missing.avi"):
        VideoSource({"path": str(tmp_path / "missing.avi")}, Context()).setup()


def test_a_video_that_opens_but_decodes_no_frame_is_an_error(tmp_path):
    # it ended as a normal end of stream: "end of stream after 0 ticks", exit 0
    path = tmp_path / "empty.avi"
    cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10, (32, 24)).release()  # a header, no frame
    for loop in (False, True):
        node = VideoSource({"path": str(path), "loop": loop}, Context())
        node.setup()
        with pytest.raises(ValueError, match=r"empty\.avi decoded no frame"):
            node.process()
        node.teardown()


@pytest.mark.skipif(not (DATA / "vtest.avi").exists(), reason="vtest.avi not installed")
def test_a_cut_off_recording_plays_what_it_has_and_says_so_once(tmp_path, capfd):
    """A recording that ends before the frame count its container declares used to end as if it
    were whole: here vtest.avi cut to its first 300 KB (OpenCV itself reads 16 of 795 frames)."""
    cut = tmp_path / "cut.avi"
    cut.write_bytes((DATA / "vtest.avi").read_bytes()[:300_000])
    ref = cv2.VideoCapture(str(cut))
    n_ref = 0
    while ref.read()[0]:
        n_ref += 1
    ref.release()
    assert 0 < n_ref < 795
    for loop in (False, True):
        node = VideoSource({"path": str(cut), "loop": loop}, Context(node_id="cam"))
        node.setup()
        got = 0
        try:
            for _ in range(2 * n_ref + 3):  # past the end twice when looping
                node.process()
                got += 1
        except EndOfStream:
            pass
        node.teardown()
        assert got == (2 * n_ref + 3 if loop else n_ref)
        warns = [ln for ln in capfd.readouterr().err.splitlines() if ln.startswith("navflow: warning:")]
        assert warns == [f"navflow: warning: node 'cam': {cut} ended after {n_ref} of the 795 frames its "
                         f"container declares (cut off or corrupt?)"]
    node = VideoSource({"path": str(DATA / "vtest.avi")}, Context(node_id="cam"))  # whole: no warning
    node.setup()
    with pytest.raises(EndOfStream):
        while True:
            node.process()
    node.teardown()
    assert node.seq == 795 and "warning" not in capfd.readouterr().err


class _DeadCapture:
    def __init__(self, frames):
        self.frames = frames

    def isOpened(self):
        return True

    def set(self, *a):
        return True

    def read(self):
        if self.frames:
            return True, self.frames.pop(0)
        return False, None

    def release(self):
        pass


def test_camera_that_stops_delivering_raises_after_timeout():
    class Cam(CameraSource):
        def open_capture(self):
            return _DeadCapture([np.zeros((8, 8, 3), np.uint8)])

    node = Cam({"timeout_s": 0.0}, Context())
    node.setup()
    assert node.process()["image"].data.shape == (8, 8, 3)
    with pytest.raises(CameraTimeout, match="device 0 delivered no frame"):
        node.process()
    node.teardown()
    node = Cam({"timeout_s": 60.0}, Context())
    node.setup()
    node.process()
    assert node.process() is None            # within the timeout: nothing yet, no error


def test_missing_camera_device_is_a_clear_error():
    node = CameraSource({"device": 63}, Context())
    with pytest.raises(RuntimeError, match="cannot open camera device 63"):
        node.setup()


@pytest.mark.parametrize("executor", ["lockstep", "realtime"])
def test_a_missing_camera_is_one_line_of_navflow_s_under_either_executor(tmp_path, executor):
    # OpenCV printed two "[ WARN:0@...] ... can't open camera by index" lines first, and the two
    # executors worded it differently ("failed:" / "failed in setup:")
    import subprocess
    import sys

    p = tmp_path / "cam.yaml"
    p.write_text("name: cam\nnodes:\n  cam: {plugin: source.camera, params: {device: 63}}\n"
                 "  rec: {plugin: core.recorder, inputs: {msg: cam/image}}\n")
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", str(p), "--executor", executor],
                       capture_output=True, text=True, cwd=Path(__file__).resolve().parents[2])
    assert r.returncode == 1 and len(r.stderr.splitlines()) == 1, r.stderr
    assert r.stderr.startswith("cam: node 'cam' failed in setup: RuntimeError: source.camera: cannot open camera "
                               "device 63 (/dev/video63)"), r.stderr


def test_folder_rejects_a_truncated_jpeg_and_images_of_another_size(tmp_path):
    # libjpeg decodes a cut-off JPEG with a grey bottom and only prints "Premature end of JPEG file": the run
    # went on with made-up pixels, exit 0. A right image of another size than the left, or a frame of another
    # size than the first, also went through (ranges from mismatched geometry, exit 0).
    rng = np.random.default_rng(0)
    full = cv2.imencode(".jpg", rng.integers(0, 255, (48, 64, 3), np.uint8))[1].tobytes()
    (tmp_path / "t.jpg").write_bytes(full[: len(full) // 2])
    node = ImageFolder({"pattern": "t.jpg"}, Context(base_dir=tmp_path))
    node.setup()
    with pytest.raises(ValueError, match=r"t\.jpg.*truncated"):
        node.process()
    # data after EOI is fine, even with a start-of-scan marker and no later end marker in it (a phone's
    # motion-photo video appended to the JPEG holds such bytes by chance about half the time)
    for trailer in (b"trailer after the end marker", b"mp4 \xff\xda\x00\x08 video data \xff\xd8"):
        (tmp_path / "t.jpg").write_bytes(full + trailer)
        node = ImageFolder({"pattern": "t.jpg"}, Context(base_dir=tmp_path))
        node.setup()
        assert node.process()["image"].data.shape == (48, 64, 3)
    progressive = cv2.imencode(".jpg", rng.integers(0, 255, (48, 64, 3), np.uint8),
                               [cv2.IMWRITE_JPEG_PROGRESSIVE, 1, cv2.IMWRITE_JPEG_RST_INTERVAL, 2])[1].tobytes()
    for cut, ok in ((len(progressive), True), (len(progressive) - 2, False), (len(progressive) * 2 // 3, False)):
        (tmp_path / "t.jpg").write_bytes(progressive[:cut])  # several scans, restart markers inside them
        node = ImageFolder({"pattern": "t.jpg"}, Context(base_dir=tmp_path))
        node.setup()
        if ok:
            assert node.process()["image"].data.shape == (48, 64, 3)
        else:
            with pytest.raises(ValueError, match="truncated"):
                node.process()

    def png(name, h, w):
        (tmp_path / name).write_bytes(cv2.imencode(".png", np.zeros((h, w, 3), np.uint8))[1].tobytes())

    png("l0.png", 48, 64), png("r0.png", 96, 128)
    node = ImageFolder({"pattern": "l*.png", "right_pattern": "r*.png"}, Context(base_dir=tmp_path))
    node.setup()
    with pytest.raises(ValueError, match=r"r0\.png.*128x96.*l0\.png.*64x48"):
        node.process()
    png("r0.png", 48, 64), png("l1.png", 96, 128), png("r1.png", 96, 128)
    node = ImageFolder({"pattern": "l*.png", "right_pattern": "r*.png"}, Context(base_dir=tmp_path))
    node.setup()
    node.process()
    with pytest.raises(ValueError, match=r"l1\.png.*128x96.*first.*64x48"):
        node.process()


def test_folder_names_a_cut_or_corrupt_png_in_one_line_without_libpng_s_own(tmp_path):
    """A cut-off PNG, or one with a flipped byte, failed with "cannot decode ... (corrupt or not an
    image)" under libpng's own "libpng error: Read Error" / "IDAT: CRC error" line on stderr."""
    import subprocess
    import sys

    rng = np.random.default_rng(1)
    full = cv2.imencode(".png", rng.integers(0, 255, (48, 64, 3), np.uint8))[1].tobytes()
    idat = full.index(b"IDAT") - 4
    flipped = bytearray(full)
    flipped[idat + 20] ^= 0x01
    cases = {"cut.png": (full[: len(full) // 2], f"truncated (its PNG chunk IDAT at byte {idat} is cut off at byte "
                                                 f"{len(full) // 2})"),
             "flip.png": (bytes(flipped), f"corrupt (its PNG chunk IDAT at byte {idat} fails its CRC)"),
             "noend.png": (full[:-12], f"truncated (its PNG data ends at byte {len(full) - 12} without an IEND chunk)")}
    for name, (raw, why) in cases.items():
        (tmp_path / name).write_bytes(raw)
        code = ("from drivers.sources.folder import read_image\n"
                f"try:\n    read_image({str(tmp_path / name)!r})\nexcept ValueError as e:\n    print(e)\n")
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           cwd=Path(__file__).resolve().parents[2])
        assert r.stdout == f"image file {tmp_path / name} is {why}\n", r.stdout
        assert r.stderr == "", r.stderr  # no libpng line: it never saw the file
    (tmp_path / "whole.png").write_bytes(full + b"bytes after IEND")
    node = ImageFolder({"pattern": "whole.png"}, Context(base_dir=tmp_path))
    node.setup()
    assert node.process()["image"].data.shape == (48, 64, 3)


def test_folder_names_an_empty_image_file_as_empty(tmp_path):
    """An audit: a zero-byte image in the folder quoted OpenCV's "(-215:Assertion failed)
    !buf.empty() in function 'imdecode_'"; it is the file that is empty."""
    rng = np.random.default_rng(2)
    (tmp_path / "a0.png").write_bytes(cv2.imencode(".png", rng.integers(0, 255, (8, 8, 3), np.uint8))[1].tobytes())
    (tmp_path / "a1.png").write_bytes(b"")
    node = ImageFolder({"pattern": "a*.png"}, Context(base_dir=tmp_path))
    node.setup()
    node.process()
    with pytest.raises(ValueError) as ei:
        node.process()
    assert str(ei.value) == f"image file {tmp_path / 'a1.png'} is empty (0 bytes)", str(ei.value)


@needs_data
def test_every_opencv_doc_png_passes_the_png_walk():
    from drivers.sources.folder import _png_problem

    pngs = sorted(DATA.rglob("*.png"))
    assert len(pngs) >= 10
    assert [p.name for p in pngs if _png_problem(p.read_bytes())] == []


@needs_data
def test_folder_poses_give_odometry_per_image(tmp_path):
    # three real photos and the robot's pose at each: a 0.4 m straight step, then a 0.3 m step while
    # turning 0.2 rad; odom carries the pose, the path length so far and the velocities between images
    (tmp_path / "poses.csv").write_text("file,x,y,theta\nleft01.jpg,0,0,0\nleft02.jpg,0.4,0,0\n"
                                        "left03.jpg,0.4,0.3,0.2\n")
    node = ImageFolder({"pattern": str(DATA / "left0[1-3].jpg"), "poses": "poses.csv", "rate_hz": 2.0},
                       Context(base_dir=tmp_path))
    node.setup()
    odoms = [node.process()["odom"] for _ in range(3)]
    assert [(o.x, o.y, o.theta) for o in odoms] == [(0, 0, 0), (0.4, 0, 0), (0.4, 0.3, 0.2)]
    assert [o.distance_m for o in odoms] == pytest.approx([0.0, 0.4, 0.7])
    assert [o.header.seq for o in odoms] == [0, 1, 2] and odoms[1].header.stamp_ns == 500_000_000
    assert odoms[1].v == pytest.approx(0.8) and odoms[1].omega == 0.0  # 0.4 m in 0.5 s
    assert odoms[2].v == pytest.approx(0.0, abs=1e-12) and odoms[2].omega == pytest.approx(0.4)  # sideways, turning


def _folder_problems(tmp_path, params: str, port: str) -> list:
    """The validation problems of a pipeline whose source.image_folder has ``params`` (a flow map's
    inside, on line 5 of p.yaml) and whose recorder reads its output ``port``."""
    from nav_core.errors import PipelineError
    from nav_core.graph import load_graph

    (tmp_path / "p.yaml").write_text(
        "name: p\nnodes:\n  cam:\n    plugin: source.image_folder\n"
        f"    params: {{{params}}}\n"
        f"  rec: {{plugin: core.recorder, inputs: {{msg: cam/{port}}}}}\n")
    with pytest.raises(PipelineError) as e:
        load_graph(tmp_path / "p.yaml")
    return e.value.problems


@needs_data
@pytest.mark.parametrize("text, why", [
    ("x,y\n0,0\n0.4,0\n", "poses.csv:1: the header row names no column theta"),
    ("x,y,theta\n0,0,0\n", "has 1 poses but 2 images match"),
    ("x,y,theta\n0,0,0\n0.4,abc,0\n", "poses.csv:3: y 'abc' is not a finite number"),
    ("x,y,theta\n0,0,0\n0.4,0\n", "poses.csv:3: 2 values, the header has 3"),
    ("file,x,y,theta\nleft02.jpg,0,0,0\nleft01.jpg,0.4,0,0\n", "pose 1 is for 'left02.jpg' but image 1 (in name order) is 'left01.jpg'"),
    ("", "is empty"),
    ("x,y,x,theta\n0,0,0,0\n0.4,0,0.4,0\n", "poses.csv:1: the header row names x more than once"),
])
def test_folder_poses_file_problems_are_named_before_the_run(tmp_path, text, why):
    (tmp_path / "poses.csv").write_text(text)
    (prob,) = _folder_problems(tmp_path, f"pattern: '{DATA}/left0[12].jpg', poses: poses.csv", "odom")
    assert str(prob).startswith(f"{tmp_path / 'p.yaml'}:5:") and "node 'cam' params.poses:" in str(prob) and why in str(prob), str(prob)


@needs_data
def test_folder_left_and_right_counts_are_checked_before_the_run(tmp_path):
    probs = _folder_problems(tmp_path, f"pattern: '{DATA}/left0[1-3].jpg', right_pattern: '{DATA}/right0[12].jpg'",
                             "stereo")
    assert "node 'cam' params.right_pattern: 2 files match" in str(probs[0])
    assert "but 3 files match pattern" in str(probs[0])


@needs_data
def test_folder_poses_from_a_spreadsheet_and_no_loop(tmp_path):
    # Excel's "CSV UTF-8" starts with a byte-order mark: the header read as '\ufeffx' ("names no column x")
    (tmp_path / "poses.csv").write_bytes("\ufeffx,y,theta\r\n0,0,0\r\n0.5,0,0\r\n".encode("utf-8"))
    node = ImageFolder({"pattern": str(DATA / "left0[12].jpg"), "poses": "poses.csv"}, Context(base_dir=tmp_path))
    node.setup()
    assert [node.process()["odom"].x for _ in range(2)] == [0.0, 0.5]
    # a second lap would jump the pose back to the first (the monocular rig then never ranged again)
    looping = ImageFolder({"pattern": str(DATA / "left0[12].jpg"), "poses": "poses.csv", "loop": True},
                          Context(base_dir=tmp_path))
    assert [name for name, _ in ImageFolder.check_params(looping.params, Context(base_dir=tmp_path))] == ["loop"]
    with pytest.raises(ValueError, match="loop with poses would jump the robot back"):
        looping.setup()


def _png(path: Path, value: int = 90, size=(8, 6)) -> None:
    import cv2

    cv2.imwrite(str(path), np.full((size[1], size[0], 3), value, np.uint8))


def test_folder_images_with_non_utf8_names_are_read_not_a_crash(tmp_path):
    """A file named left_\\xff\\xfe.png (bytes a glob hands back as surrogates) crashed the whole run in
    cv2.imread (SIGSEGV, exit 139, no message, no report): the image is decoded from its bytes."""
    import os

    d = os.fsencode(tmp_path)
    with open(d + b"/left_\xff\xfe.png", "wb") as f:
        import cv2

        f.write(cv2.imencode(".png", np.full((6, 8, 3), 77, np.uint8))[1].tobytes())
    node = ImageFolder({"pattern": "left_*.png"}, Context(base_dir=tmp_path))
    node.setup()
    assert int(node.process()["image"].data[0, 0, 0]) == 77


def test_folder_order_pairs_and_entries_that_are_not_files(tmp_path):
    """Frames play in natural order (img_10 came second); a pair whose numbers differ (a frame missing
    on one side) and a match that is a directory are check problems (the directory failed mid-run
    as 'image file not found')."""
    for i in (1, 2, 10):
        _png(tmp_path / f"img_{i}.png", value=i)
    node = ImageFolder({"pattern": "img_*.png"}, Context(base_dir=tmp_path))
    node.setup()
    assert [int(node.process()["image"].data[0, 0, 0]) for _ in range(3)] == [1, 2, 10]
    for name in ("left01", "left02", "left04", "right01", "right03", "right04"):
        _png(tmp_path / f"{name}.png")
    probs = _folder_problems(tmp_path, "pattern: 'left*.png', right_pattern: 'right*.png'", "stereo")
    assert len(probs) == 1 and "pair 2 is left02.png with right03.png: their numbers differ" in str(probs[0])
    (tmp_path / "right03.png").rename(tmp_path / "right02.png")
    (tmp_path / "left05.png").mkdir()
    probs = _folder_problems(tmp_path, "pattern: 'left*.png', right_pattern: 'right*.png'", "stereo")
    assert len(probs) == 1 and f"{tmp_path / 'left05.png'} is a directory" in str(probs[0]), probs


def test_folder_image_over_the_pixel_limit_is_named(tmp_path):
    """A PNG declaring 60000 x 60000 px: OpenCV's bare assertion text named no file."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 60000, 60000, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(b"\x00" * 64)) + chunk(b"IEND", b""))
    (tmp_path / "bomb.png").write_bytes(png)
    with pytest.raises(ValueError, match=f"cannot decode image file {tmp_path / 'bomb.png'}"):
        read_image(tmp_path / "bomb.png")


def test_a_still_image_given_as_a_video_plays_one_frame_and_says_so(tmp_path, capfd):
    """An audit: source.video with path: a PNG played one frame and ended (exit 0) without a word."""
    png = tmp_path / "photo.png"
    assert cv2.imwrite(str(png), np.full((24, 32, 3), 90, np.uint8))
    node = VideoSource({"path": str(png)}, Context(node_id="cam"))
    node.setup()
    assert node.process()["image"].data.shape == (24, 32, 3)
    with pytest.raises(EndOfStream):
        node.process()
    node.teardown()
    warns = [ln for ln in capfd.readouterr().err.splitlines() if ln.startswith("navflow: warning:")]
    assert warns == [f"navflow: warning: node 'cam': {png} is a still image: it plays as one frame "
                     f"(source.image_folder reads a folder of photos)"]
    node = VideoSource({"path": str(DATA / "vtest.avi")}, Context(node_id="cam"))  # a video: no warning
    node.setup()
    node.teardown()
    assert "warning" not in capfd.readouterr().err
