"""A replay's own ROS domain: claimed with an flock so no other replay on this host takes it, and
discovered on this host only, so no other graph mixes into the result (nor its inputs reach a
live twin)."""

from __future__ import annotations

import fcntl
import os
import random
import tempfile
from pathlib import Path

from ladle_twin_ros.graph import GraphError
from ladle_twin_ros.resources import config_path

MAX_DOMAIN_ID = 101  # the largest ROS domain id Fast DDS's default port mapping allows on Linux
# Fast DDS 2.x (Jazzy) reads the first, 3.x the second; other RMWs neither
FASTDDS_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")
REPLAY_FASTDDS_PROFILE = "fastdds_replay.xml"  # in config/: a discovery announcement every 0.5 s

_claimed: list[object] = []  # the open lock files of this process's domains, held until it exits


def isolate(domain_id: int | None = None) -> str:
    """Put this process and the nodes it starts in a ROS domain of their own (``domain_id``, or
    one :func:`claim_domain` finds), discovered on this host only. Returns how, for the log."""
    current = int(os.environ.get("ROS_DOMAIN_ID", "0") or 0)
    domain = domain_id if domain_id is not None else claim_domain(current)
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if not any(os.environ.get(v) for v in FASTDDS_PROFILE_VARIABLES):  # the user's own Fast DDS profile wins
        os.environ[FASTDDS_PROFILE_VARIABLES[0]] = str(config_path(REPLAY_FASTDDS_PROFILE))
    return f"in ROS domain {domain} of its own, this host only (ROS_DOMAIN_ID={domain} to watch it)"


def claim_domain(current: int) -> int:
    """A random ROS domain (not ``current``) that no other replay on this host holds: each holds
    an flock on ``<tmp>/ladle_twin_domains/<id>.lock`` while it runs, released when it exits."""
    folder = Path(tempfile.gettempdir()) / "ladle_twin_domains"
    folder.mkdir(exist_ok=True)
    candidates = [d for d in range(1, MAX_DOMAIN_ID + 1) if d != current]
    random.SystemRandom().shuffle(candidates)
    for domain in candidates:
        lock = (folder / f"{domain}.lock").open("w")
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            lock.close()
            continue
        _claimed.append(lock)
        return domain
    raise GraphError(f"all ROS domains 1-{MAX_DOMAIN_ID} are held by other replays on this host")
