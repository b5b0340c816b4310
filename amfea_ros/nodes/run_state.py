"""What the evolver publishes of its run: the RMP tensor (and its picture), the task order, each generation's
statistics and every task's best policy, all latched."""

from __future__ import annotations

from std_msgs.msg import Float32MultiArray, String

from ..orchestration import auth
from ..transport import messages, names, qos
from .rmp_image import RmpImage

msg_types, _ = messages.import_messages()


class RunStatePublisher:
    """The run's state topics of one evolver node; a best policy is published again only when it changed."""

    def __init__(self, node, engine, run_id: str, key: bytes, activation: str, rmp_image_period_s: float) -> None:
        self.node, self.engine, self.run_id, self.key, self.activation = node, engine, run_id, key, activation
        tasks = engine.task_names
        self.rmp = node.create_publisher(Float32MultiArray, names.RMP, qos.LATCHED)
        self.rmp_image = RmpImage(node, tasks, rmp_image_period_s)
        self.tasks = node.create_publisher(String, names.TASKS, qos.LATCHED)
        # every logged generation kept for a late subscriber (the recorder matching after the first ones: a whole bag)
        self.stats = node.create_publisher(msg_types.GenerationStats, names.GENERATION_STATS, qos.LATCHED_MANY)
        # One latched writer per task on the shared topic (each keeps its task's latest best for late subscribers),
        # and one latched topic per task, which a plain `ros2 topic echo` reads without QoS flags.
        self.best = [node.create_publisher(msg_types.BestPolicy, names.BEST_POLICY, qos.LATCHED) for _ in tasks]
        self.best_task = [node.create_publisher(msg_types.BestPolicy, names.best_policy(t, k, tasks.count(t) > 1),
                                                qos.LATCHED) for k, t in enumerate(tasks)]
        self.best_published: list[tuple[int, float] | None] = [None] * len(tasks)
        self.tasks.publish(String(data=",".join(tasks)))

    def publish(self, record: dict | None) -> None:
        """The RMP, the record's statistics (None: none, as on resuming) and the best policies that changed."""
        engine = self.engine
        self.rmp.publish(messages.rmp_array(engine.rmp))
        self.rmp_image.offer(engine.rmp, engine.generation)
        if record is not None:
            self.stats.publish(messages.generation_stats(msg_types, record, self.node.get_clock().now().to_msg(),
                                                         self.run_id))
        for task in range(engine.num_tasks):
            best = engine.best(task)
            key = (best["individual_id"], best["fitness"])
            if self.best_published[task] != key:
                self.best_published[task] = key
                msg = auth.sign(messages.best_policy(msg_types, self.run_id, engine, task, self.activation, best),
                                self.key)
                self.best[task].publish(msg)
                self.best_task[task].publish(msg)

    def final(self) -> None:
        """The RMP's last picture, and what was drawn said in the log."""
        self.rmp_image.final(self.engine.rmp, self.engine.generation)
        if self.rmp_image.render is not None:  # without matplotlib nothing is drawn (said at start)
            self.node.get_logger().info(f"{names.RMP_IMAGE}: {self.rmp_image.drawn} drawn during the run (only "
                                        "while something subscribed), and the final one")

    def close(self) -> None:
        self.rmp_image.close()
