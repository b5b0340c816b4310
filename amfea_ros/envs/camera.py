"""A camera of a MuJoCo scene rendered offscreen on a thread of its own, so that the control loop never waits for it.

:class:`SceneCamera` renders one of the scene's fixed cameras (Metaworld's ``corner`` by default) at most ``rate_hz``
times a second: :meth:`SceneCamera.offer` copies the simulation state (:data:`STATE`, microseconds) when a frame is
due and the render thread is free, and the thread renders the copy and hands the RGB frame to ``deliver``. A frame
due while the previous one is still rendering is skipped, never waited for. Rendering releases the GIL, and the
thread runs at a lower CPU priority than the rest of the process (:data:`RENDER_NICE`).

The GL backend is chosen as for videos (:func:`amfea_ros.video.choose_renderer`: ``MUJOCO_GL`` where it names egl
or osmesa, else EGL, then OSMesa, probed in a child process); the context is made here, on the render thread,
whatever ``MUJOCO_GL`` said when ``mujoco`` was imported.
"""

from __future__ import annotations

import importlib
import math
import os
import threading
import time
from collections.abc import Callable

import mujoco
import numpy as np

STATE = ("qpos", "qvel", "act", "mocap_pos", "mocap_quat")
"""What a frame is rendered from: the simulation state, copied (numpy, microseconds), its poses recomputed on the
render thread."""


RENDER_NICE = 10
"""The render thread's nice value: MuJoCo renders with the GIL released, so the thread competes for CPU only, and
loses where both want the same core."""


def gl_context_class(backend: str):
    """MuJoCo's offscreen GL context class of ``backend`` (``egl`` or ``osmesa``)."""
    if backend not in ("egl", "osmesa"):
        raise ValueError(f"offscreen rendering needs MUJOCO_GL egl or osmesa, got {backend!r}")
    return importlib.import_module(f"mujoco.{backend}").GLContext


def intrinsics(model, camera: int, width: int, height: int) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` in pixels of a MuJoCo camera (its vertical field of view, square pixels)."""
    fovy = math.radians(float(model.cam_fovy[camera]))
    f = 0.5 * height / math.tan(0.5 * fovy)
    return f, f, 0.5 * width, 0.5 * height


class SceneCamera:
    """See the module docstring. ``deliver(rgb, stamp)`` is called on the render thread with an (H, W, 3) uint8
    frame, upright, and the wall-clock time of the state it shows."""

    def __init__(self, model, deliver: Callable[[np.ndarray, float], None], *, backend: str, camera: str = "corner",
                 width: int = 320, height: int = 240, rate_hz: float = 5.0) -> None:
        self.camera = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if self.camera < 0:
            raise ValueError(f"the scene has no camera {camera!r}")
        if rate_hz <= 0 or width < 1 or height < 1:
            raise ValueError(f"a camera needs rate_hz > 0 and a size, got {rate_hz}, {width}x{height}")
        self.model, self.deliver, self.backend = model, deliver, backend
        self.width, self.height, self.period = width, height, 1.0 / rate_hz
        self.frames = 0
        self.error: str | None = None
        self._data = mujoco.MjData(model)
        self._stamp = 0.0
        self._due = 0.0
        self._free = threading.Event()
        self._free.set()
        self._wake = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="scene-camera", daemon=True)
        self._thread.start()

    def offer(self, data) -> bool:
        """The simulation's state after a step: copied for a frame when one is due and the thread is free."""
        now = time.monotonic()
        if now < self._due or not self._free.is_set() or self._closed or self.error:
            return False
        self._free.clear()
        for name in STATE:
            getattr(self._data, name)[:] = getattr(data, name)
        self._data.time = data.time
        self._stamp = time.time()
        self._due = now + self.period
        self._wake.set()
        return True

    def _run(self) -> None:
        try:  # below the control loop when they compete for a core (Linux: a thread's own nice value)
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), RENDER_NICE)
        except (AttributeError, OSError):
            pass
        try:
            context = gl_context_class(self.backend)(self.width, self.height)
            context.make_current()
            scene = mujoco.MjvScene(self.model, maxgeom=10_000)
            option, cam = mujoco.MjvOption(), mujoco.MjvCamera()
            cam.type, cam.fixedcamid = mujoco.mjtCamera.mjCAMERA_FIXED, self.camera
            render = mujoco.MjrContext(self.model, mujoco.mjtFontScale.mjFONTSCALE_150)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, render)
            rect = mujoco.MjrRect(0, 0, self.width, self.height)
            rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        except Exception as exc:  # no GL here: the arm goes on without its camera
            self.error = f"{type(exc).__name__}: {exc}"
            return
        try:
            while True:
                self._wake.wait()
                self._wake.clear()
                if self._closed:
                    return
                mujoco.mj_forward(self.model, self._data)  # the copied state's poses (on this thread)
                mujoco.mjv_updateScene(self.model, self._data, option, None, cam, mujoco.mjtCatBit.mjCAT_ALL, scene)
                mujoco.mjr_render(rect, scene, render)
                mujoco.mjr_readPixels(rgb, None, rect, render)
                self.frames += 1
                # mjr_readPixels' rows run bottom-up, and the scenes' cameras are mounted upside down: together, the
                # buffer as read is the picture upright (as Metaworld's videos show it)
                self.deliver(rgb.copy(), self._stamp)
                self._free.set()
        except Exception as exc:  # a frame that cannot be rendered or delivered: the camera stops, the arm runs on
            self.error = f"{type(exc).__name__}: {exc}"
        finally:
            render.free()
            context.free()

    def close(self) -> None:
        self._closed = True
        self._wake.set()
        self._thread.join(timeout=5)
