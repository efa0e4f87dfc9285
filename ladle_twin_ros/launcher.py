"""Start the twin's nodes as separate OS processes (``--ros-args``), restart the ones that die,
stop them all cleanly. The PyPI ROS wheels have no ``ros2 launch``; this is its stand-in."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

NODES = ("crane_model_node", "friction_node", "flow_node", "comparator_node")
MAX_RESTARTS = 5
LAUNCHER_PID_ENV = "LADLE_TWIN_LAUNCHER_PID"  # a node that sees it stops when that process dies


@dataclass
class NodeProcess:
    name: str
    argv: list[str]
    process: subprocess.Popen[bytes] | None = None
    restarts: int = 0
    exits: list[int] = field(default_factory=list)


class Launcher:
    def __init__(
        self,
        params_file: Path,
        namespace: str = "",
        use_sim_time: bool = False,
        overrides: dict[str, dict[str, str]] | None = None,
        nodes: tuple[str, ...] = NODES,
        log_dir: Path | None = None,
    ) -> None:
        self.log_dir = log_dir
        self.nodes: dict[str, NodeProcess] = {}
        for name in nodes:
            argv = [sys.executable, "-m", f"ladle_twin_ros.nodes.{name}", "--ros-args",
                    "--params-file", str(params_file), "-p", f"use_sim_time:={str(use_sim_time).lower()}"]
            for key, value in (overrides or {}).get(name, {}).items():
                argv += ["-p", f"{key}:={value}"]
            if namespace:
                argv += ["-r", f"__ns:={namespace}"]
            self.nodes[name] = NodeProcess(name, argv)

    def _spawn(self, node: NodeProcess) -> None:
        out = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            out = (self.log_dir / f"{node.name}.log").open("ab")
        # own process group: a Ctrl-C in the terminal reaches the launcher, which stops the nodes
        node.process = subprocess.Popen(node.argv, stdout=out, stderr=subprocess.STDOUT if out else None,
                                        start_new_session=True,
                                        env={**os.environ, LAUNCHER_PID_ENV: str(os.getpid())})

    def start(self) -> None:
        for node in self.nodes.values():
            self._spawn(node)

    def poll(self) -> list[str]:
        """Restart nodes that died; return messages about what happened."""
        events = []
        for node in self.nodes.values():
            if node.process is None or node.process.poll() is None:
                continue
            code = node.process.returncode
            node.exits.append(code)
            if node.restarts >= MAX_RESTARTS:
                if node.restarts == MAX_RESTARTS:
                    events.append(f"{node.name} exited ({code}) {MAX_RESTARTS} times: not restarting")
                    node.restarts += 1
                continue
            node.restarts += 1
            events.append(f"{node.name} exited with {code}; restarting (#{node.restarts})")
            self._spawn(node)
        return events

    @property
    def restarts(self) -> int:
        """Restarts done so far, over all nodes."""
        return sum(min(n.restarts, MAX_RESTARTS) for n in self.nodes.values())

    def stop(self, timeout: float = 10.0) -> None:
        procs = [n.process for n in self.nodes.values() if n.process is not None and n.process.poll() is None]
        for proc in procs:
            proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + timeout
        for proc in procs:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)

    def __enter__(self) -> Launcher:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
