"""The launcher's forkserver: a forked node is the process ``python -m module args`` would be
(argv, environment, title, session, log, exit status), and no node outlives the server."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from ladle_twin_ros.graph.forkserver import ForkServer

PROBE = '''
import json, os, signal, sys, time


def main() -> int:
    json.dump({"argv": sys.argv, "name": __name__, "env": os.environ.get("PROBE_VALUE"),
               "sid": os.getsid(0), "ppid": os.getppid()}, open(sys.argv[1], "w"))
    print("probe out"); print("probe err", file=sys.stderr)
    if sys.argv[2] == "wait":
        time.sleep(60)
    return int(sys.argv[2])


if __name__ == "__main__":  # as the nodes: the server imports the module, its child runs it
    raise SystemExit(main())
'''


@pytest.fixture
def server(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[ForkServer]:
    (tmp_path / "probe_mod.py").write_text(PROBE)
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    server = ForkServer(["probe_mod", "no_such_module_here"], "ladle-twin forkserver under test")
    yield server
    server.close()


def _until(predicate: object, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():  # type: ignore[operator]
        assert time.monotonic() < deadline, "deadline passed"
        time.sleep(0.02)


def test_a_forked_node_runs_as_python_dash_m_would(server: ForkServer, tmp_path: Path) -> None:
    seen, log = tmp_path / "seen.json", tmp_path / "probe.log"
    node = server.spawn(["probe_mod", str(seen), "3"], {**os.environ, "PROBE_VALUE": "42"}, str(log))
    assert node.wait(timeout=20) == 3
    probe = json.loads(seen.read_text())
    assert probe["name"] == "__main__" and probe["argv"][1:] == [str(seen), "3"]
    assert probe["argv"][0].endswith("probe_mod.py")
    assert probe["env"] == "42"  # its own environment, not the server's
    assert probe["sid"] == node.pid and probe["ppid"] == server.pid  # own session, the server's child
    assert log.read_text().split("\n")[:2] == ["probe out", "probe err"]


def test_its_title_names_the_module_and_its_arguments(server: ForkServer, tmp_path: Path) -> None:
    seen = tmp_path / "seen.json"
    node = server.spawn(["probe_mod", str(seen), "wait"], dict(os.environ), None)
    _until(seen.exists)
    cmdline = Path(f"/proc/{node.pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    assert f"-m probe_mod {seen} wait" in cmdline
    found = subprocess.run(["pgrep", "-f", f"probe_mod {seen}"], capture_output=True, text=True, check=False)
    assert found.stdout.split() == [str(node.pid)]
    with pytest.raises(subprocess.TimeoutExpired):
        node.wait(timeout=0.2)
    node.send_signal(signal.SIGTERM)
    assert node.wait(timeout=20) == -signal.SIGTERM  # as subprocess reports a death by signal


def test_a_module_that_does_not_import_exits_1_saying_why(server: ForkServer, tmp_path: Path) -> None:
    log = tmp_path / "missing.log"
    node = server.spawn(["no_such_module_here", "--ros-args"], dict(os.environ), str(log))
    assert node.wait(timeout=20) == 1
    assert "No module named no_such_module_here" in log.read_text()


def test_nodes_die_with_the_server_and_it_with_its_launcher(tmp_path: Path) -> None:
    """The server's launcher SIGKILLed: the server goes (PR_SET_PDEATHSIG), its node after it."""
    (tmp_path / "probe_mod.py").write_text(PROBE)
    seen = tmp_path / "seen.json"
    script = (f"import os, sys, time; sys.path.insert(0, {str(tmp_path)!r})\n"
              "from ladle_twin_ros.graph.forkserver import ForkServer\n"
              "s = ForkServer(['probe_mod'], 'forkserver of a doomed launcher')\n"
              # a log of its own: its "probe out" must not race the pids on this pipe
              f"n = s.spawn(['probe_mod', {str(seen)!r}, 'wait'], dict(os.environ), {str(tmp_path / 'p.log')!r})\n"
              "print(s.pid, n.pid, flush=True); time.sleep(60)\n")
    env = {**os.environ, "PYTHONPATH": f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    launcher = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env=env)
    assert launcher.stdout is not None
    server_pid, node_pid = map(int, launcher.stdout.readline().split())
    _until(seen.exists)
    launcher.kill()
    launcher.wait(timeout=10)

    def gone(pid: int) -> bool:
        try:
            return Path(f"/proc/{pid}/stat").read_text().split()[2] == "Z"
        except FileNotFoundError:
            return True

    _until(lambda: gone(server_pid) and gone(node_pid))


def test_a_dead_server_reports_its_nodes_gone(server: ForkServer, tmp_path: Path) -> None:
    seen = tmp_path / "seen.json"
    node = server.spawn(["probe_mod", str(seen), "wait"], dict(os.environ), None)
    _until(seen.exists)
    os.kill(server.pid, signal.SIGKILL)
    assert node.wait(timeout=20) == -signal.SIGTERM and server.gone
    with pytest.raises(OSError, match="forked no node"):
        server.spawn(["probe_mod", str(seen), "0"], dict(os.environ), None)
