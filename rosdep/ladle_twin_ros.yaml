# rosdep rules for the keys of package.xml that rosdistro lacks (checked against rosdistro of
# 2026-08-22): PyPI packages, installed by rosdep's pip installer. Use it with a sources line
# (docs/ros_install.md):
#   echo "yaml file://$PWD/rosdep/ladle_twin_ros.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-ladle-twin.list
# The versions tested are pinned in requirements.lock (docs/ros_install.md gives the pip line).
python3-asyncua-pip:
  debian:
    pip:
      packages: [asyncua]
  ubuntu:
    pip:
      packages: [asyncua]
python3-dask-pip:
  debian:
    pip:
      packages: [dask]
  ubuntu:
    pip:
      packages: [dask]
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-mcap-ros2-support-pip:
  debian:
    pip:
      packages: [mcap-ros2-support]
  ubuntu:
    pip:
      packages: [mcap-ros2-support]
python3-pyarrow-pip:
  debian:
    pip:
      packages: [pyarrow]
  ubuntu:
    pip:
      packages: [pyarrow]
