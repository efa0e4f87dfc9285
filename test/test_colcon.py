"""The `colcon build` path of a real Jazzy install, exercised with colcon from PyPI and the
venv's ROS 2 Jazzy wheels standing in for /opt/ros/jazzy."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHECK = """
import ladle_twin_msgs, rclpy
from ament_index_python.packages import get_package_share_directory
from ladle_twin_msgs.msg import PourState
rclpy.init()
node = rclpy.create_node("colcon_check")
node.create_publisher(PourState, "colcon_check/pour", 10).publish(PourState())
print("msgs:", ladle_twin_msgs.__file__)
print("share:", get_package_share_directory("ladle_twin_ros"))
"""


def test_colcon_builds_both_packages_and_the_install_works(tmp_path: Path) -> None:
    src = tmp_path / "src" / "ladle_twin_ros"
    src.parent.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True)
    files = [f for f in archive.stdout.decode().split("\0") if f]
    for rel in files:
        dest = src / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes((ROOT / rel).read_bytes())
    prefix = sys.prefix
    env = {**os.environ, "AMENT_PREFIX_PATH": prefix, "CMAKE_PREFIX_PATH": prefix}
    colcon = Path(sys.executable).parent / "colcon"
    build = subprocess.run(
        [str(colcon), "build", "--base-paths", "src/ladle_twin_ros", "src/ladle_twin_ros/msg_defs",
         "--cmake-args", "-DLADLE_TWIN_FIX_WHEEL_INCLUDES=ON", "-DBUILD_TESTING=OFF",
         f"-DPython3_EXECUTABLE={sys.executable}"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600, check=False)
    assert build.returncode == 0, build.stdout + build.stderr
    assert "2 packages finished" in build.stdout
    install = tmp_path / "install"
    for name in ("crane_model_node", "friction_node", "flow_node", "comparator_node", "ladle-twin"):
        assert (install / "ladle_twin_ros" / "lib" / "ladle_twin_ros" / name).is_file(), name
    share = install / "ladle_twin_ros" / "share" / "ladle_twin_ros"
    for rel in ("config/twin.yaml", "config/reference_plant.yaml", "launch/twin.launch.py",
                "urdf/ladle_crane.urdf", "bags/charge_1/metadata.yaml", "package.xml"):
        assert (share / rel).is_file(), rel
    script = f'. "{install}/setup.sh" && "{sys.executable}" -c \'{CHECK}\''
    run = subprocess.run(["sh", "-c", script], cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=120, check=False)
    assert run.returncode == 0, run.stdout + run.stderr
    assert f"msgs: {install}" in run.stdout  # the colcon-built messages, not the venv's
    assert f"share: {share}" in run.stdout
