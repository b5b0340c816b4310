"""Exclusive locks held for a process's lifetime: a run folder's (one process writes a run) and a namespace's (one
evolver per ROS domain and namespace on a host).

A lock is ``flock`` on a file: the kernel decides at once, and frees it when its holder dies, however it dies (no
stale lock survives a kill -9). A process that starts the lock's real user (bringup starting the evolver) takes the
lock first and hands it down (:func:`child_environment`): the child finds the descriptor named in
``AMFEA_HELD_LOCKS`` and holds the same lock, so that no other process can take it in between.
"""

from __future__ import annotations

import fcntl
import json
import os
import re
import socket
import time
from pathlib import Path

INHERIT_ENV = "AMFEA_HELD_LOCKS"
"""JSON ``{path: fd}`` of the locks a parent process hands to its child."""
LOCK_DIR_ENV = "AMFEA_LOCK_DIR"
"""Where the namespace locks live (default: a folder in /tmp shared by the host's users)."""


class Locked(RuntimeError):
    """The lock is held by another process; the message names it."""


class FileLock:
    """An exclusive lock on ``path``, taken by :meth:`acquire` (or inherited), released by :meth:`release` or the
    process's end. ``what`` says what it protects, for the messages."""

    def __init__(self, path: str | os.PathLike, what: str) -> None:
        self.path = Path(path)
        self.what = what
        self.fd: int | None = None

    def acquire(self, **info) -> FileLock:
        """Take the lock or raise :class:`Locked` naming its holder; ``info`` is recorded in the file for that."""
        fd = _inherited(self.path)
        if fd is None:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644) if _writable(self.path) else \
                os.open(self.path, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = holder_text(self.path)
            os.close(fd)
            raise Locked(f"{self.what} is in use{holder}") from None
        self.fd = fd
        record = {"pid": os.getpid(), "host": socket.gethostname(), "since": time.strftime("%Y-%m-%d %H:%M:%S"),
                  **info}
        try:  # who holds it, for the message of a refused process (a read-only lock file of another user: skip)
            os.ftruncate(fd, 0)
            os.pwrite(fd, json.dumps(record).encode(), 0)
        except OSError:
            pass
        return self

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def __enter__(self) -> FileLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def holder_text(path: Path) -> str:
    try:
        info = json.loads(path.read_text() or "{}")
    except (OSError, ValueError):
        return ""
    if not info:
        return ""
    return f" (by pid {info.get('pid')} on {info.get('host')} since {info.get('since')})"


def _writable(path: Path) -> bool:
    return not path.exists() or os.access(path, os.W_OK)


def _inherited(path: Path) -> int | None:
    """The descriptor of ``path`` that a parent handed down, when it did (and it still is that file)."""
    held = json.loads(os.environ.get(INHERIT_ENV) or "{}")
    fd = held.get(str(path))
    if fd is None:
        return None
    try:
        same = os.path.samestat(os.fstat(fd), os.stat(path))
    except OSError:
        return None
    return fd if same else None


def child_environment(locks: list[FileLock], env: dict) -> tuple[dict, tuple[int, ...]]:
    """The environment and the descriptors (Popen's ``pass_fds``) that hand ``locks`` to a child process."""
    held = {str(lock.path): lock.fd for lock in locks if lock.fd is not None}
    return {**env, INHERIT_ENV: json.dumps(held)}, tuple(held.values())


def lock_dir() -> Path:
    """The host's folder of namespace locks, shared by its users (sticky and world-writable, as /tmp is)."""
    path = Path(os.environ.get(LOCK_DIR_ENV) or "/tmp/amfea_ros-locks")
    if not path.exists():
        path.mkdir(parents=True, exist_ok=True)
        try:
            path.chmod(0o1777)
        except OSError:
            pass
    return path


def namespace_lock(domain: int | str, namespace: str) -> FileLock:
    """The lock of one evolver per (ROS domain, namespace) on this host."""
    slug = re.sub(r"[^A-Za-z0-9_]", "_", namespace.strip("/")) or "root"
    return FileLock(lock_dir() / f"domain{domain}-{slug}.lock",
                    f"namespace {namespace or '/'} on ROS_DOMAIN_ID={domain}")
