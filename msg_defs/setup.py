"""Build and install the ``ladle_twin_msgs`` interface package with pip.

``pip install --no-build-isolation ./msg_defs`` runs the ordinary ament_cmake /
``rosidl_generate_interfaces`` build (the same CMakeLists.txt that ``colcon build``
uses on a real ROS 2 Jazzy install) against the ``ros-jazzy-*`` wheels of the
current venv, stages its install tree, and packs it into a wheel: the Python
package goes to site-packages, the C libraries to ``<prefix>/lib`` (on the
path of ros-wheels-bootstrapper) and the interface files and ament index entry
to ``<prefix>/share``. ``pip uninstall ladle_twin_msgs`` removes all of it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

from setuptools import setup
from setuptools.command.build import build

HERE = Path(__file__).resolve().parent
STAGE = HERE / "build" / "cmake_stage"
PREFIX = Path(sys.prefix)


def _cmake_build() -> None:
    build_dir = HERE / "build" / "cmake"
    build_dir.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(STAGE, ignore_errors=True)
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = str(PREFIX)
    env["CMAKE_PREFIX_PATH"] = str(PREFIX)
    jobs = str(os.cpu_count() or 2)
    subprocess.run(
        [
            "cmake", str(HERE),
            f"-DCMAKE_INSTALL_PREFIX={STAGE}",
            f"-DPython3_EXECUTABLE={sys.executable}",
            "-DLADLE_TWIN_FIX_WHEEL_INCLUDES=ON",
            "-DBUILD_TESTING=OFF",
        ],
        cwd=build_dir, env=env, check=True,
    )
    subprocess.run(["cmake", "--build", ".", "-j", jobs], cwd=build_dir, env=env, check=True)
    subprocess.run(["cmake", "--install", "."], cwd=build_dir, env=env, check=True)


def _staged_data_files() -> list[tuple[str, list[str]]]:
    """Every staged file outside site-packages, keyed by its prefix-relative folder."""
    site = Path(sysconfig.get_path("purelib", vars={"base": str(STAGE)})).resolve()
    grouped: dict[str, list[str]] = {}
    for path in sorted(STAGE.rglob("*")):
        if path.is_dir() or site in path.resolve().parents:
            continue
        rel_dir = str(path.parent.relative_to(STAGE))
        grouped.setdefault(rel_dir, []).append(str(path))
    return sorted(grouped.items())


class BuildWithCMake(build):
    """Run the rosidl build, then copy its Python package into build_lib."""

    def run(self) -> None:
        _cmake_build()
        super().run()
        site = Path(sysconfig.get_path("purelib", vars={"base": str(STAGE)}))
        target = Path(self.build_lib) / "ladle_twin_msgs"
        shutil.rmtree(target, ignore_errors=True)
        shutil.copytree(site / "ladle_twin_msgs", target)
        # install_data is created after build, so it sees these files.
        self.distribution.data_files = _staged_data_files()


setup(
    name="ladle_twin_msgs",
    version="0.1.0",
    description="ROS 2 messages of the ladle_twin_ros digital twin",
    license="Apache-2.0",
    packages=[],
    cmdclass={"build": BuildWithCMake},
    zip_safe=False,
    has_ext_modules=lambda: True,
)
