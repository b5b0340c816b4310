"""A recorder node: the run's public topics into a ROS 2 bag in MCAP, inside the run folder.

    python -m amfea_ros.nodes.recorder --ros-args -p output_dir:=runs/latest

Records what a person looks at afterwards (:data:`TOPICS`: generation stats, the RMP, the task list, every task's
best policy, the arm's episodes, /diagnostics) and leaves out the genotype and fitness traffic, so the bag stays
small. Subscriptions are raw (the CDR bytes as they arrived, stored unchanged), with each topic's own QoS, so latched
samples published before the recorder matched are recorded too.

The bag is ``<run>/bag/``: one MCAP file per start of the run (``start_1.mcap``, ``start_2.mcap`` for a resumed run:
one bag, two files) and ``metadata.yaml``, rebuilt from every file of the folder when the recorder stops, so that
``ros2 bag info``, ``ros2 bag play`` and other readers (rosbags, Foxglove) take the folder as one bag. Each file
carries the message definitions of its topics (``ros2msg`` schemas, made from the installed ``.msg`` files).
"""

from __future__ import annotations

import os
import re
import sys
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Float32MultiArray, String

from ..core.state import atomic_write
from ..runlog import RunPaths
from ..transport import names, qos
from ..transport.messages import import_messages
from .common import SuiteNode, declare_settings, run_node

msg_types, _ = import_messages()

TOPICS = (
    (names.GENERATION_STATS, msg_types.GenerationStats, qos.LATCHED_MANY),
    (names.RMP, Float32MultiArray, qos.LATCHED),
    (names.TASKS, String, qos.LATCHED),
    (names.BEST_POLICY, msg_types.BestPolicy, qos.LATCHED_MANY),
    (f"{names.ARM}/episodes", msg_types.EpisodeResult, qos.LATCHED_MANY),
    ("/diagnostics", DiagnosticArray, qos.STATUS),
)
"""What a run's bag holds: (topic, type, QoS of its subscription)."""

PRIMITIVES = frozenset({"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
                        "uint32", "int64", "uint64", "string", "wstring"})


