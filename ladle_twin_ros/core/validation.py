"""Input checks shared by the core: every public function names the bad parameter."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any


class InputError(ValueError):
    """Bad input: a config, a bag's content, a parameter or an argument, said in one line (the
    CLI's exit 2). Every check of this project raises it; any other ValueError is a bug."""


def finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{name} must be finite, got {value!r}")
    return v


def finite_or_none(value: float) -> float | None:
    """``value``, or None where it is NaN or infinite (JSON has no NaN)."""
    return value if math.isfinite(value) else None


def positive(name: str, value: float) -> float:
    v = finite(name, value)
    if v <= 0.0:
        raise InputError(f"{name} must be > 0, got {value!r}")
    return v


def non_negative(name: str, value: float) -> float:
    v = finite(name, value)
    if v < 0.0:
        raise InputError(f"{name} must be >= 0, got {value!r}")
    return v


def in_range(name: str, value: float, low: float, high: float) -> float:
    v = finite(name, value)
    if not low <= v <= high:
        raise InputError(f"{name} must be in [{low:g}, {high:g}], got {value!r}")
    return v


def flow_coefficient(name: str, value: float) -> float:
    """The flow resistance coefficient c lies in (0, 1] (paper Sect. 4)."""
    v = finite(name, value)
    if not 0.0 < v <= 1.0:
        raise InputError(f"{name} (flow resistance coefficient c) must be in (0, 1], got {value!r}")
    return v


def yaml_mapping(path: Path, what: str) -> dict[str, Any]:
    """The YAML mapping in ``path``; ValueError in one line when it is none (FileNotFoundError
    when it is missing)."""
    import yaml  # noqa: PLC0415 - only the config loaders need it

    try:
        tree = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: {what} is not UTF-8 text ({exc.reason})") from exc
    except yaml.YAMLError as exc:
        raise InputError(f"{path}: {what} is not valid YAML ({' '.join(str(exc).split())})") from exc
    if not isinstance(tree, dict):
        raise InputError(f"{path}: {what} must be a YAML mapping, got {type(tree).__name__}")
    return tree
