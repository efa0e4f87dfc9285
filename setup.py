"""ament_python package ladle_twin_ros (colcon build, or pip install -e . in the venv)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ladle_twin_ros"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml") + glob("config/*.json")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
        (f"share/{PACKAGE}/urdf", glob("urdf/*.urdf")),
        (f"share/{PACKAGE}/bags", glob("bags/**/*", recursive=True)),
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
        ],
    },
)
