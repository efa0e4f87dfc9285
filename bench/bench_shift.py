"""Soak: a 30-charge synthetic shift (about 2.5 h of crane time) through the DDS graph.

Makes the shift with the seeded generator (each charge lifted onto the hooks, poured, tilted
back and set down, a splice every fifth charge), then in this run:
  - ``ladle-twin replay SHIFT --offline --json`` (the offline pipeline, every charge)
  - ``ladle-twin replay SHIFT --fast --json --time-step STEP`` (four node processes + player,
    angle mode), sampling each node process's RSS once a second
and prints the wall time, the real-time factor, the ratio to the offline pipeline, each charge's
errors against the offline ones, and each node's RSS at the start and the end of the shift.
Target (issue 14): the whole shift in <= 5 minutes (>= 30x real time), RSS growth small and
bounded (nothing kept per sample forever).

    python bench/bench_shift.py [--charges N] [--time-step S] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from ladle_twin_ros.core.plant import load_plant
from ladle_twin_ros.offline.synthetic import ChargeSpec, ShiftSpec, write_shift
from ladle_twin_ros.topics import TWIN_NODES

CLI = [sys.executable, "-m", "ladle_twin_ros.cli"]


def soak_shift(charges: int) -> ShiftSpec:
    """``charges`` charges of about 300 s each: c 0.25-0.40, HM 318-336 t, each tilted back and set
    down with 20 s of empty hooks after it, but every fifth, which the next ladle follows at once."""
    specs: list[ChargeSpec] = []
    gaps: list[float] = []
    for k in range(charges):
        spliced = k % 5 == 4 and k < charges - 1
        c = 0.25 + 0.05 * (k % 4)
        mass = 318000.0 + 2000.0 * (k % 10)
        knots: tuple[float, ...]
        degs: tuple[float, ...]
        if spliced:
            knots, degs = (0, 10, 40, 280), (0, 0, 19, 89)
        else:
            knots, degs = (0, 10, 40, 250, 270, 280), (0, 0, 19, 88, 0, 0)
        after_splice = k > 0 and gaps[-1] == 0.0
        specs.append(ChargeSpec(f"soak_{k + 1}", 1000 + k, c, mass, knots, degs,
                                lift_s=0.0 if after_splice else 4.0, set_down_s=0.0 if spliced else 4.0))
        gaps.append(0.0 if spliced else 20.0)
    return ShiftSpec("soak_shift", 999, tuple(specs), tuple(gaps))


def _rss_kib(pid: int) -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _cpu_s(pid: int) -> float | None:
    """User + system CPU time of ``pid`` so far, s."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _node_pids(parent: int) -> dict[str, int]:
    """The twin's node processes started by ``parent`` (the replay command), by node name."""
    found = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            stat = (proc / "stat").read_text()
            cmdline = (proc / "cmdline").read_bytes().decode(errors="replace").split("\0")
        except OSError:
            continue
        ppid = int(stat.rpartition(")")[2].split()[1])
        for name in TWIN_NODES:
            if ppid == parent and f"ladle_twin_ros.nodes.{name}" in cmdline:
                found[name] = int(proc.name)
    return found


