"""Every command fed a family of generated bad bags and configs: exit 0 with a valid result, or
exit 2 with one line; never a traceback, never a hang past a deadline."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from helpers.corrupt import write_modified
from helpers.foreign_bag import write_foreign_copy

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.io.bag import BagWriter
from ladle_twin_ros.offline.synthetic import ChargeSpec, write_charge
from ladle_twin_ros.resources import config_path

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]
DEADLINE = 120.0  # s per command: past it, the command hangs
SPEC = ChargeSpec("fuzz_charge", 41, 0.3, 330000.0, (0, 5, 15, 50), (0, 0, 25, 88))
RESULT = re.compile(r"error % over the pour: (\S+)")
# lines a command may print on stderr besides its verdict: its warnings, the nodes' log lines
NOISE = ("warning: ", "pybullet build time", "[INFO]", "[WARN]", "launcher: ")


def _set(field: str, value: Callable[[Any], Any], topic: str) -> Callable[[str, Any], None]:
    def change(t: str, msg: Any) -> None:
        if t.endswith(topic):
            setattr(msg, field, value(getattr(msg, field)))
    return change


def _stamps(value: Callable[[int], int]) -> Callable[[str, Any], None]:
    def change(_t: str, msg: Any) -> None:
        msg.header.stamp.sec = value(msg.header.stamp.sec)
    return change


CHANGES: dict[str, Callable[[str, Any], None]] = {
    "cells_x1e6": _set("main_hoist_kg", lambda v: v * 1e6, "load_cells"),
    "cells_negative": _set("aux_hoist_kg", lambda v: -v, "load_cells"),
    "cells_nan": _set("main_hoist_kg", lambda v: math.nan, "load_cells"),
    "cells_inf": _set("aux_hoist_kg", lambda v: math.inf, "load_cells"),
    "angles_zero": _set("angle", lambda v: 0.0, "ladle_angle"),
    "angles_negative": _set("angle", lambda v: -v - 0.1, "ladle_angle"),
    "angles_1e9": _set("angle", lambda v: 1e9, "ladle_angle"),
    "angles_nan": _set("angle", lambda v: math.nan, "ladle_angle"),
    "rpm_huge": _set("aux_hoist_rpm", lambda v: 1e12, "hoist_cmd"),
    "stamps_zero": _stamps(lambda s: 0),
    "stamps_reversed": _stamps(lambda s: 10_000 - s),
    "stamps_far_future": _stamps(lambda s: 2_000_000_000 + s),
    "stamps_negative": _stamps(lambda s: -s - 1),
}


@pytest.fixture(scope="module")
def bad_bags(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("fuzz")
    good = write_charge(SPEC, load_plant(), folder)
    bags = {name: write_modified(good, folder / name, change) for name, change in CHANGES.items()}
    with BagWriter(folder / "empty"):
        pass
    bags["empty"] = folder / "empty"
    bags["one_message"] = write_foreign_copy(good, folder / "one.mcap", drop_topics=("crane/hoist_cmd",
                                                                                    "crane/ladle_angle"))
    data = (good / f"{good.name}.mcap").read_bytes()
    for fraction in (0.05, 0.5, 0.97):
        cut = folder / f"cut_{fraction}"
        cut.mkdir()
        (cut / f"cut_{fraction}.mcap").write_bytes(data[: int(len(data) * fraction)])
        bags[f"cut_{fraction}"] = cut
    (folder / "random.mcap").write_bytes(bytes((k * 7919) % 251 for k in range(5000)))
    bags["random_bytes"] = folder / "random.mcap"
    (folder / "zero.mcap").write_bytes(b"")
    bags["zero_length"] = folder / "zero.mcap"
    (folder / "empty_dir").mkdir()
    bags["empty_dir"] = folder / "empty_dir"
    bags["missing"] = folder / "does_not_exist"
    return bags


def _check(proc: subprocess.CompletedProcess[str], what: str) -> None:
    assert "Traceback" not in proc.stderr, f"{what}: {proc.stderr[-3000:]}"
    verdict = [line for line in proc.stderr.splitlines() if line and not line.startswith(NOISE)]
    if proc.returncode == 0:
        for value in RESULT.findall(proc.stdout):
            assert math.isfinite(float(value)) or value == "nan", f"{what}: {proc.stdout}"
        assert not verdict, f"{what}: exit 0 but {verdict}"
    else:
        assert proc.returncode == 2, f"{what}: exit {proc.returncode}: {proc.stdout[-500:]} {proc.stderr[-1500:]}"
        assert len(verdict) == 1 and verdict[0].startswith("error: "), f"{what}: {proc.stderr[-1500:]}"


def _run_batch(commands: list[list[str]]) -> list[subprocess.CompletedProcess[str]]:
    """Commands that end on their own (offline ones, and live ones refused before they start
    anything) in one process (helpers/cli_batch.py): each its own exit code and streams, as from
    a process of its own, without paying the imports each time."""
    batch = [sys.executable, str(Path(__file__).parents[1] / "helpers" / "cli_batch.py"), json.dumps(commands)]
    try:
        proc = subprocess.run(batch, capture_output=True, text=True, timeout=DEADLINE * len(commands), check=False)
    except subprocess.TimeoutExpired:
        pytest.fail(f"ladle-twin {commands} hung past {DEADLINE:.0f} s each")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return [subprocess.CompletedProcess(args, r["returncode"], r["stdout"], r["stderr"])
            for args, r in zip(commands, json.loads(proc.stdout), strict=True)]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    try:
        return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=DEADLINE, check=False)
    except subprocess.TimeoutExpired:
        pytest.fail(f"ladle-twin {' '.join(args)} hung past {DEADLINE:.0f} s")


BAD_BAG_FAMILIES = sorted([*CHANGES, "empty", "one_message", "cut_0.05", "cut_0.5", "cut_0.97", "random_bytes",
                           "zero_length", "empty_dir", "missing"])


@pytest.fixture(scope="module")
def offline_runs(bad_bags: dict[str, Path],
                 tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[subprocess.CompletedProcess[str]]]:
    """replay --offline, calibrate --json and report of every bad bag, in one process (the
    imports cost more than the commands)."""
    out = tmp_path_factory.mktemp("reports")
    commands = {family: [["replay", str(bad_bags[family]), "--offline"], ["calibrate", str(bad_bags[family]), "--json"],
                         ["report", str(bad_bags[family]), "--out", str(out / family)]]
                for family in BAD_BAG_FAMILIES}
    runs = iter(_run_batch([args for family in BAD_BAG_FAMILIES for args in commands[family]]))
    return {family: [next(runs) for _ in commands[family]] for family in BAD_BAG_FAMILIES}


@pytest.mark.parametrize("family", BAD_BAG_FAMILIES)
def test_bad_bags(offline_runs: dict[str, list[subprocess.CompletedProcess[str]]], family: str) -> None:
    for proc in offline_runs[family]:
        _check(proc, f"{family}: {proc.args[0]}")


@pytest.mark.parametrize("family", ["angles_1e9", "cells_negative", "empty", "cut_0.05", "random_bytes",
                                    "stamps_zero"])
def test_bad_bags_live(bad_bags: dict[str, Path], family: str) -> None:
    """The live commands refuse before starting nodes or a server (or replay to a valid end)."""
    bag = str(bad_bags[family])
    _check(_run("replay", bag, "--fast"), f"{family}: replay --fast")


BAD_YAML = {
    "empty": "",
    "a_list": "- 1\n- 2\n",
    "not_yaml": "a: [unclosed\n",
    "binary": "\x00\x01\x02",
}


@pytest.mark.parametrize("family", [*sorted(BAD_YAML), "plant_missing_key", "plant_wrong_type",
                                    "plant_negative"])
def test_bad_configs(tmp_path: Path, family: str) -> None:
    reference = config_path("reference_plant.yaml").read_text()
    text = {"plant_missing_key": reference.replace("hm_density", "hm_dens1ty"),
            "plant_wrong_type": reference.replace("hm_density: 6900.0", "hm_density: heavy"),
            "plant_negative": reference.replace("empty_mass: 138600.0", "empty_mass: -138600.0")}.get(family)
    path = tmp_path / "config.yaml"
    path.write_text(BAD_YAML.get(family, text or ""), encoding="utf-8")
    bag = str(Path(config_path("twin.yaml")).parents[1] / "bags" / "charge_1")
    commands = [["--plant", str(path), "replay", bag, "--offline"], ["--plant", str(path), "calibrate", bag],
                ["--plant", str(path), "replay", bag, "--fast"], ["replay", bag, "--fast", "--params", str(path)],
                ["--plant", str(path), "run"], ["plc-sim", bag, "--plc-config", str(path)]]
    for args, proc in zip(commands, _run_batch(commands), strict=True):
        _check(proc, f"{family}: {' '.join(args[:3])}")
        assert proc.returncode == 2, f"{family}: {args} accepted a bad config"
