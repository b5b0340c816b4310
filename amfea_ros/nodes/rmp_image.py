"""The RMP tensor as a picture on the graph: ``amfea/rmp_image`` (sensor_msgs/Image, rgb8, latched), one heatmap
tile per layer with task labels, the colour scale of the run's figures (amfea_ros.figures.draw_rmp), for
``rqt_image_view``.

Drawing takes a few hundred milliseconds of CPU that the evaluators on the same cores would otherwise have, so it
happens only while something subscribes to the topic (the latest RMP is drawn as soon as a subscriber appears), on a
thread of its own, at most once per ``period_s`` (the latest RMP offered wins), and once more at the end, for a
subscriber that comes later (the topic is latched); without matplotlib nothing is published (one log line says so).
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
from sensor_msgs.msg import Image

from ..transport import names, qos


class RmpImage:
    def __init__(self, node, tasks: list[str], period_s: float) -> None:
        self.node = node
        self.tasks = list(tasks)
        self.period_s = period_s
        self.pub = node.create_publisher(Image, names.RMP_IMAGE, qos.LATCHED)
        self.latest: tuple[np.ndarray, int] | None = None
        self.pending: Future | None = None
        self.last = -float("inf")
        self.drawn = 0
        """Drawings started before the final one (none while nothing subscribes)."""
        try:
            from ..figures import rmp_image

            self.render = rmp_image
        except ImportError:
            self.render = None
            node.get_logger().info("matplotlib is not installed: no RMP image on amfea/rmp_image "
                                   "(pip install -e '.[analysis]')")
        self.pool = ThreadPoolExecutor(1, thread_name_prefix="rmp_image") if self.render and period_s > 0 else None

    def draw(self, rmp: np.ndarray, generation: int) -> np.ndarray:
        return self.render(rmp, self.tasks, f"RMP after generation {generation}")

    def offer(self, rmp: np.ndarray, generation: int) -> None:
        """The RMP of a generation; drawn when the period allows (an older undrawn one is dropped)."""
        if self.pool is not None:
            self.latest = (np.array(rmp, copy=True), generation)
            self.poll()

    def poll(self) -> None:
        """Publish a finished drawing; start the next one when due and something subscribes."""
        if self.pool is None:
            return
        if self.pending is not None and self.pending.done():
            self.publish(self.pending.result())
            self.pending = None
        if self.pending is None and self.latest is not None and time.monotonic() - self.last >= self.period_s \
                and self.pub.get_subscription_count() > 0:
            self.pending = self.pool.submit(self.draw, *self.latest)
            self.drawn += 1
            self.latest, self.last = None, time.monotonic()

    def final(self, rmp: np.ndarray, generation: int) -> None:
        """The last RMP, drawn now (at the end of a run, or by a served run)."""
        if self.render is None:
            return
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool, self.pending, self.latest = None, None, None
        self.publish(self.draw(rmp, generation))

    def publish(self, rgb: np.ndarray) -> None:
        msg = Image()
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.height, msg.width = int(rgb.shape[0]), int(rgb.shape[1])
        msg.encoding, msg.is_bigendian, msg.step = "rgb8", 0, int(rgb.shape[1] * 3)
        msg.data = rgb.tobytes()
        self.pub.publish(msg)

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = None
