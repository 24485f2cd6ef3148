"""The OpenGL backend that ``MUJOCO_GL`` asks for, checked before anything imports MuJoCo.

``torchrl.envs`` imports ``mujoco`` (TorchRL's own MuJoCo envs), and ``mujoco`` with
``MUJOCO_GL=osmesa`` or ``egl`` imports PyOpenGL on that platform at once. If the platform's
library is missing, PyOpenGL fails deep inside that import (``AttributeError: 'NoneType' object
has no attribute 'glGetError'``), before any of this project's messages can show.
:func:`check_gl_backend` runs first (``envs/__init__.py`` calls it before importing TorchRL)
and names the variable and the fix instead. It only loads libraries, never imports PyOpenGL.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
from collections.abc import Callable, Mapping

__all__ = ["GL_LIBRARIES", "check_gl_backend", "find_gl_library"]

#: The library PyOpenGL loads for each platform that MuJoCo imports it on.
GL_LIBRARIES = {"osmesa": "OSMesa", "egl": "EGL"}


def find_gl_library(name: str) -> str | None:
    """Where ``lib{name}`` is, as PyOpenGL would find it, or ``None``.

    ``ctypes.util.find_library`` first (ldconfig's cache), then the file names that PyOpenGL
    itself tries with ``dlopen`` (which honours ``LD_LIBRARY_PATH``): ``lib{name}.so`` and
    ``lib{name}.so.9`` down to ``.so.0``.
    """
    found = ctypes.util.find_library(name)
    if found:
        return found
    for file in [f"lib{name}.so"] + [f"lib{name}.so.{i}" for i in range(9, -1, -1)]:
        try:
            ctypes.CDLL(file)
        except OSError:
            continue
        return file
    return None


def check_gl_backend(
    environ: Mapping[str, str] | None = None,
    find: Callable[[str], str | None] | None = None,
) -> None:
    """Fail early, with the fix, where ``MUJOCO_GL`` names a GL library this machine lacks.

    MuJoCo imports PyOpenGL for ``MUJOCO_GL=osmesa`` or ``egl`` when ``PYOPENGL_PLATFORM`` is
    unset or names the same platform (it sets it then); nothing is checked otherwise, as
    ``import mujoco`` then loads no GL library.

    Args:
        environ: The environment to read (default ``os.environ``).
        find: Library lookup by name (``"OSMesa"``, ``"EGL"``) giving ``None`` when it is
            missing; default :func:`find_gl_library`.

    Raises:
        ImportError: ``MUJOCO_GL`` asks for a platform whose library is missing; the message
            names the variables, their values and what to do.

    Examples:
        >>> check_gl_backend({"MUJOCO_GL": "egl"}, find=lambda name: "libEGL.so.1")
        >>> check_gl_backend({"MUJOCO_GL": "osmesa"}, find=lambda name: None)
        Traceback (most recent call last):
        ...
        ImportError: MUJOCO_GL='osmesa' asks MuJoCo for OSMesa rendering, but libOSMesa is not installed ...
    """
    env = os.environ if environ is None else environ
    backend = env.get("MUJOCO_GL", "").strip().lower()
    platform = env.get("PYOPENGL_PLATFORM", "").strip().lower()
    if backend not in GL_LIBRARIES or platform not in ("", backend):
        return
    lib = GL_LIBRARIES[backend]
    if (find or find_gl_library)(lib) is not None:
        return
    both = f" and PYOPENGL_PLATFORM={env['PYOPENGL_PLATFORM']!r}" if platform else ""
    fixes = {
        "osmesa": "install it (Debian/Ubuntu: apt-get install libosmesa6), or set MUJOCO_GL=egl "
        "where an EGL driver is present (a GPU, or Mesa's libegl1)",
        "egl": "install an EGL driver (a GPU driver, or Mesa: apt-get install libegl1), or set "
        "MUJOCO_GL=osmesa with libOSMesa installed",
    }
    raise ImportError(
        f"MUJOCO_GL={env['MUJOCO_GL']!r}{both} asks MuJoCo for {lib} rendering, but lib{lib} is "
        f"not installed here, so importing TorchRL's envs (which import mujoco, and PyOpenGL "
        f"with it) would fail inside PyOpenGL. Unset MUJOCO_GL (and PYOPENGL_PLATFORM) if you "
        f"do not render the cliff world; else {fixes[backend]}."
    )
