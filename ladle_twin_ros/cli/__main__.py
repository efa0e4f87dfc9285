"""``python -m ladle_twin_ros.cli``."""

from ladle_twin_ros.cli import main

raise SystemExit(main())
