"""ament_python package ladle_twin_ros (colcon build, or pip install -e . in the venv)."""

import os
from glob import glob

from setuptools import Extension, find_packages, setup

PACKAGE = "ladle_twin_ros"


def _tree_data_files(folder: str) -> list[tuple[str, list[str]]]:
    """data_files entries keeping the sub-folders (each sample bag is a folder)."""
    entries = []
    for root, _dirs, files in os.walk(folder):
        if files:
            entries.append((f"share/{PACKAGE}/{root}", [os.path.join(root, f) for f in sorted(files)]))
    return sorted(entries)

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: ["py.typed"]},
    # the offline pour's inner loop (core/pour_kernel.py); no fused multiply-add, so it rounds as
    # the Python steps do
    ext_modules=[Extension(f"{PACKAGE}.core._pour_kernel", [f"{PACKAGE}/core/pour_kernel.c"],
                           extra_compile_args=["-O2", "-ffp-contract=off"])],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml", "LICENSE"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.json") + glob("config/*.xml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
        *_tree_data_files("bags"),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="ladle_twin_ros developers",
    maintainer_email="ladle-twin@example.com",
    description="Live digital twin of a hot-metal charging crane and ladle pour",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "ladle-twin = ladle_twin_ros.cli:main",
            "crane_model_node = ladle_twin_ros.nodes.crane_model_node:main",
            "friction_node = ladle_twin_ros.nodes.friction_node:main",
            "flow_node = ladle_twin_ros.nodes.flow_node:main",
            "comparator_node = ladle_twin_ros.nodes.comparator_node:main",
            "plc_bridge_node = ladle_twin_ros.nodes.plc_bridge_node:main",
            "hmi_server_node = ladle_twin_ros.nodes.hmi_server_node:main",
            "foxglove_node = ladle_twin_ros.nodes.foxglove_node:main",
            "history_node = ladle_twin_ros.nodes.history_node:main",
            "estimator_node = ladle_twin_ros.nodes.estimator_node:main",
            "pour_controller_node = ladle_twin_ros.nodes.pour_controller_node:main",
        ],
    },
)
