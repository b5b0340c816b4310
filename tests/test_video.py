"""Videos of held-out episodes (amfea_ros.video): real Metaworld scenes rendered offscreen, where GL exists."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from amfea_ros.orchestration.policyfile import load_policies
from amfea_ros.video import VideoError, VideoSettings, choose_renderer, film

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "docs" / "results" / "generalization_laptop" / "reference_linear_relative_s1"


def renderer_or_skip():
    try:
        return choose_renderer()
    except VideoError as exc:
        pytest.skip(str(exc))


@pytest.mark.parametrize("fmt", ["gif", "mp4"])
def test_a_few_frames_of_a_committed_policy_are_filmed_with_their_caption(tmp_path, fmt):
    renderer_or_skip()
    imageio = pytest.importorskip("imageio.v2")
    if fmt == "mp4":
        pytest.importorskip("imageio_ffmpeg", reason="MP4 needs imageio-ffmpeg (pip install -e '.[video]')")
    settings = VideoSettings(width=96, height=64, every=1, format=fmt, fps=10)
    videos = film(load_policies(RUN), tmp_path, seed=1, tasks=["drawer-close-v3"], settings=settings, max_steps=6)
    assert len(videos) == 1 and videos[0]["steps"] == 6 and videos[0]["task"] == "drawer-close-v3"
    path = Path(videos[0]["path"])
    assert path.name.startswith("05_drawer-close-v3_ep0_") and path.name.endswith(f"_6steps.{fmt}")
    frames = [np.asarray(f)[..., :3] for f in imageio.get_reader(path)]
    assert len(frames) == 6 and frames[0].shape == (64, 96, 3)
    band, scene = frames[0][:14].astype(float), frames[0][20:].astype(float)
    assert band.mean() < 60 and band.max() > 150  # white caption text on the dark band
    assert scene.std() > 10  # a scene, not a blank frame
    assert not list(tmp_path.glob(".*"))  # no temporary file left


def test_the_command_films_and_refuses_an_unknown_task_in_one_line(tmp_path):
    renderer_or_skip()
    pytest.importorskip("imageio.v2")
    base = [sys.executable, "-m", "amfea_ros.evaluate", str(RUN), "--video", str(tmp_path), "--format", "gif",
            "--size", "64x48", "--max-steps", "3", "--json"]
    ok = subprocess.run(base + ["--task", "reach-v3"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert ok.returncode == 0, ok.stderr
    videos = json.loads(ok.stdout.strip().splitlines()[-1])
    assert [v["task"] for v in videos] == ["reach-v3"] and Path(videos[0]["path"]).exists()
    bad = subprocess.run(base + ["--task", "fly-v3"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert bad.returncode == 2
    assert bad.stderr.strip().startswith("error: no served policy for ['fly-v3']"), bad.stderr
    size = subprocess.run(base + ["--size", "64"], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert size.returncode == 2 and "'64' is not WIDTHxHEIGHT in pixels" in size.stderr, size.stderr


def test_a_finished_run_films_every_task_into_its_folder(tmp_path):
    """What --videos does at the end of a run: one held-out episode per task into <run>/videos."""
    renderer_or_skip()
    pytest.importorskip("imageio.v2")
    import shutil

    from amfea_ros.video import film_run

    run = tmp_path / "run"
    shutil.copytree(RUN / "best", run / "best")
    shutil.copy(RUN / "config.json", run / "config.json")
    for extra in (run / "best").glob("*.npz"):
        if not extra.name.startswith(("05_", "09_")):
            extra.unlink()  # two tasks are enough
    line = film_run(run, settings=VideoSettings(width=48, height=32, every=25, format="gif"))
    assert line.startswith(f"videos: 2 in {run / 'videos'}"), line
    names = sorted(p.name for p in (run / "videos").iterdir())
    assert [n[:2] for n in names] == ["05", "09"] and all(n.endswith("steps.gif") for n in names)
    assert film_run(tmp_path / "nothing").startswith("videos: none written")


def test_the_scene_camera_renders_the_picture_metaworld_renders(tmp_path):
    """The arm's camera (its own GL context, on its own thread) gives the frame Metaworld's own renderer gives for
    the same camera and state, upright as the videos show it."""
    import threading

    from amfea_ros.envs.camera import SceneCamera
    from amfea_ros.envs.held_out import held_out_env
    from amfea_ros.video import upright

    backend = renderer_or_skip()
    envs = held_out_env("MT10", "window-open-v3", 1, render={"render_mode": "rgb_array", "camera_name": "corner",
                                                            "width": 160, "height": 120})
    try:
        envs.reset()
        env = envs.envs[0].unwrapped
        theirs = upright(envs.envs[0].render()).astype(float)
        got, done = [], threading.Event()
        camera = SceneCamera(env.model, lambda rgb, stamp: (got.append(rgb), done.set()), backend=backend,
                             width=160, height=120, rate_hz=10)
        assert camera.offer(env.data)
        assert done.wait(60), camera.error
        camera.close()
    finally:
        envs.close()
    ours = got[0].astype(float)
    assert ours.shape == theirs.shape == (120, 160, 3) and ours.std() > 20
    same, flipped = np.abs(ours - theirs).mean(), np.abs(ours[::-1] - theirs).mean()
    assert same < 3 and flipped > 5 * same, (same, flipped)


def test_the_arms_camera_is_seen_by_an_outside_node_and_never_holds_up_the_control_loop(tmp_path):
    """arm_sim on window-open publishes its corner camera (rgb8, with camera_info) at the rate asked; an outside
    rclpy process driving the arm receives frames of the real scene, and the arm steps far faster than it renders
    (a frame due while one renders is skipped, never waited for)."""
    renderer_or_skip()
    from ros_helpers import Procs, read_json, require_ros, ros_env, wait_for

    require_ros()
    procs = Procs(ros_env(115, tmp_path), tmp_path / "logs")
    try:
        procs.start("probe", ["tests/ros_probe.py", "camera", "window_open_v3", "6", str(tmp_path), "120"])
        procs.node("arm", "arm_sim", task="window-open-v3", steps=500, camera_rate_hz=4.0, camera_width=160,
                   camera_height=120, end_on_success=False)
        wait_for(lambda: (tmp_path / "camera.json").exists(), 150, "six camera frames", procs)
    finally:
        procs.stop_all()
    got = read_json(tmp_path / "camera.json")
    assert got["frames"] >= 6, (got, procs.log("arm")[-2000:])
    assert got["images"][0] == {"width": 160, "height": 120, "encoding": "rgb8", "step": 480, "bytes": 160 * 120 * 3,
                                "frame_id": "corner"}
    info = got["info"]
    assert info["width"] == 160 and info["frame_id"] == "corner" and info["k"][2] == 80 and info["k"][5] == 60
    assert np.all(np.diff(got["stamps"]) > 0.2)  # at most 4 Hz
    frame = np.load(tmp_path / "frame.npy")
    assert frame.shape == (120, 160, 3) and frame.std() > 20  # a scene, not a blank buffer
    assert "arm camera 'corner' at 4 Hz, 160x120" in procs.log("arm")
    # the loop stepped on between frames: many observations (one per step) per frame
    assert got["observations"] >= 10 * got["frames"], got["observations"]