def type_name(msg_type) -> str:
    """``pkg/msg/Type`` of a generated message class."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def msg_file(package: str, name: str) -> Path:
    """The installed ``.msg`` file of ``package/msg/name`` (the wheels' and the interface build's share/)."""
    for prefix in (Path(sys.prefix), *(Path(p) for p in os.environ.get("AMENT_PREFIX_PATH", "").split(":") if p)):
        path = prefix / "share" / package / "msg" / f"{name}.msg"
        if path.exists():
            return path
    raise FileNotFoundError(f"no {package}/msg/{name}.msg installed (needed for the bag's message definitions)")


def message_definition(full_name: str) -> str:
    """The ``ros2msg`` text of a type with every type it uses, as rosbag2 stores it in MCAP: its own definition,
    then each dependency after a line of ``=`` and ``MSG: pkg/Type``."""
    package, _, name = full_name.split("/")
    seen, order, stack = set(), [], [(package, name)]
    while stack:
        pkg, msg = stack.pop()
        if (pkg, msg) in seen:
            continue
        seen.add((pkg, msg))
        text = msg_file(pkg, msg).read_text()
        order.append((pkg, msg, text))
        for line in text.splitlines():
            tokens = line.split("#", 1)[0].split()
            if len(tokens) < 2 or "=" in tokens[1]:  # blank, or a constant (of a primitive type)
                continue
            base = re.sub(r"(<=\d+)?(\[[^\]]*\])?$", "", tokens[0])  # bounded strings, arrays
            if base in PRIMITIVES:
                continue
            parts = base.split("/")
            stack.append((parts[0], parts[-1]) if len(parts) > 1 else (pkg, base))
    parts = [order[0][2].rstrip("\n")]
    for pkg, msg, text in order[1:]:
        parts.append("=" * 80 + f"\nMSG: {pkg}/{msg}\n" + text.rstrip("\n"))
    return "\n".join(parts) + "\n"


def write_metadata(bag: Path) -> dict:
    """``metadata.yaml`` of the bag folder from every MCAP file in it (a file cut short by a crash counts the
    messages that can be read); returns the counts per topic."""
    from mcap.reader import make_reader

    topics: dict[str, dict] = {}
    files = []
    for path in sorted(bag.glob("*.mcap")):
        first, last, count = None, None, 0
        with path.open("rb") as f:
            try:
                for _schema, channel, message in make_reader(f).iter_messages():
                    entry = topics.setdefault(channel.topic, {"type": channel.metadata.get("type", ""), "count": 0})
                    entry["count"] += 1
                    count += 1
                    first = message.log_time if first is None else min(first, message.log_time)
                    last = message.log_time if last is None else max(last, message.log_time)
            except Exception:  # a file whose end was not written: what came before it is kept
                pass
        files.append((path.name, first or 0, (last or 0) - (first or 0), count))
    start = min((f[1] for f in files if f[3]), default=0)
    end = max((f[1] + f[2] for f in files if f[3]), default=0)
    lines = ["rosbag2_bagfile_information:", "  version: 8", "  storage_identifier: mcap",
             f"  duration:\n    nanoseconds: {max(0, end - start)}",
             f"  starting_time:\n    nanoseconds_since_epoch: {start}",
             f"  message_count: {sum(f[3] for f in files)}", "  topics_with_message_count:"]
    for topic, entry in sorted(topics.items()):
        lines += ["    - topic_metadata:", f"        name: {topic}", f"        type: {entry['type']}",
                  "        serialization_format: cdr", '        offered_qos_profiles: ""',
                  '        type_description_hash: ""', f"      message_count: {entry['count']}"]
    lines += ['  compression_format: ""', '  compression_mode: ""', "  relative_file_paths:"]
    lines += [f"    - {name}" for name, *_ in files]
    lines += ["  files:"]
    for name, first, duration, count in files:
        lines += [f"    - path: {name}", f"      starting_time:\n        nanoseconds_since_epoch: {first}",
                  f"      duration:\n        nanoseconds: {duration}", f"      message_count: {count}"]
    lines += ["  custom_data: ~", "  ros_distro: jazzy"]
    text = ("\n".join(lines) + "\n").encode()
    atomic_write(bag / "metadata.yaml", lambda f: f.write(text))  # a kill mid-write leaves the previous one whole
    return {topic: entry["count"] for topic, entry in topics.items()}


class RecorderNode(SuiteNode):
    def work_in_hand(self) -> bool:
        return False  # a stop ends the bag cleanly: exit 0

    def __init__(self) -> None:
        from mcap.writer import Writer

        super().__init__("recorder")
        settings = declare_settings(self, "recorder")
        self.bag = RunPaths(Path(settings.run.output_dir)).root / "bag"
        self.bag.mkdir(parents=True, exist_ok=True)
        path = self.bag / f"start_{len(list(self.bag.glob('start_*.mcap'))) + 1}.mcap"
        self.file = path.open("xb")  # never over a file of an earlier start
        self.writer = Writer(self.file)
        self.writer.start(profile="ros2", library="amfea_ros")
        self.counts: dict[str, int] = {}
        self.channels: dict[str, tuple[int, str]] = {}
        for topic, msg_type, profile in TOPICS:
            full = type_name(msg_type)
            schema = self.writer.register_schema(name=full, encoding="ros2msg",
                                                 data=message_definition(full).encode())
            sub = self.create_subscription(msg_type, topic, lambda data, t=topic: self.record(t, data), profile,
                                           raw=True)
            resolved = sub.topic_name
            channel = self.writer.register_channel(topic=resolved, message_encoding="cdr", schema_id=schema,
                                                   metadata={"type": full})
            self.channels[topic] = (channel, resolved)
        write_metadata(self.bag)
        self.get_logger().info(f"recording {', '.join(r for _, r in self.channels.values())} into {path}")

    def record(self, topic: str, data: bytes) -> None:
        channel, resolved = self.channels[topic]
        now = time.time_ns()
        count = self.counts.get(resolved, 0)
        self.writer.add_message(channel_id=channel, log_time=now, data=data, publish_time=now, sequence=count)
        self.counts[resolved] = count + 1

    def close(self) -> None:
        self.writer.finish()
        self.file.close()
        counts = write_metadata(self.bag)
        self.get_logger().info(f"bag {self.bag}: {sum(counts.values())} messages "
                               f"({', '.join(f'{t} {n}' for t, n in sorted(counts.items()))})")


def main(argv: list[str] | None = None) -> int:
    return run_node(RecorderNode, argv)


if __name__ == "__main__":
    raise SystemExit(main())
