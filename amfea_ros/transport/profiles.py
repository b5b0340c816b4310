"""The Fast DDS profiles that ship with the package, named from their own folder (tests/test_profiles.py checks that
each exists and takes effect in a started node)."""

from __future__ import annotations

from pathlib import Path

PROFILE_DIR = Path(__file__).resolve().parent
DEFAULT_PROFILE = PROFILE_DIR / "fastdds_default.xml"
"""Fast DDS's built-in transports with a 100 ms writer heartbeat (see the file); used unless the environment
names another profile."""
SHM_PROFILE = PROFILE_DIR / "fastdds_shm.xml"
"""A 100 MB shared-memory transport per participant and UDPv4 (``bringup.py --shm``), the same writer heartbeat."""
PROFILES = (DEFAULT_PROFILE, SHM_PROFILE)
DISCOVERY_SERVER_PROFILE = PROFILE_DIR / "discovery_server.xml"
"""The discovery server's own profile (``fast-discovery-server -x``): a 3 s lease, so that its clients notice a dead
server soon and announce themselves to the next instance (see the file)."""
