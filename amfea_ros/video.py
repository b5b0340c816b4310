"""Videos of a run's deployed policies on held-out goals: the episodes Metaworld's own evaluation runs, filmed.

    python -m amfea_ros.evaluate runs/latest --video videos/                  # one episode per task, MP4
    python -m amfea_ros.evaluate runs/latest --video videos/ --episodes 3 --task push-v3 --format gif

Each task is filmed as env k of the run's vector env with the run's held-out seed (:func:`amfea_ros.envs.held_out.
held_out_env`): episode e of a video is episode e of the held-out evaluation, 500 steps ending at success, and
rendering does not change it. Every frame carries a caption (task, episode, step, success so far) and the file name
says how the episode ended: ``<k>_<task>_ep<e>_<success|fail>_<steps>steps.<mp4|gif>``.

Offscreen rendering needs a GL library: EGL (Debian: ``libegl1 libgl1-mesa-dri``), else OSMesa (``libosmesa6``);
``MUJOCO_GL`` chooses where it is set. MP4 needs ``imageio-ffmpeg`` (``pip install -e '.[video]'``), GIF only
``imageio`` and Pillow.
"""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

RENDERERS = {"egl": "libegl1 libgl1-mesa-dri", "osmesa": "libosmesa6"}
"""MuJoCo's offscreen backends in the order they are tried, with the Debian packages each needs."""
FORMATS = ("mp4", "gif")
VIDEOS_HELP = ("at the end, film one held-out episode of every task's deployed policy into <run>/videos "
               "(amfea_ros.video; needs a GL library and the video extra)")
"""The help of bringup's and the runner's --videos (what :func:`film_run` does)."""
_PROBE = "import mujoco, sys; ctx = __import__('mujoco.' + sys.argv[1], fromlist=['GLContext']).GLContext(8, 8); " \
         "ctx.make_current(); ctx.free()"


class VideoError(RuntimeError):
    """What is missing to render or to write a video, in one line naming what to install."""


def choose_renderer(env=os.environ) -> str:
    """The offscreen backend: ``MUJOCO_GL`` where set, else the first of :data:`RENDERERS` that creates a context (in
    a child process: a backend that fails can take its process down). Sets ``MUJOCO_GL``; raises VideoError."""
    if env.get("MUJOCO_GL"):
        return env["MUJOCO_GL"]
    for backend in RENDERERS:
        probe = subprocess.run([sys.executable, "-c", _PROBE, backend], env={**env, "MUJOCO_GL": backend},
                               capture_output=True, timeout=60)
        if probe.returncode == 0:
            env["MUJOCO_GL"] = backend
            return backend
    raise VideoError("no GL library for offscreen rendering: apt-get install "
                     + " (EGL) or apt-get install ".join(RENDERERS.values()) + " (OSMesa)")


@dataclass(frozen=True)
class VideoSettings:
    """How videos are made. ``every``: film every n-th step (the frame rate is of the video, not of the sim)."""

    fps: int = 30
    width: int = 320
    height: int = 240
    every: int = 2
    camera: str = "corner"
    format: str = "mp4"

    def __post_init__(self) -> None:
        if self.format not in FORMATS:
            raise ValueError(f"video format must be one of {FORMATS}, got {self.format!r}")
        if min(self.fps, self.width, self.height, self.every) < 1:
            raise ValueError(f"fps, width, height and every must be >= 1, got {self}")


def film_run(run_dir: str | os.PathLike, episodes: int = 1, settings: VideoSettings | None = None) -> str:
    """At the end of a run (``--videos``): one held-out episode per task into ``<run>/videos``, with the run's
    held-out seed. Returns one line saying what was written, or why nothing was (a run never fails for its videos)."""
    from .orchestration.policyfile import PolicyFileError, load_policies
    from .runlog import RunPaths

    out = RunPaths(run_dir).videos
    try:
        served = load_policies(run_dir)
        videos = film(served, out, seed=served.held_out_defaults()[0], episodes=episodes, settings=settings)
    except (VideoError, PolicyFileError, ValueError, OSError) as exc:
        return f"videos: none written ({exc})"
    solved = sum(v["success"] for v in videos)
    return f"videos: {len(videos)} in {out} ({solved} of their episodes succeeded)"


