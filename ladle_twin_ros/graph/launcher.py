"""Start the twin's nodes as separate OS processes (``--ros-args``), restart the ones that die,
stop them all cleanly. The PyPI ROS wheels have no ``ros2 launch``; this is its stand-in. The
processes are forked from a server that imported the nodes once (:mod:`.forkserver`)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from ladle_twin_ros.graph.forkserver import ForkedNode, ForkServer
from ladle_twin_ros.nodes import CONFIG_ERROR_ENV, EXIT_CONFIG, LAUNCHER_PID_ENV, RESTARTED_ENV
from ladle_twin_ros.topics import TWIN_NODES

NODES = TWIN_NODES  # started by default
MAX_RESTARTS = 5  # in a row: a node that ran HEALTHY_RUN s before dying starts a new count
HEALTHY_RUN = 60.0  # s
BACKOFF_FIRST, BACKOFF_MAX = 0.5, 10.0  # s before a restart, doubling with each one in a row
STATE_PREFIX = "ladle_twin_state_"  # + the launcher's PID + "_": its nodes' checkpoints, in the temp dir
STATE_ORPHAN_AGE = 3600.0  # s unchanged before a dead launcher's state dir is removed


def remove_orphaned_state(temp_dir: Path, now: float) -> list[Path]:
    """Remove the state dirs of launchers that died without stopping (SIGKILL, a power cut) and
    that nothing has written to for STATE_ORPHAN_AGE s; returns them. The age spares a live
    launcher whose PID this process cannot see (another PID namespace sharing the temp dir)."""
    removed = []
    for folder in temp_dir.glob(f"{STATE_PREFIX}*_*"):
        pid = folder.name[len(STATE_PREFIX):].split("_", 1)[0]
        if not pid.isdigit() or _alive(int(pid)):
            continue
        try:
            if now - folder.stat().st_mtime < STATE_ORPHAN_AGE:
                continue
        except OSError:
            continue  # removed meanwhile
        shutil.rmtree(folder, ignore_errors=True)
        removed.append(folder)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return True


@dataclass
class NodeProcess:
    name: str
    argv: list[str]  # the module, then its arguments
    process: ForkedNode | None = None
    restarts: int = 0  # in a row (see MAX_RESTARTS)
    exits: list[int] = field(default_factory=list)
    started: float = 0.0  # monotonic time of the last start
    due: float | None = None  # monotonic time of a pending restart


class Launcher:
    def __init__(
        self,
        params_file: Path,
        namespace: str = "",
        use_sim_time: bool = False,
        overrides: dict[str, dict[str, str]] | None = None,
        nodes: tuple[str, ...] = NODES,
        log_dir: Path | None = None,
        backoff_first: float = BACKOFF_FIRST,
    ) -> None:
        self.log_dir = log_dir
        self.backoff_first = backoff_first
        # the nodes' checkpoints for this run only: a node restarted by this launcher resumes
        # from its previous process's state, never from another run's
        remove_orphaned_state(Path(tempfile.gettempdir()), time.time())
        self.state_dir = Path(tempfile.mkdtemp(prefix=f"{STATE_PREFIX}{os.getpid()}_"))
        self.restarts = 0  # restarts done, over all nodes and the whole run
        self.failed: dict[str, str] = {}  # nodes given up on -> why
        self.misconfigured = False  # one of them cannot run with its configuration
        self.nodes: dict[str, NodeProcess] = {}
        self.namespace = namespace
        self._server: ForkServer | None = None
        for name in nodes:
            argv = [f"ladle_twin_ros.nodes.{name}", "--ros-args",
                    "--params-file", str(params_file), "-p", f"use_sim_time:={str(use_sim_time).lower()}",
                    "-p", f"state_dir:={self.state_dir}"]
            for key, value in (overrides or {}).get(name, {}).items():
                argv += ["-p", f"{key}:={value}"]
            if namespace:
                argv += ["-r", f"__ns:={namespace}"]
            self.nodes[name] = NodeProcess(name, argv)

    def _spawn(self, node: NodeProcess) -> None:
        log = None
        if self.log_dir is not None:
            self.log_dir.mkdir(parents=True, exist_ok=True)
            log = str(self.log_dir / f"{node.name}.log")
        if self._server is not None and self._server.gone:  # killed: its nodes went with it
            self._server.close()
            self._server = None
        if self._server is None:
            title = f"ladle-twin forkserver of launcher {os.getpid()}"
            if self.namespace:  # found by the same ``pgrep -f __ns:=...`` as its nodes
                title += f" -r __ns:={self.namespace}"
            self._server = ForkServer([n.argv[0] for n in self.nodes.values()], title)
        node.started, node.due = time.monotonic(), None
        # the launcher's PID for the node is the server's: the node's parent, which dies with it
        node.process = self._server.spawn(node.argv, {
            **os.environ, LAUNCHER_PID_ENV: str(self._server.pid), RESTARTED_ENV: "1" if node.exits else "0",
            CONFIG_ERROR_ENV: str(self._config_error_file(node))}, log)

    def _config_error_file(self, node: NodeProcess) -> Path:
        return self.state_dir / f"{node.name}.config_error"

    def start(self) -> None:
        for node in self.nodes.values():
            self._spawn(node)

    def poll(self) -> list[str]:
        """Restart nodes that died, after a back-off that doubles with each restart in a row;
        give up on a node after MAX_RESTARTS in a row (it is then listed in ``failed``).
        Returns messages about what happened."""
        events = []
        now = time.monotonic()
        for node in self.nodes.values():
            if node.name in self.failed:
                continue
            if node.due is not None:
                if now >= node.due:
                    self.restarts += 1
                    self._spawn(node)
                continue
            if node.process is None or (code := node.process.poll()) is None:
                continue
            node.exits.append(code)
            if code == EXIT_CONFIG:  # no restart would help
                why = self._config_error_file(node)
                reason = why.read_text() if why.is_file() else "cannot run with its configuration"
                self.failed[node.name] = f"{node.name}: {reason}"
                self.misconfigured = True
                events.append(self.failed[node.name])
                continue
            if now - node.started >= HEALTHY_RUN:
                node.restarts = 0
            if node.restarts >= MAX_RESTARTS:
                reason = f"{node.name}: exited ({code}) {MAX_RESTARTS + 1} times in a row; not restarting"
                self.failed[node.name] = reason
                events.append(reason)
                continue
            delay = min(self.backoff_first * 2 ** node.restarts, BACKOFF_MAX)
            node.restarts += 1
            node.due = now + delay
            events.append(f"{node.name} exited with {code}; restarting in {delay:.1f} s (#{node.restarts})")
        return events

    def stop(self, timeout: float = 10.0) -> None:
        procs = [n.process for n in self.nodes.values() if n.process is not None and n.process.poll() is None]
        for proc in procs:
            # SIGTERM, not SIGINT: a node still importing ends without a KeyboardInterrupt
            # traceback; a running one gets ExternalShutdownException in spin and stops cleanly
            proc.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + timeout
        for proc in procs:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=5)
        if self._server is not None:
            self._server.close()
            self._server = None
        shutil.rmtree(self.state_dir, ignore_errors=True)

    def __enter__(self) -> Launcher:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
