"""A GL failure is one line naming its cause, exit 1: an unknown MUJOCO_GL value (the valid ones),
a backend library that is missing (the install command), an image too large for the framebuffer
(the size and the limit). Before, each gave "Install the backend: apt-get install libegl1 ..."
although the packages were installed, and an empty MUJOCO_GL printed GLFW warnings over lines."""

import ctypes.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
EGL_INSTALL = "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1"
NOT_A_BACKEND = ("the valid values are egl, osmesa, glfw and glx, and navflow renders with egl (headless, no display "
                 "needed): export MUJOCO_GL=egl or unset it")


def run_with(backend: str, **more: str) -> tuple[int, list[str]]:
    # (PYOPENGL_PLATFORM: mujoco's egl backend sets it in this process's environment when a test renders)
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "PYOPENGL_PLATFORM")}
    env.update(MUJOCO_GL=backend, **more)
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", "pipelines/atrv_rotated.yaml", "--frames", "2"],
                       cwd=REPO, env=env, capture_output=True, text=True)
    return r.returncode, r.stderr.splitlines()


def reason(line: str) -> str:
    """The failure of the sim's setup, without the run's wall-clock tail."""
    m = re.fullmatch(r"atrv_rotated: node 'sim' failed in setup: (.*) \(0 ticks, [0-9.]+ s wall clock\)", line)
    assert m, line
    return m.group(1)


@pytest.mark.parametrize("backend, want", [
    ("no_such_backend", f"ImportError: MUJOCO_GL=no_such_backend is not a GL backend: {NOT_A_BACKEND}"),
    ("", f"ImportError: MUJOCO_GL is set but empty: {NOT_A_BACKEND}"),
])
def test_an_unknown_gl_backend_names_the_valid_values_in_one_line(backend, want):
    code, lines = run_with(backend)
    assert code == 1 and len(lines) == 1, lines  # (no GLFWError warnings before it)
    assert reason(lines[0]) == want


@pytest.mark.parametrize("backend", ["glfw", "glx"])  # glx: MuJoCo's glfw context (a review: it was refused)
def test_glfw_without_a_display_says_so_in_one_line(backend):
    code, lines = run_with(backend)
    assert code == 1 and len(lines) == 1, lines
    assert reason(lines[0]) == (f"RuntimeError: MUJOCO_GL={backend} needs a display and neither DISPLAY nor "
                                "WAYLAND_DISPLAY is set: navflow renders headless with MUJOCO_GL=egl")


@pytest.mark.skipif(ctypes.util.find_library("OSMesa") is not None, reason="libOSMesa is installed here")
def test_a_missing_backend_library_names_what_to_install():
    code, lines = run_with("osmesa")
    assert code == 1 and len(lines) == 1, lines
    assert reason(lines[0]) == (
        "ImportError: MuJoCo could not load its GL backend (MUJOCO_GL=osmesa): AttributeError: 'NoneType' object "
        "has no attribute 'glGetError'; libOSMesa is not installed: apt-get install libosmesa6, or use MUJOCO_GL=egl "
        f"(navflow's default: {EGL_INSTALL})")


def test_a_pyopengl_platform_of_another_backend_is_named():
    code, lines = run_with("osmesa", PYOPENGL_PLATFORM="egl")
    assert code == 1 and len(lines) == 1, lines
    assert reason(lines[0]) == ("ImportError: PYOPENGL_PLATFORM=egl does not match MUJOCO_GL=osmesa: PyOpenGL must "
                                "load the same backend as MuJoCo; unset PYOPENGL_PLATFORM (MuJoCo sets it) or set it "
                                "to osmesa")


def test_a_framebuffer_too_large_for_the_driver_names_the_size_and_the_limit():
    # (a profile's camera.width may be at most 4096 px: a larger one is a check error, test_sim_checks; the
    # Simulator's max_width reaches the framebuffer without the profile)
    from drivers.sim.core import Simulator
    from tests.drivers.conftest import make_robot, make_world

    with Simulator(make_robot(), make_world([]), max_width=20000) as sim:
        with pytest.raises(RuntimeError) as ei:
            sim.prepare_rendering()
    msg = str(ei.value)
    assert re.fullmatch(
        r"MuJoCo could not create its offscreen framebuffer of 20000 x 240 px \(MUJOCO_GL=egl: FatalError: Offscreen "
        r"framebuffer is not complete, error 0x8cd6\): the image is larger than the GL driver allows( \(at most \d+ px "
        r"a side here\))?; the robot profile's camera.width and camera.height may be at most 4096 px", msg), msg
    assert "apt-get" not in msg


def test_an_image_larger_than_the_framebuffer_names_both_sizes():
    # mujoco.Renderer's own check: a multi-line ValueError that was given the install advice
    from drivers.sim.core import Simulator
    from tests.drivers.conftest import make_robot, make_world

    with Simulator(make_robot(), make_world([])) as sim:
        with pytest.raises(RuntimeError) as ei:
            sim.render_mono(1000, 240)
    assert str(ei.value) == ("an image of 1000 x 240 px is larger than the model's offscreen framebuffer of 320 x 240 "
                             "px: give the Simulator max_width=1000, max_height=240")
