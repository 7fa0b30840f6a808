"""Shared test helpers: isolated Zenoh meshes on loopback, real `argus` processes, zenohd."""

from __future__ import annotations

import collections
import contextlib
import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def mesh_env(port: int | None = None, **extra: str) -> dict[str, str]:
    """Environment for a process that joins a private loopback mesh (one per test)."""
    port = port or free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("ARGUS_ZENOH")}
    env["ARGUS_ZENOH_MESH_PORT"] = str(port)
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra)
    return env


def argus_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "services.cli", *args]


class Proc:
    """A real child process whose stdout/stderr lines are collected on threads."""

    def __init__(self, argv: list[str], env: dict[str, str], cwd: Path = REPO) -> None:
        self.argv = argv
        self.popen = subprocess.Popen(
            argv, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1
        )
        self.out: list[str] = []
        self.err: list[str] = []
        self._threads = [
            threading.Thread(target=self._pump, args=(self.popen.stdout, self.out), daemon=True),
            threading.Thread(target=self._pump, args=(self.popen.stderr, self.err), daemon=True),
        ]
        for t in self._threads:
            t.start()

    @staticmethod
    def _pump(stream: Any, sink: list[str]) -> None:
        for line in stream:
            sink.append(line.rstrip("\n"))

    def wait_for(self, pred: Callable[[list[str]], bool], timeout: float = 20.0, stream: str = "out") -> bool:
        sink = self.out if stream == "out" else self.err
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if pred(sink):
                return True
            if self.popen.poll() is not None:
                time.sleep(0.2)
                return pred(sink)
            time.sleep(0.05)
        return False

    def json_lines(self) -> list[dict[str, Any]]:
        out = []
        for line in list(self.out):
            with contextlib.suppress(json.JSONDecodeError):
                out.append(json.loads(line))
        return out

    def stop(self, sig: int = 2, timeout: float = 10.0) -> int:
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        for t in self._threads:
            t.join(timeout=2)
        return self.popen.returncode

    def kill(self) -> None:
        if self.popen.poll() is None:
            self.popen.kill()
            self.popen.wait()

    def diagnostics(self) -> str:
        return "\n".join(["--- stdout", *self.out[-40:], "--- stderr", *self.err[-40:]])


def run(argv: list[str], env: dict[str, str], timeout: float = 60.0, **kw: Any) -> subprocess.CompletedProcess:
    return subprocess.run(argv, env=env, cwd=REPO, capture_output=True, text=True, timeout=timeout, **kw)


def zenohd_path() -> str | None:
    found = shutil.which("zenohd")
    if found:
        return found
    candidate = Path.home() / ".cargo" / "bin" / "zenohd"
    return str(candidate) if candidate.exists() else None


@contextlib.contextmanager
def zenohd_router(port: int | None = None, config: str | None = None) -> Iterator[str]:
    """Start a real zenohd on loopback (cwd = repo); yields its endpoint `tcp/127.0.0.1:PORT`."""
    exe = zenohd_path()
    if exe is None:
        raise RuntimeError("zenohd not installed")
    port = port or free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    argv = [exe, "--no-multicast-scouting", "-l", endpoint]
    argv += ["-c", config] if config else ["--cfg", "plugins_loading/enabled:false"]
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    with serving(proc, port, endpoint, tail=OutputTail(proc)):
        yield endpoint


@contextlib.contextmanager
def argus_router(config: str | None = None) -> Iterator[str]:
    """Start `argus router` (zenoh-python in router mode) on loopback; yields its endpoint."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    argv = argus_cmd("router", "--listen", endpoint, *(["--config", config] if config else []))
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    with serving(proc, port, endpoint, tail=OutputTail(proc)):
        yield endpoint


class OutputTail:
    """Reads a child's piped output as it comes, keeping its last `keep` lines. A pipe nobody
    reads fills at 64 KiB and the child then blocks on its next write: zenohd logs a WARN per
    late query reply ("Route reply: Query not found!"), and the soak's router (--mode router)
    wedged that way ~20 s into its run, silently, with every client's link stalled."""

    def __init__(self, proc: subprocess.Popen, keep: int = 200) -> None:
        assert proc.stdout is not None
        self.lines: collections.deque[str] = collections.deque(maxlen=keep)
        self._thread = threading.Thread(target=self._pump, args=(proc.stdout,), daemon=True)
        self._thread.start()

    def _pump(self, stream: Any) -> None:
        for line in stream:
            self.lines.append(line)

    def text(self, wait: float = 5.0) -> str:
        """What the child said last (after its exit: all of its tail, once read)."""
        self._thread.join(timeout=wait)
        return "".join(self.lines)


@contextlib.contextmanager
def serving(proc: subprocess.Popen, port: int, endpoint: str,
            tail: OutputTail | None = None) -> Iterator[str]:
    """Wait until a router process accepts TCP on `port`; stop it on exit. `tail`: the reader
    of the router's piped output, whose last lines are told when it exits early."""
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port), timeout=0.2):
                break
            if proc.poll() is not None:
                said = tail.text() if tail else (proc.stdout.read() if proc.stdout else "")
                raise RuntimeError(f"router exited: {said}")
            time.sleep(0.1)
        yield endpoint
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()


def wait_until(pred: Callable[[], Any], timeout: float = 30.0, what: str = "condition",
               diag: Callable[[], str] | None = None, every: float = 0.05) -> None:
    """Poll `pred` every `every` s until it holds; fail naming `what` after `timeout` s, with
    `diag()` (what the processes said) below it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(every)
    raise AssertionError(f"timed out waiting for {what}" + (f"\n{diag()}" if diag is not None else ""))


def put_samples(session: Any, samples: list[tuple[str, str, dict]]) -> None:
    """Put crafted `(schema, key, payload)` samples in order, one publisher per key, with
    CongestionControl.BLOCK (never dropped at the publisher on a loaded host)."""
    import zenoh

    from services.common import codec

    pubs: dict[str, Any] = {}
    for schema, key, payload in samples:
        pub = pubs.get(key) or pubs.setdefault(
            key, session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK))
        data, enc = codec.encode(schema, payload)
        pub.put(data, encoding=enc)
    for pub in pubs.values():
        pub.undeclare()
