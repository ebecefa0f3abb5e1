"""Which GL backend MuJoCo renders with (``MUJOCO_GL``), and why it failed, in one line.

The simulator renders offscreen: ``egl`` (headless, Mesa or a GPU driver; navflow's default),
``osmesa`` (software, headless) or ``glfw`` (needs a display). A failure names its cause: a value
of ``MUJOCO_GL`` that is no backend, a backend library that is not installed (with the install
command), a framebuffer too large for the GL driver (with the image size and the limit), or the
GL error itself when none of these applies. Nothing here imports mujoco: :mod:`drivers.sim.core`
checks ``MUJOCO_GL`` before its import.
"""

from __future__ import annotations

import ctypes.util
import os

#: the backends navflow renders with, and what provides each (Debian/Ubuntu packages); MuJoCo also
#: takes ``glx`` (its glfw context on an X display, as dm_control setups export it): a glfw alias here
GL_BACKENDS = ("egl", "osmesa", "glfw", "glx")
GL_HELP = {
    "egl": "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1",
    "osmesa": "apt-get install libosmesa6",
    "glfw": "apt-get install libglfw3 (and a display)",
    "glx": "apt-get install libglfw3 (and a display)",
}


def backend() -> str:
    """``MUJOCO_GL`` as MuJoCo reads it (lower case, stripped); ``egl`` when unset."""
    return os.environ.get("MUJOCO_GL", "egl").strip().lower()


def backend_problem(value: str | None) -> str | None:
    """Why ``value`` of ``MUJOCO_GL`` is no backend navflow can render with, or None.

    MuJoCo itself takes more (``''`` meaning glfw, ``disable``, ...), but an empty value tried glfw
    and printed GLFW warnings over several lines before failing without a display.
    """
    if value is None or value.strip().lower() in GL_BACKENDS:
        return None
    what = "MUJOCO_GL is set but empty" if not value.strip() else f"MUJOCO_GL={value} is not a GL backend"
    return (f"{what}: the valid values are egl, osmesa, glfw and glx, and navflow renders with egl (headless, no "
            f"display needed): export MUJOCO_GL=egl or unset it")


def platform_problem(name: str) -> str | None:
    """Why PyOpenGL cannot use backend ``name``: a ``PYOPENGL_PLATFORM`` naming another one (MuJoCo's
    egl and osmesa contexts refuse it), or None."""
    platform = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if name in ("egl", "osmesa") and platform and platform != name:
        return (f"PYOPENGL_PLATFORM={platform} does not match MUJOCO_GL={name}: PyOpenGL must load the same "
                f"backend as MuJoCo; unset PYOPENGL_PLATFORM (MuJoCo sets it) or set it to {name}")
    return None


def missing_library(name: str) -> str | None:
    """The library backend ``name`` needs that this system lacks (``'libOSMesa'``), or None when
    it is there (a failure then has another cause, and installing packages would not help)."""
    if name == "egl":
        if ctypes.util.find_library("EGL") is None:
            return "libEGL"
        if not any(ctypes.util.find_library(v) for v in ("EGL_mesa", "EGL_nvidia")):
            return "an EGL driver (libEGL_mesa or libEGL_nvidia)"
        return None
    if name == "osmesa":
        return "libOSMesa" if ctypes.util.find_library("OSMesa") is None else None
    if name in ("glfw", "glx"):
        try:
            import glfw  # noqa: F401  (the pip package carries its own libglfw, or finds the system's)
        except (ImportError, OSError):
            return "libglfw"
        return None
    return None


def _install(name: str, lib: str) -> str:
    other = "" if name == "egl" else f", or use MUJOCO_GL=egl (navflow's default: {GL_HELP['egl']})"
    return f"{lib} is not installed: {GL_HELP[name]}{other}"


def _text(e: BaseException) -> str:
    return f"{type(e).__name__}: {' '.join(str(e).split())}"  # MuJoCo's and PyOpenGL's texts span lines


def import_failure(e: BaseException) -> str:
    """The line for ``import mujoco`` failing with a valid ``MUJOCO_GL`` (it loads the backend)."""
    name = backend()
    lib = missing_library(name)
    head = f"MuJoCo could not load its GL backend (MUJOCO_GL={name}): {_text(e)}"
    return f"{head}; {_install(name, lib)}" if lib else head


def display_problem(name: str) -> str | None:
    """Why ``glfw`` cannot open a window here (no display), or None; checked before GLFW tries,
    whose failure is a GLFWError warning over several lines per attempt."""
    if name in ("glfw", "glx") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return (f"MUJOCO_GL={name} needs a display and neither DISPLAY nor WAYLAND_DISPLAY is set: navflow renders "
                "headless with MUJOCO_GL=egl")
    return None


def renderer_failure(e: BaseException, width: int, height: int, framebuffer: tuple[int, int], samples: int,
                     max_px: int | None, limit: int) -> str:
    """The line for ``mujoco.Renderer(model, height, width)`` failing.

    Parameters
    ----------
    e : what the renderer raised.
    width, height : the image asked for (px).
    framebuffer : the model's offscreen framebuffer ``(offwidth, offheight)`` (px).
    samples : its multisamples per pixel (``offsamples``, the sim's ``msaa_samples``).
    max_px : the GL driver's largest renderbuffer side (px), or None if it could not be asked.
    limit : the robot profile's largest image side (``schemas.robot.MAX_IMAGE_PX``).
    """
    name = backend()
    fw, fh = framebuffer
    text = _text(e)
    low = text.lower()
    head = f"MuJoCo could not open an offscreen GL context (MUJOCO_GL={name}): {text}"
    if "framebuffer is not complete" in low:  # GL_FRAMEBUFFER_INCOMPLETE_*: what was asked of it, not the install
        if "0x8d56" in low and samples:  # ..._MULTISAMPLE
            return (f"MuJoCo could not create its offscreen framebuffer with {samples} samples per pixel "
                    f"(MUJOCO_GL={name}: {text}): the GL driver takes fewer; lower the sim's msaa_samples (0 = off)")
        if max_px is None or max(fw, fh) > max_px:
            cap = f" (at most {max_px} px a side here)" if max_px else ""
            return (f"MuJoCo could not create its offscreen framebuffer of {fw} x {fh} px (MUJOCO_GL={name}: "
                    f"{text}): the image is larger than the GL driver allows{cap}; the robot profile's camera.width "
                    f"and camera.height may be at most {limit} px")
        return head
    if isinstance(e, ValueError) and "framebuffer" in low:  # mujoco.Renderer's own size check
        return (f"an image of {width} x {height} px is larger than the model's offscreen framebuffer of {fw} x {fh} "
                f"px: give the Simulator max_width={width}, max_height={height}")
    lib = missing_library(name)
    return f"{head}; {_install(name, lib)}" if lib else head
