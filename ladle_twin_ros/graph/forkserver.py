"""Fork the launcher's nodes from one process that has already imported them.

Each node process paid its own Python start-up (rclpy, the messages, numpy, its core: 0.4 s of
CPU of a node's 0.55 s to come up), every graph and every restart. The launcher starts this
server once, with its nodes' modules imported and nothing else started (no rclpy context, no DDS
participant: only LTTng-UST's listener threads run, and a fork leaves them behind harmlessly),
and asks it for each node. A forked node is the process ``python -m module args`` would be: its
own session, environment, argv and process title (``ps`` and ``pgrep -f`` show which node it
is), log, exit status; only its start is shared.

The server reads one JSON request per line on stdin (``argv``: the module and its arguments,
``env``, ``log``: a file for stdout and stderr, or null to inherit them) and writes on ``fd``
``pid <pid>`` for each fork and ``exit <pid> <returncode>`` for each node reaped (a signal's
death as ``-signum``, as :mod:`subprocess` reports it). It stops when its stdin closes, and dies
with the launcher (SIGTERM by ``PR_SET_PDEATHSIG``), its nodes with it (theirs).
"""

from __future__ import annotations

import atexit
import contextlib
import gc
import importlib
import json
import os
import runpy
import select
import signal
import subprocess
import sys
import time
import traceback
from typing import NoReturn

import setproctitle

from ladle_twin_ros.nodes import die_with

SERVER_START = 30.0  # s the server may take to import the nodes and fork the first


def _exit_code(exc: SystemExit) -> int:
    """What the interpreter makes of ``SystemExit(code)``."""
    if exc.code is None:
        return 0
    if isinstance(exc.code, int):
        return exc.code
    print(exc.code, file=sys.stderr)
    return 1


