"""``ros2 launch ladle_twin_ros twin.launch.py ARG:=VALUE ...`` without ros2cli: the real launch
system (``launch.LaunchService``) on the launch file of the installed package (found through the
ament index, as ``ros2 launch`` finds it). SIGINT and SIGTERM stop it as they stop ``ros2 launch``."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription, LaunchService
from launch.actions import IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource


def main(argv: list[str]) -> int:
    # Ctrl-C as at a terminal: started from a shell without job control (a background job of a
    # script), a process inherits SIGINT ignored, Python then installs no handler, and launch,
    # which hears signals through that handler's wakeup fd, would never stop on SIGINT
    signal.signal(signal.SIGINT, signal.default_int_handler)
    arguments = [tuple(a.split(":=", 1)) for a in argv]
    path = Path(get_package_share_directory("ladle_twin_ros")) / "launch" / "twin.launch.py"
    print(f"launching {path}", flush=True)
    service = LaunchService(argv=argv)
    service.include_launch_description(LaunchDescription([
        IncludeLaunchDescription(PythonLaunchDescriptionSource(str(path)), launch_arguments=arguments)]))
    return int(service.run())


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
