"""The suite's topic, service and node names, in one place.

Every name is relative (no leading ``/``): started without a namespace they resolve to ``/amfea/...``; started with
``--ros-args -r __ns:=/run2`` (or ``bringup.py --namespace /run2``) the whole suite moves to ``/run2/amfea/...``,
so two runs can share a DDS domain.
"""

from __future__ import annotations

import os
import re
import secrets
from collections.abc import Sequence

DEFAULT_DOMAIN_ID = 42
"""The ROS_DOMAIN_ID of a node or bringup started without one (and without ``--domain-id``)."""
DEFAULT_DISCOVERY = "LOCALHOST"
"""The ROS_AUTOMATIC_DISCOVERY_RANGE of a node started without one."""


def domain_id(env=os.environ) -> str:
    """The ROS domain this process is on: ``ROS_DOMAIN_ID``, else the suite's default (nodes set it at start-up)."""
    return env.get("ROS_DOMAIN_ID", str(DEFAULT_DOMAIN_ID))


FITNESS = "amfea/fitness"
EVALUATOR_STATUS = "amfea/evaluator_status"
RMP = "amfea/rmp"
RMP_IMAGE = "amfea/rmp_image"
"""The RMP as a heatmap image (sensor_msgs/Image), for rqt_image_view."""
TASKS = "amfea/tasks"
CLAIM = "amfea/claim"
"""The evolver's claim on its namespace (amfea_ros.orchestration.ownership), JSON in a std_msgs/String."""
GENERATION_STATS = "amfea/generation_stats"
BEST_POLICY = "amfea/best_policy"
"""Every task's best policy on one topic (one latched writer per task; subscribe with depth >= K)."""
GET_ACTION = "amfea/get_action"
POLICY = "amfea/policy"
ARM = "amfea/arm"


def slug(text: str) -> str:
    """``text`` as one token of a ROS name: letters, digits and single underscores, not starting with a digit
    (``reach-v3`` -> ``reach_v3``, ``ws2.lab-1234`` -> ``ws2_lab_1234``)."""
    token = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9_]", "_", text)).strip("_")
    if not token:
        raise ValueError(f"{text!r} has no character usable in a ROS name")
    return token if not token[0].isdigit() else f"n{token}"


INSTANCE = re.compile(r"i[0-9a-f]{16}")
"""An evaluator process's instance token, drawn at its start (:func:`new_instance`)."""


def new_instance() -> str:
    return "i" + secrets.token_hex(8)


WORK_TOPIC = "leases"
"""The last segment of a work topic. It was ``genotypes`` while a lease carried one task (an older GenotypeBatch):
evaluators and evolvers of the two formats never match a work topic, so neither reads the other's messages."""


def work_topic(evaluator_id: str, instance: str) -> str:
    """The work topic of one evaluator process: leases go only to the evaluator that does them, and an evaluator
    restarted under the same id (a new instance, even with the same pid and host, as in a restarted container) has
    a new topic, which no reader of the old process still matches. ValueError for a malformed instance token."""
    if not INSTANCE.fullmatch(instance):
        raise ValueError(f"instance token {instance[:40]!r} is not 'i' and 16 hex digits")
    return f"amfea/evaluators/{slug(evaluator_id)}/{instance}/{WORK_TOPIC}"


def best_policy(task: str, index: int, duplicated: bool) -> str:
    """The latched topic of one task's best policy (a plain ``ros2 topic echo`` gets it)."""
    return f"{BEST_POLICY}/{task_slug(task, index, duplicated)}"


def task_slug(task: str, index: int, duplicated: bool) -> str:
    """A task's token in topic names: ``reach-v3`` -> ``reach_v3``; a task that is in the run twice (twins) gets
    its index, ``reach_v3_<index>``."""
    base = slug(task)
    return f"{base}_{index}" if duplicated else base


def find_task(tasks: Sequence[str], text: str) -> int:
    """The index in ``tasks`` that ``text`` names: an index, a Metaworld name (``reach-v3``, or ``reach``), or a topic
    slug (``reach_v3``; a twin as ``reach_v3_<index>``). ValueError naming the choices when it names none, or a twin
    by its name (twins are told apart by their index)."""
    text = text.strip()
    if text.isdigit():
        k = int(text)
        if k < len(tasks):
            return k
        raise ValueError(f"task index {k} is out of range: {len(tasks)} tasks")
    slugs = [task_slug(t, k, list(tasks).count(t) > 1) for k, t in enumerate(tasks)]
    if text in slugs:
        return slugs.index(text)
    name = text.replace("_", "-")
    name = name if name.endswith("-v3") else f"{name}-v3"
    matches = [k for k, t in enumerate(tasks) if t == name]
    if len(matches) == 1:
        return matches[0]
    if len(matches) > 1:
        raise ValueError(f"{text!r} is a twin task (indices {matches}): name it by its index or slug "
                         f"({', '.join(slugs[k] for k in matches)})")
    raise ValueError(f"no task {text!r} here; the tasks are {', '.join(f'{k}:{t}' for k, t in enumerate(tasks))}")