class RssSampler(threading.Thread):
    """Each node's RSS (KiB) once a second while the replay runs, and each process's CPU time
    (the player's too: the replay command itself)."""

    def __init__(self, parent: int) -> None:
        super().__init__(daemon=True)
        self.parent = parent
        self.samples: dict[str, list[tuple[float, int]]] = {}
        self.cpu: dict[str, float] = {}
        self.stop = threading.Event()

    def run(self) -> None:
        t0 = time.monotonic()
        while not self.stop.wait(1.0):
            for name, pid in {**_node_pids(self.parent), "player": self.parent}.items():
                rss, cpu = _rss_kib(pid), _cpu_s(pid)
                if rss is not None and name != "player":
                    self.samples.setdefault(name, []).append((time.monotonic() - t0, rss))
                if cpu is not None:
                    self.cpu[name] = cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--charges", type=int, default=30)
    parser.add_argument("--time-step", type=float, default=0.005,
                        help="the crane model's step for the soak (docs/performance.md: 5 ms)")
    parser.add_argument("--keep", help="write the shift bag here and keep it")
    args = parser.parse_args()
    folder = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_shift_"))
    spec = soak_shift(args.charges)
    bag = folder / spec.name
    if not bag.exists():
        start = time.perf_counter()
        write_shift(spec, load_plant(), folder)
        print(f"made {bag} ({args.charges} charges) in {time.perf_counter() - start:.0f} s")
    truth = json.loads((folder / f"{spec.name}.truth.json").read_text())["charges"]
    crane_time = truth[-1]["set_down_end_s"] + spec.hooks_only_s[-1]

    start = time.perf_counter()
    offline = subprocess.run([*CLI, "replay", str(bag), "--offline", "--json"], capture_output=True, text=True,
                             check=False)
    t_offline = time.perf_counter() - start
    if offline.returncode != 0:
        raise SystemExit(f"offline replay failed: {offline.stderr}")
    off_rows = json.loads(offline.stdout)["charges"]

    start = time.perf_counter()
    proc = subprocess.Popen([*CLI, "replay", str(bag), "--fast", "--json", "--time-step", str(args.time_step)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    sampler = RssSampler(proc.pid)
    sampler.start()
    stdout, stderr = proc.communicate()
    t_dds = time.perf_counter() - start
    sampler.stop.set()
    if proc.returncode != 0:
        raise SystemExit(f"DDS replay failed ({proc.returncode}): {stderr[-3000:]}")
    dds_rows = json.loads(stdout)["charges"]

    print(f"shift: {len(truth)} charges, {crane_time:.0f} s of crane time ({crane_time / 3600:.2f} h)")
    print(f"DDS graph --fast, angle mode, {args.time_step * 1e3:g} ms crane step (incl. start-up): "
          f"{t_dds:.0f} s wall = {crane_time / t_dds:.1f}x real time (target >= 30x, <= 300 s)")
    print(f"offline --json (every charge, its optimum c too): {t_offline:.0f} s wall = "
          f"{crane_time / t_offline:.0f}x real time; DDS / offline = {t_dds / t_offline:.1f}")
    print(f"charges found: offline {len(off_rows)}, DDS {len(dds_rows)} (of {len(truth)}), "
          f"summarized by the graph: {sum(r.get('summary') == 'twin/charges' for r in dds_rows)}")
    worst = 0.0
    for off, dds, true in zip(off_rows, dds_rows, truth, strict=False):
        diff = abs(dds["error_percent"] - off["error_percent"])
        worst = max(worst, diff)
        print(f"  charge {dds['charge_id']:2d} (true c {true['true_c']:.2f}): error % DDS "
              f"{dds['error_percent']:.3f} offline {off['error_percent']:.3f} (diff {diff:.4f}), optimum c "
              f"DDS {dds['optimum_c']:.3f} offline {off['optimum_c']:.3f}")
    print(f"worst per-charge error difference DDS vs offline: {worst:.4f} % (target <= 0.05)")
    cpu = sampler.cpu
    print(f"CPU time (s, to the last second sampled): {', '.join(f'{k} {v:.0f}' for k, v in cpu.items())}; "
          f"all {sum(cpu.values()):.0f} s = {sum(cpu.values()) / t_dds:.2f} of the {os.cpu_count()} cores")
    for name in TWIN_NODES:
        got = sampler.samples.get(name, [])
        if len(got) < 2:
            print(f"  {name}: RSS not sampled")
            continue
        early = got[min(10, len(got) - 1)][1]  # once started up (10 s in)
        quarter = got[len(got) // 4][1]  # a few charges in: what a first summary loads is loaded
        peak = max(r for _, r in got)
        print(f"  {name}: RSS {early / 1024:.0f} MiB at 10 s, {quarter / 1024:.0f} MiB at a quarter of "
              f"the run, {got[-1][1] / 1024:.0f} MiB at the end ({(got[-1][1] - quarter) / 1024:+.0f} MiB "
              f"in the last three quarters), peak {peak / 1024:.0f} MiB")


if __name__ == "__main__":
    main()
