"""The OpenGL platform MuJoCo renders with where there is no display: EGL, else OSMesa.

gymnasium's MuJoCo renderer reads MUJOCO_GL when it draws its first frame, and PyOpenGL reads
PYOPENGL_PLATFORM when that renderer first imports it. With MUJOCO_GL unset and no display,
gymnasium tries GLFW, which needs a display, and fails with "an OpenGL platform library has
not been loaded". ``choose_platform`` runs before the first MuJoCo env that renders is made:
where MUJOCO_GL is unset and there is no display it starts a real, tiny context on EGL, then
on OSMesa (through their C libraries with ctypes, so PyOpenGL is not yet bound to either),
and sets both variables to the first that starts. A MUJOCO_GL the user set is kept; if it
names EGL or OSMesa and that cannot start here, it is refused all the same.
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Callable, MutableMapping
from dataclasses import dataclass
from functools import lru_cache


class NoRenderer(RuntimeError):
    """No OpenGL platform can start here; the message names those tried and their packages."""


@dataclass(frozen=True)
class Platform:
    name: str  # MUJOCO_GL's and PYOPENGL_PLATFORM's value
    label: str
    library: str  # loaded as PyOpenGL loads it: lib{library}.so, then .so.9 down to .so.0
    packages: str  # Debian's
    start: Callable[[ctypes.CDLL], str | None]  # starts and ends a context; None, or why not


def _egl_context(egl: ctypes.CDLL) -> str | None:
    """A pbuffer-capable OpenGL context on an EGL device display, as mujoco.egl makes its own."""
    get_proc = egl.eglGetProcAddress
    get_proc.restype, get_proc.argtypes = ctypes.c_void_p, [ctypes.c_char_p]
    query_address, display_address = get_proc(b"eglQueryDevicesEXT"), get_proc(b"eglGetPlatformDisplayEXT")
    if not (query_address and display_address):
        return "no EGL device extension (EGL_EXT_device_enumeration, EGL_EXT_platform_device)"
    query_devices = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.POINTER(ctypes.c_void_p),
                                     ctypes.POINTER(ctypes.c_int))(query_address)
    platform_display = ctypes.CFUNCTYPE(ctypes.c_void_p, ctypes.c_uint, ctypes.c_void_p,
                                        ctypes.c_void_p)(display_address)
    egl.eglInitialize.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    egl.eglChooseConfig.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_void_p),
                                    ctypes.c_int, ctypes.POINTER(ctypes.c_int)]
    egl.eglCreateContext.restype = ctypes.c_void_p
    egl.eglCreateContext.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    egl.eglTerminate.argtypes = [ctypes.c_void_p]
    egl.eglDestroyContext.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    # 8-bit RGBA, 24-bit depth, 8-bit stencil, pbuffer surfaces, desktop OpenGL: mujoco.egl's.
    attributes = (ctypes.c_int * 19)(0x3024, 8, 0x3023, 8, 0x3022, 8, 0x3021, 8, 0x3025, 24, 0x3026, 8,
                                     0x3033, 0x0001, 0x3040, 0x0008, 0x303F, 0x308E, 0x3038)
    devices, count = (ctypes.c_void_p * 16)(), ctypes.c_int()
    if not query_devices(16, devices, ctypes.byref(count)) or count.value == 0:
        return "no EGL device"
    for device in devices[:count.value]:
        display = platform_display(0x313F, device, None)  # EGL_PLATFORM_DEVICE_EXT
        if not display or not egl.eglInitialize(display, None, None):
            continue
        try:
            config, configs = ctypes.c_void_p(), ctypes.c_int()
            if not (egl.eglChooseConfig(display, attributes, ctypes.byref(config), 1, ctypes.byref(configs))
                    and configs.value and egl.eglBindAPI(0x30A2)):  # EGL_OPENGL_API
                continue
            context = egl.eglCreateContext(display, config, None, None)
            if context:
                egl.eglDestroyContext(display, context)
                return None
        finally:
            egl.eglTerminate(display)
    return f"none of its {count.value} EGL devices gave an OpenGL context"


def _osmesa_context(osmesa: ctypes.CDLL) -> str | None:
    """An RGBA context with 24-bit depth and 8-bit stencil, as mujoco.osmesa makes its own."""
    osmesa.OSMesaCreateContextExt.restype = ctypes.c_void_p
    osmesa.OSMesaCreateContextExt.argtypes = [ctypes.c_uint, ctypes.c_int, ctypes.c_int, ctypes.c_int, ctypes.c_void_p]
    osmesa.OSMesaDestroyContext.argtypes = [ctypes.c_void_p]
    context = osmesa.OSMesaCreateContextExt(0x1908, 24, 8, 0, None)  # OSMESA_RGBA
    if not context:
        return "OSMesaCreateContextExt gave no context"
    osmesa.OSMesaDestroyContext(context)
    return None


PLATFORMS = (
    Platform("egl", "EGL", "EGL", "libegl1, libegl-mesa0 and libgl1-mesa-dri", _egl_context),
    Platform("osmesa", "OSMesa", "OSMesa", "libosmesa6", _osmesa_context),
)
_BY_NAME = {p.name: p for p in PLATFORMS}


def _load(library: str) -> ctypes.CDLL:
    """The library as PyOpenGL will load it for mujoco. Raises OSError with the first reason."""
    names = [f"lib{library}.so", *(f"lib{library}.so.{n}" for n in range(9, -1, -1))]
    errors = []
    for name in names:
        try:
            return ctypes.CDLL(name)
        except OSError as exc:
            errors.append(exc)
    raise OSError(f"no lib{library}.so loads ({errors[0]})")


@lru_cache(maxsize=None)
def why_not(name: str) -> str | None:
    """None where the platform starts a context here, else why it does not (once a process)."""
    platform = _BY_NAME[name]
    try:
        return platform.start(_load(platform.library))
    except (OSError, AttributeError) as exc:  # missing, or a library without the functions
        return str(exc)


def has_display(environ: MutableMapping[str, str] = os.environ) -> bool:
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def choose_platform(environ: MutableMapping[str, str] = os.environ) -> str:
    """The platform MuJoCo will render with, by label ('EGL', 'OSMesa', or MUJOCO_GL's value
    as given); sets MUJOCO_GL and PYOPENGL_PLATFORM where it chose. A PYOPENGL_PLATFORM of
    egl or osmesa the user set alone narrows the choice to it (mujoco refuses the other).
    Raises NoRenderer."""
    variable = next((v for v in ("MUJOCO_GL", "PYOPENGL_PLATFORM") if environ.get(v, "").strip()), None)
    wanted = environ[variable].strip().lower() if variable else ""
    if wanted:
        if wanted not in _BY_NAME:
            return wanted  # glfw, glx: the user's own, with a display to show it on
        tried = [_BY_NAME[wanted]]
    elif has_display(environ):
        return "a display (GLFW)"
    else:
        tried = list(PLATFORMS)
    reasons = []
    for platform in tried:
        reason = why_not(platform.name)
        if reason is None:
            environ["MUJOCO_GL"] = platform.name
            if not environ.get("PYOPENGL_PLATFORM", "").strip():
                environ["PYOPENGL_PLATFORM"] = platform.name
            return platform.label
        reasons.append(f"{platform.label}: {reason}")
    where = f"{variable}={wanted} asks for {tried[0].label}" if wanted else "there is no display"
    packages = " or ".join(f"{p.packages} ({p.label})" for p in tried)
    raise NoRenderer(f"MuJoCo cannot render here: {where}, and no OpenGL renderer would start "
                     f"({'; '.join(reasons)}). Install Debian's {packages}"
                     + ("" if wanted else ", or set MUJOCO_GL"))