def writer(path: Path, settings: VideoSettings):
    """An imageio writer of ``path`` (MP4 through imageio-ffmpeg, GIF through Pillow); VideoError naming the package
    that is missing."""
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise VideoError("videos need imageio: pip install -e '.[video]'") from None
    if settings.format == "mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise VideoError("MP4 needs imageio-ffmpeg (pip install -e '.[video]'), or choose --format gif") from None
        return imageio.get_writer(path, fps=settings.fps, codec="libx264", macro_block_size=8, quality=7)
    return imageio.get_writer(path, mode="I", duration=1000 / settings.fps, loop=0)


def upright(frame: np.ndarray) -> np.ndarray:
    """Metaworld's offscreen frames come bottom row first (OpenGL's origin); the picture as a camera sees it."""
    return np.ascontiguousarray(frame[::-1])


def caption(frame: np.ndarray, text: str) -> np.ndarray:
    """The frame with ``text`` on a dark band along its top."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(frame)
    draw = ImageDraw.Draw(image)
    draw.rectangle([0, 0, image.width, 14], fill=(0, 0, 0))
    draw.text((3, 2), text, fill=(255, 255, 255))
    return np.asarray(image)


def film(served, out_dir: str | os.PathLike, *, seed: int, episodes: int = 1, tasks: list[str] | None = None,
         settings: VideoSettings | None = None, max_steps: int | None = None, progress=None) -> list[dict]:
    """Film ``episodes`` held-out episodes of each served policy (``tasks``: only these). Returns one entry per
    video: its path, task, episode, success and steps. ``max_steps`` cuts episodes short (a quick look)."""
    from .envs.held_out import held_out_env

    settings = settings or VideoSettings()
    chosen = [p for p in served.policies if tasks is None or p.task in tasks]
    if tasks is not None and len({p.task for p in chosen}) != len(set(tasks)):
        missing = sorted(set(tasks) - {p.task for p in chosen})
        raise ValueError(f"no served policy for {missing}; the run's tasks are {[p.task for p in served.policies]}")
    choose_renderer()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    all_jobs = served.held_out_jobs(seed, episodes)
    videos = []
    render = {"render_mode": "rgb_array", "camera_name": settings.camera, "width": settings.width,
              "height": settings.height}
    for p in chosen:
        job = all_jobs[served.policies.index(p)]
        policy = p.policy()
        envs = held_out_env(job.protocol, job.task, job.seed, render=render)
        try:
            obs, _ = envs.reset()
            for episode in range(episodes):
                videos.append(_episode(envs, obs, policy, p, episode, out, settings, max_steps))
                obs = videos[-1].pop("next_obs")
                if progress is not None:
                    progress(videos[-1])
        finally:
            envs.close()
    return videos


def _episode(envs, obs, policy, p, episode: int, out: Path, settings: VideoSettings, max_steps: int | None) -> dict:
    """One episode of the one-env vector env, filmed into a temporary file renamed by how it ended."""
    env = envs.envs[0]
    tmp = out / f".{p.index:02d}_{p.task}_ep{episode}.{settings.format}"
    success, steps = False, 0
    with writer(tmp, settings) as w:
        while True:
            if steps % settings.every == 0:
                w.append_data(caption(upright(env.render()), f"{p.task}  episode {episode}  step {steps}  "
                                                    f"success {'yes' if success else 'no'}"))
            obs, _, terminated, truncated, info = envs.step(np.asarray(policy(obs[0]))[None])
            steps += 1
            success = success or bool(np.asarray(info.get("success", [0]))[0])
            if terminated[0] or truncated[0] or (max_steps is not None and steps >= max_steps):
                break  # (the vector env has already reset a finished episode: no frame of the reset scene)
    path = out / f"{p.index:02d}_{p.task}_ep{episode}_{'success' if success else 'fail'}_{steps}steps.{settings.format}"
    tmp.replace(path)
    return {"path": str(path), "task": p.task, "episode": episode, "success": success, "steps": steps,
            "next_obs": obs}
