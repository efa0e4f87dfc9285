"""Where the package's shipped files (config, bags, URDF, message definitions) are.

Three layouts are supported: a source checkout or editable install (files beside
the package), a colcon/ament install (the ament index), and a pip install into a
venv (``<prefix>/share/<package>``).
"""

from __future__ import annotations

import sys
from pathlib import Path

PACKAGE = "ladle_twin_ros"
MSG_PACKAGE = "ladle_twin_msgs"
_SOURCE_ROOT = Path(__file__).resolve().parent.parent


def _ament_share(package: str) -> Path | None:
    try:
        from ament_index_python.packages import (  # noqa: PLC0415 - optional dependency
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(package))
    except (PackageNotFoundError, ValueError, LookupError, OSError):
        return None


def share_dir() -> Path:
    """The folder holding ``config/``, ``bags/``, ``urdf/`` and ``launch/``."""
    if (_SOURCE_ROOT / "config" / "reference_plant.yaml").is_file():
        return _SOURCE_ROOT
    for candidate in (_ament_share(PACKAGE), Path(sys.prefix) / "share" / PACKAGE):
        if candidate is not None and (candidate / "config").is_dir():
            return candidate
    raise FileNotFoundError(
        f"cannot find the {PACKAGE} share folder (config/, bags/): not beside the source, "
        "not in the ament index, not in sys.prefix/share"
    )


def config_path(name: str) -> Path:
    return share_dir() / "config" / name


def bag_path(name: str) -> Path:
    return share_dir() / "bags" / name


def msg_dir() -> Path:
    """The ``.msg`` files of ladle_twin_msgs, preferring the installed (built) copy."""
    candidates = [
        _ament_share(MSG_PACKAGE),
        Path(sys.prefix) / "share" / MSG_PACKAGE,
    ]
    for candidate in candidates:
        if candidate is not None and (candidate / "msg" / "HoistCommand.msg").is_file():
            return candidate / "msg"
    source = _SOURCE_ROOT / "msg_defs" / "msg"
    if (source / "HoistCommand.msg").is_file():
        return source
    raise FileNotFoundError(f"cannot find the .msg files of {MSG_PACKAGE}")
