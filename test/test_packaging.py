"""Every third-party module the package imports is declared in package.xml (a real Jazzy install
resolves dependencies from it), and the docs' pip line names every PyPI-only dependency."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# top-level module -> its package.xml key
DECLARED_AS = {
    "rclpy": "rclpy", "std_msgs": "std_msgs", "sensor_msgs": "sensor_msgs",
    "diagnostic_msgs": "diagnostic_msgs", "rosgraph_msgs": "rosgraph_msgs",
    "builtin_interfaces": "builtin_interfaces", "ladle_twin_msgs": "ladle_twin_msgs",
    "geometry_msgs": "geometry_msgs", "tf2_msgs": "tf2_msgs",
    "ament_index_python": "ament_index_python", "numpy": "python3-numpy", "scipy": "python3-scipy",
    "yaml": "python3-yaml", "matplotlib": "python3-matplotlib", "pybullet": "python3-pybullet-pip",
    "rosbags": "python3-rosbags-pip", "mcap": "python3-mcap-pip", "asyncua": "python3-asyncua-pip",
    "foxglove": "python3-foxglove-sdk-pip", "cryptography": "python3-asyncua-pip",
    "sqlalchemy": "python3-sqlalchemy", "pyarrow": "python3-pyarrow-pip",
    "distributed": "python3-distributed-pip", "dask": "python3-dask-pip",
    "setproctitle": "python3-setproctitle",
}
PIP_NAMES = {"python3-pybullet-pip": "pybullet", "python3-rosbags-pip": "rosbags", "python3-mcap-pip": "mcap",
             "python3-asyncua-pip": "asyncua", "python3-foxglove-sdk-pip": "foxglove-sdk",
             "python3-pyarrow-pip": "pyarrow", "python3-dask-pip": "dask",
             "python3-distributed-pip": "distributed"}


def _imports() -> set[str]:
    found: set[str] = set()
    for path in (ROOT / "ladle_twin_ros").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.add(node.module.split(".")[0])
    return found - set(sys.stdlib_module_names) - {"ladle_twin_ros", "__future__"}


def _exec_depends() -> set[str]:
    tree = ET.parse(ROOT / "package.xml")
    return {e.text or "" for tag in ("exec_depend", "depend") for e in tree.getroot().iter(tag)}


def test_every_import_is_declared() -> None:
    imported = _imports()
    unknown = imported - set(DECLARED_AS)
    assert not unknown, f"imported but not mapped to a package.xml key here: {unknown}"
    missing = {DECLARED_AS[m] for m in imported} - _exec_depends()
    assert not missing, f"package.xml lacks exec_depend {missing}"


def test_the_install_doc_names_every_pip_dependency() -> None:
    doc = (ROOT / "docs" / "ros_install.md").read_text(encoding="utf-8")
    line = next(x for x in doc.splitlines() if x.startswith("pip install") and "pybullet" in x)
    named = set(re.findall(r"([A-Za-z0-9_.-]+)==", line))
    declared = {PIP_NAMES[k] for k in _exec_depends() if k.endswith("-pip")}
    assert declared <= named, f"missing from the pip line: {declared - named}"


def test_each_topic_has_its_message_class() -> None:
    """The contract's type names (ladle_twin_ros.topics, used for bags and Foxglove) and the rclpy
    classes the nodes publish (nodes.common) name the same message for every topic."""
    from ladle_twin_ros.nodes.common import MESSAGE_CLASSES
    from ladle_twin_ros.topics import (
        INPUT_TOPICS,
        LADLE_ID_TOPIC,
        MESSAGE_TYPES,
        OUTPUT_TOPICS,
        POUR_TARGET_TOPIC,
    )

    assert set(MESSAGE_CLASSES) == set(MESSAGE_TYPES) == {*INPUT_TOPICS, *OUTPUT_TOPICS, POUR_TARGET_TOPIC,
                                                          LADLE_ID_TOPIC}
    for topic, cls in MESSAGE_CLASSES.items():
        assert f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}" == MESSAGE_TYPES[topic], topic


_THREADS = """
import os, ladle_twin_ros, numpy
numpy.ones((64, 64)) @ numpy.ones((64, 64))  # a product OpenBLAS would share out over its pool
print(os.environ.get("OPENBLAS_NUM_THREADS"), len(os.listdir("/proc/self/task")))
"""


@pytest.mark.parametrize(("given", "want"), [(None, "1"), ("2", "2")])
def test_a_process_runs_blas_on_one_thread_unless_told_otherwise(given: str | None, want: str) -> None:
    """Importing the package before numpy: one BLAS thread (docs/performance.md), so no pool of a
    thread per core spins in each of the twin's processes; a value the user set is kept."""
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    out = subprocess.run([sys.executable, "-c", _THREADS], env=env, capture_output=True, text=True, timeout=60,
                         check=True).stdout.split()
    assert out[0] == want
    if want == "1":
        assert out[1] == "1", "numpy started threads of its own"
