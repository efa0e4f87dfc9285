"""Build a ROS 2 interface package with pip (``pip install --no-build-isolation DIR``).

It runs the ordinary ament_cmake / ``rosidl_generate_interfaces`` build (the same
CMakeLists.txt that ``colcon build`` uses on a real ROS 2 Jazzy install) against the
``ros-jazzy-*`` wheels of the current venv, stages its install tree, and packs it into a
wheel: the Python package goes to site-packages, the C libraries to ``<prefix>/lib`` (on the
path of ros-wheels-bootstrapper) and the interface files and ament index entry to
``<prefix>/share``. ``pip uninstall NAME`` removes all of it.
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

PREFIX = Path(sys.prefix)


def _cmake_build(here: Path, stage: Path) -> None:
    build_dir = here / "build" / "cmake"
    build_dir.mkdir(parents=True, exist_ok=True)
    shutil.rmtree(stage, ignore_errors=True)
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = str(PREFIX)
    env["CMAKE_PREFIX_PATH"] = str(PREFIX)
    jobs = str(os.cpu_count() or 2)
    subprocess.run(
        [
            "cmake", str(here),
            f"-DCMAKE_INSTALL_PREFIX={stage}",
            f"-DPython3_EXECUTABLE={sys.executable}",
            "-DLADLE_TWIN_FIX_WHEEL_INCLUDES=ON",
            "-DBUILD_TESTING=OFF",
        ],
        cwd=build_dir, env=env, check=True,
    )
    subprocess.run(["cmake", "--build", ".", "-j", jobs], cwd=build_dir, env=env, check=True)
    subprocess.run(["cmake", "--install", "."], cwd=build_dir, env=env, check=True)


def _staged_data_files(stage: Path) -> list[tuple[str, list[str]]]:
    """Every staged file outside site-packages, keyed by its prefix-relative folder."""
    site = Path(sysconfig.get_path("purelib", vars={"base": str(stage)})).resolve()
    grouped: dict[str, list[str]] = {}
    for path in sorted(stage.rglob("*")):
        if path.is_dir() or site in path.resolve().parents:
            continue
        rel_dir = str(path.parent.relative_to(stage))
        grouped.setdefault(rel_dir, []).append(str(path))
    return sorted(grouped.items())


def interface_setup(here: Path, name: str, description: str, license_name: str) -> None:
    """``setup()`` of the interface package in ``here`` (its CMakeLists.txt and package.xml)."""
    stage = here / "build" / "cmake_stage"

    class BuildWithCMake(build):
        """Run the rosidl build, then copy its Python package into build_lib."""

        def run(self) -> None:
            _cmake_build(here, stage)
            super().run()
            site = Path(sysconfig.get_path("purelib", vars={"base": str(stage)}))
            target = Path(self.build_lib) / name
            shutil.rmtree(target, ignore_errors=True)
            shutil.copytree(site / name, target)
            # install_data is created after build, so it sees these files.
            self.distribution.data_files = _staged_data_files(stage)

    setup(
        name=name,
        version="0.1.0",
        description=description,
        license=license_name,
        packages=[],
        cmdclass={"build": BuildWithCMake},
        zip_safe=False,
        has_ext_modules=lambda: True,
    )
