"""Only the run's own nodes change the run: a secret key per run, and an HMAC-SHA256 on every message that changes it.

The key is the membership of the run: whoever holds the key file is in (the evolver, its evaluators, its policy
server), everyone else on the DDS domain may read the run's public state but cannot put a number into its log or a
policy into its server.

- **The key**: 32 random bytes, hex, in ``<run folder>/run.key`` (mode 0600), made when a run starts and reused on
  resume; or a file named by the ``key_file`` setting or ``AMFEA_KEY_FILE``. Never a ROS parameter (the parameter is
  the file's path), never logged, never in a message.
- **The MAC** of a message (GenotypeBatch, FitnessBatch, EvaluatorStatus, BestPolicy: their ``mac`` field) is
  HMAC-SHA256 with the key over a canonical encoding of every other field (:func:`canonical`: names and values in
  declaration order, little-endian, lengths first), which a node in any language can produce; the run id and the
  lease id are fields of what is signed. JSON
  announcements (the namespace claim) carry theirs in a ``"mac"`` member over the canonical JSON of the others.
- **Checking**: :func:`verify` compares in constant time (``hmac.compare_digest``), before anything else is read.

Another consumer of ``/amfea/best_policy`` checks a policy with ``verify(msg, load_key(path))``.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import secrets
import struct
from pathlib import Path

import numpy as np

from ..runlog import RunPaths

KEY_ENV = "AMFEA_KEY_FILE"
KEY_NAME = RunPaths.KEY
KEY_BYTES = 32
MAC_BYTES = 32


class KeyFileError(ValueError):
    """A key file that is missing or unreadable; the message says which and how to give one."""


def new_key() -> bytes:
    return secrets.token_bytes(KEY_BYTES)


def create_key(path: Path, key: bytes | None = None) -> Path:
    """Write ``key`` (default: a new random one) to ``path``, readable by its owner only; an existing key file is
    kept (a resumed run's)."""
    path = Path(path)
    if path.exists():
        return path
    # Whole or absent, whatever kills the process: written beside it, then linked into place (which, unlike a
    # rename, never replaces a key another process linked first).
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        with os.fdopen(fd, "w") as f:
            f.write((key or new_key()).hex() + "\n")
            f.flush()
            os.fsync(f.fileno())
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_key(path: str | os.PathLike) -> bytes:
    """The key in ``path`` (hex, as :func:`create_key` writes it)."""
    path = Path(path)
    try:
        text = path.read_text().strip()
        key = bytes.fromhex(text)
    except FileNotFoundError:
        raise KeyFileError(f"no run key at {path}") from None
    except (OSError, ValueError) as exc:
        raise KeyFileError(f"{path} is not a run key file ({type(exc).__name__})") from None
    if len(key) < 16:
        raise KeyFileError(f"{path} holds a key of {len(key)} bytes; a run key has {KEY_BYTES}")
    return key


def key_path(setting: str, env=os.environ) -> Path | None:
    """The key file a node was given: the ``key_file`` setting, else ``AMFEA_KEY_FILE``; None when neither."""
    given = setting or env.get(KEY_ENV, "")
    return Path(given) if given else None


def run_key(setting: str, folder: Path | None) -> bytes:
    """A run's key, chosen one way by every node that may hold a run's own: the key file given (``key_file``, else
    ``AMFEA_KEY_FILE``), else the run folder's ``run.key`` where it has one, else a new key (which the caller keeps
    where the run does: :func:`create_key`)."""
    given = key_path(setting)
    if given is not None:
        return load_key(given)
    if folder is not None and (Path(folder) / KEY_NAME).exists():
        return load_key(Path(folder) / KEY_NAME)
    return new_key()


def run_key_file(setting: str, folder: Path) -> Path:
    """The key file a launcher gives every node of a run: the one given, else the run folder's ``run.key`` (made
    there when it is absent, kept on a resume)."""
    return key_path(setting) or create_key(Path(folder) / KEY_NAME)


def given_key(setting: str) -> bytes:
    """The key of a node that must be given one (an evaluator, a live policy server): KeyFileError saying how."""
    path = key_path(setting)
    if path is None:
        raise KeyFileError("no run key: give the run's key file (-p key_file:=RUN_DIR/run.key, or "
                           f"{KEY_ENV}=RUN_DIR/run.key); the key is the membership of the run")
    return load_key(path)


_SCALARS = {"boolean": "<?", "octet": "<B", "uint8": "<B", "int8": "<b", "uint16": "<H", "int16": "<h",
            "uint32": "<I", "int32": "<i", "uint64": "<Q", "int64": "<q", "float": "<f", "double": "<d"}
_ARRAYS = {"uint8": "<u1", "octet": "<u1", "int8": "<i1", "uint16": "<u2", "int16": "<i2", "uint32": "<u4",
           "int32": "<i4", "uint64": "<u8", "int64": "<i8", "float": "<f4", "double": "<f8", "boolean": "<u1"}


def canonical(msg) -> bytes:
    """What a message's MAC covers, the same in any language: for each field in declaration order but ``mac``, its
    name, then its value, little-endian: a string as its UTF-8 bytes, a number in its own width, a sequence as its
    element count then its elements; every name, string and byte run prefixed by its length (uint32). (The CDR
    serialization itself cannot serve: its alignment padding is not zeroed.)"""
    out = bytearray()
    feed(out.extend, msg)
    return bytes(out)


def feed(update, msg) -> None:
    """:func:`canonical`'s bytes, handed piece by piece to ``update`` (an HMAC's): large arrays go as views of the
    message's own buffers, uncopied."""
    for name, kind in msg.get_fields_and_field_types().items():
        if name == "mac":
            continue
        _text(update, name)
        _value(update, kind, getattr(msg, name))


def _text(update, text: str) -> None:
    data = text.encode()
    update(struct.pack("<I", len(data)))
    update(data)


def _value(update, kind: str, value) -> None:
    if kind == "string":
        _text(update, value)
    elif kind in _SCALARS:
        update(struct.pack(_SCALARS[kind], value))
    elif kind.startswith("sequence<") or kind.endswith("]"):
        element = kind[len("sequence<"):-1] if kind.startswith("sequence<") else kind[:kind.index("[")]
        element = element.split(",")[0]
        update(struct.pack("<I", len(value)))
        if element in _ARRAYS:
            update(_little_endian(value, _ARRAYS[element]))
        else:
            for item in value:
                _value(update, element, item)
    else:  # a nested message
        for name, sub in value.get_fields_and_field_types().items():
            _text(update, name)
            _value(update, sub, getattr(value, name))


def _little_endian(value, dtype: str):
    """The elements' bytes, little-endian: a view of the message's array where it already is that (no copy)."""
    if isinstance(value, (bytes, bytearray)):
        return value
    array = np.asarray(value)
    if array.dtype != np.dtype(dtype) or not array.flags.c_contiguous:
        array = np.ascontiguousarray(array, dtype=dtype)
    return memoryview(array).cast("B")


def mac_of(msg, key: bytes) -> bytes:
    h = hmac.new(key, digestmod=hashlib.sha256)
    feed(h.update, msg)
    return h.digest()


def sign(msg, key: bytes):
    """``msg`` with its ``mac`` set; returns it."""
    msg.mac = mac_of(msg, key)
    return msg


def verify(msg, key: bytes) -> bool:
    """Whether ``msg`` carries a valid MAC for ``key`` (constant-time comparison)."""
    got = bytes(msg.mac)
    if len(got) != MAC_BYTES:
        return False
    return hmac.compare_digest(got, mac_of(msg, key))


def sign_json(data: dict, key: bytes) -> str:
    """``data`` as JSON with a ``"mac"`` member over the canonical JSON (sorted keys, no spaces) of the rest."""
    body = {k: v for k, v in data.items() if k != "mac"}
    mac = hmac.new(key, json.dumps(body, sort_keys=True, separators=(",", ":")).encode(), hashlib.sha256)
    return json.dumps({**body, "mac": mac.hexdigest()})


def verify_json(data: dict, key: bytes) -> bool:
    given = data.get("mac")
    if not isinstance(given, str):
        return False
    body = {k: v for k, v in data.items() if k != "mac"}
    mac = hmac.new(key, json.dumps(body, sort_keys=True, separators=(",", ":")).encode(), hashlib.sha256)
    return hmac.compare_digest(given, mac.hexdigest())
