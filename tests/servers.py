"""Run a real server for tests and benchmarks: ``mvdesc serve`` in a subprocess on a random free port.

Test tooling, kept out of the service package: the tests import it as ``servers`` (``tests/`` is on
their path), the benchmarks, run from the repository root as modules, as ``tests.servers``."""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import time

import httpx


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def running_server(checkpoint, timeout: float = 120.0, **env: str):
    """Start ``mvdesc serve`` with ``MVDESC_*`` settings from ``env``; yields the base URL."""
    port = free_port()
    full_env = dict(os.environ)
    full_env.update({f"MVDESC_{k.upper()}": str(v) for k, v in env.items()})
    cmd = [sys.executable, "-m", "mvdesc.cli", "serve", "--host", "127.0.0.1", "--port", str(port),
           "--checkpoint", str(checkpoint), "--log-level", "warning"]
    proc = subprocess.Popen(cmd, env=full_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + timeout
        while True:
            if proc.poll() is not None:
                raise RuntimeError(f"server exited with {proc.returncode}:\n{proc.stdout.read()}")
            try:
                if httpx.get(url + "/readyz", timeout=2).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError("server did not become ready")
            time.sleep(0.2)
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