def _run_child(server: int, argv: list[str], env: dict[str, str], log: str | None,
               fds: tuple[int, ...]) -> NoReturn:
    code = 1
    try:
        die_with(server, sys.argv[0])
        os.setsid()  # own session: a Ctrl-C in the terminal reaches the launcher only
        signal.set_wakeup_fd(-1)
        signal.signal(signal.SIGCHLD, signal.SIG_DFL)
        for fd in fds:
            os.close(fd)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.close(null)
        if log is not None:
            out = os.open(log, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
            os.dup2(out, 1)
            os.dup2(out, 2)
            os.close(out)
        os.environ.clear()
        os.environ.update(env)
        module, *args = argv
        setproctitle.setproctitle(" ".join([sys.executable, "-m", module, *args]))
        sys.argv = [module, *args]  # runpy puts the module's file first, as ``-m`` does
        # run afresh as __main__ over the imports it shares, as ``-m`` runs it: not beside its
        # imported copy (runpy warns of that)
        sys.modules.pop(module, None)
        runpy.run_module(module, run_name="__main__", alter_sys=True)
        code = 0
    except SystemExit as exc:
        code = _exit_code(exc)
    except KeyboardInterrupt:
        code = 128 + signal.SIGINT
    except BaseException:
        traceback.print_exc()
    finally:
        with contextlib.suppress(BaseException):
            atexit._run_exitfuncs()
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(code)


def serve(modules: list[str], replies: int) -> None:
    for module in modules:
        # a module that cannot be imported fails in its child, with the message ``-m`` gives
        with contextlib.suppress(ImportError):
            importlib.import_module(module)
    gc.freeze()  # the children share these pages: the collector should not touch them
    server = os.getpid()
    wake_r, wake_w = os.pipe()
    os.set_blocking(wake_w, False)
    signal.set_wakeup_fd(wake_w)
    signal.signal(signal.SIGCHLD, lambda _sig, _frame: None)
    children: set[int] = set()
    pending = b""
    open_ = True
    while open_ or children:
        ready, _, _ = select.select([0, wake_r] if open_ else [wake_r], [], [])
        if wake_r in ready:
            os.read(wake_r, 4096)
        if 0 in ready:
            data = os.read(0, 1 << 16)
            open_ = bool(data)  # closed: the launcher is done; reap what it stopped, then go
            *lines, pending = (pending + data).split(b"\n")
            for line in lines:
                request = json.loads(line)
                pid = os.fork()
                if pid == 0:
                    _run_child(server, request["argv"], request["env"], request["log"],
                               (replies, wake_r, wake_w))
                children.add(pid)
                os.write(replies, f"pid {pid}\n".encode())
        while children:
            pid, status = os.waitpid(-1, os.WNOHANG)
            if pid == 0:
                break
            children.discard(pid)
            os.write(replies, f"exit {pid} {os.waitstatus_to_exitcode(status)}\n".encode())


class ForkServer:
    """The launcher's end: start the server, fork nodes from it, learn how they ended."""

    def __init__(self, modules: list[str], title: str) -> None:
        replies, theirs = os.pipe()
        self._proc = subprocess.Popen(
            [sys.executable, "-m", __name__, str(os.getpid()), str(theirs), title, *modules],
            stdin=subprocess.PIPE, pass_fds=(theirs,), start_new_session=True)
        os.close(theirs)
        self._replies = replies
        self._pending = b""
        self._forked: list[int] = []
        self.exits: dict[int, int] = {}  # pid -> returncode of each node reaped
        self._spawned: set[int] = set()
        self.gone = False  # the server died: its nodes with it (PR_SET_PDEATHSIG)

    @property
    def pid(self) -> int:
        return self._proc.pid

    def spawn(self, argv: list[str], env: dict[str, str], log: str | None) -> ForkedNode:
        """Fork ``python -m argv[0] argv[1:]``; its PID once the server has forked it."""
        assert self._proc.stdin is not None
        try:
            self._proc.stdin.write(json.dumps({"argv": argv, "env": env, "log": log}).encode() + b"\n")
            self._proc.stdin.flush()
        except BrokenPipeError:
            self._lost()
        deadline = time.monotonic() + SERVER_START
        while not self._forked:
            if self.gone or time.monotonic() > deadline:
                raise OSError(f"the launcher's forkserver (pid {self._proc.pid}) forked no node")
            self.collect(max(0.0, deadline - time.monotonic()))
        pid = self._forked.pop(0)
        self._spawned.add(pid)
        return ForkedNode(self, pid)

    def collect(self, timeout: float = 0.0) -> None:
        """Read the server's replies, waiting up to ``timeout`` for the first."""
        ready, _, _ = select.select([self._replies], [], [], timeout)
        if not ready:
            return
        data = os.read(self._replies, 1 << 16)
        if not data:
            self._lost()
            return
        *lines, self._pending = (self._pending + data).split(b"\n")
        for line in lines:
            what, pid, *code = line.decode().split()
            if what == "pid":
                self._forked.append(int(pid))
            else:
                self.exits[int(pid)] = int(code[0])

    def _lost(self) -> None:
        if self.gone:
            return
        self.gone = True
        os.close(self._replies)
        self._replies = os.open(os.devnull, os.O_RDONLY)  # reads as closed from here on
        # those not reaped yet were killed by their PR_SET_PDEATHSIG (an exit read in the same
        # reply as its fork keeps its own code)
        for pid in self._spawned - self.exits.keys():
            self.exits[pid] = -signal.SIGTERM

    def close(self, timeout: float = 5.0) -> None:
        """Stop the server (after the launcher stopped its nodes)."""
        assert self._proc.stdin is not None
        with contextlib.suppress(OSError):
            self._proc.stdin.close()
        try:
            self._proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(timeout=5)
        os.close(self._replies)


class ForkedNode:
    """A forked node as :class:`subprocess.Popen` shows a process: ``pid``, ``returncode``,
    ``poll``, ``wait``, ``send_signal``, ``kill``."""

    def __init__(self, server: ForkServer, pid: int) -> None:
        self.server, self.pid = server, pid

    @property
    def returncode(self) -> int | None:
        return self.server.exits.get(self.pid)

    def poll(self) -> int | None:
        if self.returncode is None:
            self.server.collect()
        return self.returncode

    def wait(self, timeout: float) -> int:
        deadline = time.monotonic() + timeout
        while (code := self.poll()) is None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise subprocess.TimeoutExpired(str(self.pid), timeout)
            self.server.collect(left)
        return code

    def send_signal(self, signum: int) -> None:
        if self.poll() is None:
            os.kill(self.pid, signum)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


def main() -> None:
    launcher, replies, title, *modules = sys.argv[1:]
    die_with(int(launcher), sys.argv[0])
    setproctitle.setproctitle(title)
    serve(modules, int(replies))


if __name__ == "__main__":
    main()
