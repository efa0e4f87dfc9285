"""Print the pins of the current venv's wheel-installed distributions.

`pip freeze` also lists the `*.egg-info` records that the ROS wheels carry inside
them (e.g. `rclpy==7.1.5` inside `ros-rclpy`); those are not installable names on
PyPI, so only real `.dist-info` distributions are pinned.
"""

from importlib.metadata import distributions

# this project's own, and what the Makefile builds from ../shared/vendor (not on PyPI)
SKIP = {"pip", "ladle-twin-ros", "ladle_twin_ros", "ladle-twin-msgs", "ladle_twin_msgs", "tf2_msgs",
        "tf2-msgs", "launch", "launch-ros", "launch_ros", "composition_interfaces", "composition-interfaces"}


def main() -> None:
    pins: dict[str, str] = {}
    for dist in distributions():
        if not str(getattr(dist, "_path", "")).endswith(".dist-info"):
            continue
        name = dist.metadata["Name"]
        if name.lower() not in SKIP:
            pins.setdefault(name.lower(), f"{name}=={dist.version}")
    print("# Pinned by `make lock` from requirements.in on Python 3.11 / Linux x86_64.")
    for key in sorted(pins):
        print(pins[key])


if __name__ == "__main__":
    main()
