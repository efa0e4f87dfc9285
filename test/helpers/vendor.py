"""Where the third-party sources for tests are (the launch system's jazzy sources, rosdistro's
rosdep files: ../shared/vendor/README.md): ``$LADLE_TWIN_VENDOR``, else a ``shared/vendor``
folder beside the checkout or one of its parents; None when there is none (the tests skip,
saying why)."""

from __future__ import annotations

import os
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def vendor_dir() -> Path | None:
    given = os.environ.get("LADLE_TWIN_VENDOR")
    if given:
        return Path(given) if Path(given).is_dir() else None
    for parent in ROOT.parents:
        if (parent / "shared" / "vendor" / "README.md").is_file():
            return parent / "shared" / "vendor"
    return None


NO_VENDOR = ("no third-party sources for tests (set LADLE_TWIN_VENDOR, or a shared/vendor folder beside the "
             "checkout: the upstream launch sources and rosdistro's rosdep files)")
