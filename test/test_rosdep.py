"""`rosdep install` of the two packages resolves every key for Ubuntu noble and Jazzy: rosdistro's
rules (its files of 2026-08-22, offline) plus the project's own file for the keys rosdistro lacks
(rosdep/ladle_twin_ros.yaml); without the project's file it stops as a real machine would."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from helpers.vendor import NO_VENDOR, ROOT, vendor_dir

ROSDEP = Path(sys.executable).parent / "rosdep"
OS = ["--os=ubuntu:noble", "--rosdistro", "jazzy"]
PACKAGES = [ROOT, ROOT / "msg_defs"]  # as colcon builds them (docs/ros_install.md)


def _keys() -> set[str]:
    keys = set()
    for package in PACKAGES:
        root = ET.parse(package / "package.xml").getroot()
        keys |= {e.text or "" for e in root if e.tag.endswith("depend")}
    return keys - {"ladle_twin_msgs"}  # built in the same workspace


def _rosdep(tmp_path: Path, own_file: bool) -> dict[str, str]:
    """The environment of a rosdep whose sources are rosdistro's files (and the project's)."""
    vendor = vendor_dir()
    if vendor is None:
        pytest.skip(NO_VENDOR)
    rosdistro = vendor / "rosdistro"
    sources = tmp_path / f"sources_{own_file}"
    sources.mkdir()
    offline = (rosdistro / "20-offline.list").read_text(encoding="utf-8").replace("VENDOR", str(rosdistro))
    (sources / "20-offline.list").write_text(offline, encoding="utf-8")
    if own_file:
        (sources / "50-ladle-twin.list").write_text(f"yaml file://{ROOT / 'rosdep' / 'ladle_twin_ros.yaml'}\n",
                                                   encoding="utf-8")
    env = {**os.environ, "ROSDEP_SOURCE_PATH": str(sources), "ROS_HOME": str(tmp_path / f"home_{own_file}"),
           "ROSDISTRO_INDEX_URL": f"file://{rosdistro / 'index-v4.yaml'}", "ROS_PYTHON_VERSION": "3"}
    update = subprocess.run([str(ROSDEP), "update", "--rosdistro", "jazzy"], env=env, capture_output=True,
                            text=True, timeout=120, check=False)
    assert update.returncode == 0, update.stdout + update.stderr
    return env


def test_every_key_resolves_with_the_projects_rosdep_file(tmp_path: Path) -> None:
    env = _rosdep(tmp_path, own_file=True)
    keys = sorted(_keys())
    resolved = subprocess.run([str(ROSDEP), "resolve", *keys, *OS], env=env, capture_output=True, text=True,
                              timeout=120, check=False)
    assert resolved.returncode == 0, resolved.stderr
    # each key is a "#ROSDEP[key]" line followed by its installer and package names
    said = resolved.stdout.split("#ROSDEP[")[1:]
    by_key = {block.split("]", 1)[0]: block.split("\n", 2)[1:] for block in said}
    assert set(by_key) == set(keys)
    own = {"python3-asyncua-pip": "asyncua", "python3-foxglove-sdk-pip": "foxglove-sdk",
           "python3-mcap-pip": "mcap", "python3-mcap-ros2-support-pip": "mcap-ros2-support",
           "python3-pyarrow-pip": "pyarrow", "python3-dask-pip": "dask", "python3-distributed-pip": "distributed"}
    for key, pip_name in own.items():
        assert by_key[key][0] == "#pip" and by_key[key][1].split() == [pip_name], by_key[key]
    assert by_key["rclpy"][1].strip() == "ros-jazzy-rclpy" and by_key["python3-dev"][1].strip() == "python3-dev"
    # what a user types: install everything the two packages need, simulated (--reinstall: all of
    # it, whatever this machine, which is no Ubuntu noble, has installed)
    install = subprocess.run([str(ROSDEP), "install", "--simulate", "--reinstall", "-y", "--ignore-src", "--from-paths",
                              *map(str, PACKAGES), *OS], env=env, capture_output=True, text=True, timeout=120,
                             check=False)
    assert install.returncode == 0, install.stdout + install.stderr
    assert "pip3 install -U -I asyncua" in install.stdout and "apt-get install -y ros-jazzy-rclpy" in install.stdout


def test_without_it_rosdep_stops_on_the_keys_rosdistro_lacks(tmp_path: Path) -> None:
    env = _rosdep(tmp_path, own_file=False)
    install = subprocess.run([str(ROSDEP), "install", "--simulate", "-y", "--ignore-src", "--from-paths",
                              *map(str, PACKAGES), *OS], env=env, capture_output=True, text=True, timeout=120,
                             check=False)
    assert install.returncode != 0
    assert "Cannot locate rosdep definition for" in install.stderr, install.stderr
