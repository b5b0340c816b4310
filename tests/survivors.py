"""Every process the suite starts carries a mark in its environment (``AMFEA_TEST_SESSION``, set once by pytest's
main process and inherited by its workers, the nodes they start and whatever those start: the ros2 CLI's daemon,
which leaves its parent at once, too). When the session ends, a process that still carries the mark outlived the
suite: it is named, stopped by its PID, and the session fails."""

from __future__ import annotations

import os
import signal
import time
import uuid

MARK = "AMFEA_TEST_SESSION"


def mark_session() -> str:
    """The mark of this session (set once, in pytest's main process)."""
    return os.environ.setdefault(MARK, uuid.uuid4().hex)


def marked(mark: str) -> dict[int, str]:
    """PID -> command line of every live process (but this one) whose environment carries ``mark``."""
    needle = f"{MARK}={mark}".encode()
    found = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit() or int(entry) == os.getpid():
            continue
        try:
            with open(f"/proc/{entry}/environ", "rb") as f:
                if needle not in f.read().split(b"\0"):
                    continue
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                command = f.read().replace(b"\0", b" ").decode(errors="replace").strip()
            with open(f"/proc/{entry}/stat") as f:
                state, parent = f.read().rsplit(")", 1)[1].split()[:2]
            if state == "Z":  # a zombie has ended; its parent reaps it
                continue
            if int(parent) == os.getpid() and "multiprocessing.resource_tracker" in command:
                continue  # this process's own resource tracker: it ends when this process does
        except OSError:  # gone meanwhile, or not ours to read
            continue
        found[int(entry)] = command
    return found


def survivors(mark: str, grace_s: float = 10.0) -> dict[int, str]:
    """The marked processes still alive after ``grace_s`` (processes ending as the session ends get that long)."""
    deadline = time.monotonic() + grace_s
    alive = marked(mark)
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = marked(mark)
    return alive


def stop(pids) -> None:
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
