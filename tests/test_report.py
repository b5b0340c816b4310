"""The run report page (amfea_ros.report): one self-contained HTML file of a real run, rendered in headless
Chromium where it is installed, every image and video of it loaded."""

import re
import shutil
import subprocess

import numpy as np
import pytest

from amfea_ros.report import build, main

TASKS = "reach-v3,window-close-v3"


@pytest.fixture(scope="module")
def run_with_videos(tmp_path_factory):
    from amfea_ros.runner import run
    from amfea_ros.settings import Settings

    out = tmp_path_factory.mktemp("report") / "run"
    run(Settings.from_flat(dict(tasks=TASKS, pop_per_task=4, generations=2, steps=30, workers=0, output_dir=str(out),
                                held_out_episodes=1, held_out_every=1)))
    videos = False
    try:
        from amfea_ros.evaluate import main as evaluate
        from amfea_ros.video import VideoError, choose_renderer

        choose_renderer()
        pytest.importorskip("imageio_ffmpeg")
        for task, fmt in (("reach-v3", "mp4"), ("window-close-v3", "gif")):
            assert evaluate([str(out), "--video", str(out / "videos"), "--task", task, "--format", fmt,
                             "--max-steps", "8", "--every", "2", "--size", "160x120"]) == 0
        videos = True
    except (VideoError, pytest.skip.Exception):
        pass
    return out, videos


def test_the_page_holds_the_run_and_nothing_outside_it(run_with_videos, tmp_path):
    run, videos = run_with_videos
    assert main([str(run), "-o", str(tmp_path / "page.html")]) == 0
    page = (tmp_path / "page.html").read_text()
    assert not re.search(r"""(src|href)=["'](?!data:)""", page)  # every figure and video is inside the file
    assert page.count('<img class="figure" src="data:image/png;base64,') == 4
    for task in TASKS.split(","):
        assert f"<td>{task}</td>" in page
    assert "held-out success" in page and "<td>pop_per_task</td>" in page
    assert page.count("<video ") + page.count('src="data:image/gif') == (2 if videos else 0)
    assert main([str(tmp_path / "nowhere")]) == 2  # not a run folder: an error, no page


def test_the_page_renders_in_chromium_with_every_image_and_video_loaded(run_with_videos, tmp_path):
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("headless Chromium not installed (Debian: apt-get install chromium)")
    run, videos = run_with_videos
    page = build(run)
    probe = tmp_path / "probe.html"
    # the page itself has no script; this copy counts, once everything has loaded, what failed to
    probe.write_text(page.replace("</body>", """<script>
window.addEventListener("load", () => setTimeout(() => {
  const imgs = [...document.images], vids = [...document.querySelectorAll("video")];
  document.title = "images " + imgs.length + " broken " + imgs.filter(i => !i.complete || i.naturalWidth == 0).length
    + " videos " + vids.length + " broken " + vids.filter(v => v.error || v.readyState < 1).length;
}, 2000));
</script></body>"""))
    flags = [chromium, "--headless=new", "--no-sandbox", "--disable-gpu", "--virtual-time-budget=20000"]
    dom = subprocess.run([*flags, "--dump-dom", probe.as_uri()], capture_output=True, text=True, timeout=120).stdout
    found = re.search(r"<title>images (\d+) broken (\d+) videos (\d+) broken (\d+)</title>", dom)
    assert found, dom[:500]
    images, broken, video_count, broken_videos = map(int, found.groups())
    assert images == 4 + (1 if videos else 0) and broken == 0
    assert video_count == (1 if videos else 0) and broken_videos == 0
    shot = tmp_path / "page.png"
    (tmp_path / "page.html").write_text(page)
    subprocess.run([*flags, f"--screenshot={shot}", "--window-size=1200,1600", (tmp_path / "page.html").as_uri()],
                   capture_output=True, timeout=120)
    from PIL import Image

    pixels = Image.open(shot).convert("L")
    assert pixels.size == (1200, 1600) and len(np.unique(np.asarray(pixels))) > 50  # text and figures, not blank


def test_a_committed_result_folder_opens_as_a_page_without_its_run_log(tmp_path):
    """docs/results/<experiment>/<run>/ keeps config, summary and policies, not the run log: the page still shows its
    held-out success per task and settings, and says which figures it cannot draw; a folder of neither is refused."""
    import json
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "docs" / "results" / "levers_demo" / "default_s0"
    summary = json.loads((folder / "summary.json").read_text())
    assert not (folder / "run_log.jsonl").exists()
    page = build(folder)
    for task, success in zip(summary["tasks"], summary["held_out_success_per_task"], strict=True):
        assert re.search(rf"<td>{re.escape(task)}</td><td class=num>{100 * success:.0f} %</td>", page), task
    assert page.count("this folder keeps no run_log.jsonl") == 4  # the success curves, two RMP figures, bubbles
    config = json.loads((folder / "config.json").read_text())
    assert f"<td>pop_per_task</td><td>{config['algorithm']['pop_per_task']}</td>" in page
    assert "<img" not in page
    assert main([str(tmp_path), "-o", str(tmp_path / "page.html")]) == 2 and not (tmp_path / "page.html").exists()
