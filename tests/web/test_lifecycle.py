"""The server's lifecycle: it frees its port on close and on SIGTERM, refuses a port in use
with a clear message, and warns when it listens beyond this machine."""

from __future__ import annotations

import logging
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from geomanip.cli import main
from geomanip.errors import ConfigError
from geomanip.web import ServerConfig, start_server
from geomanip.web.server import pick_free_port


def _listen(port: int) -> None:
    """Listen on ``port`` as a new server would (raises OSError when it is held)."""
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.bind(("127.0.0.1", port))
        s.listen(1)


def test_close_frees_the_port_and_a_new_server_can_take_it(tmp_path: Path) -> None:
    port = pick_free_port()
    handle = start_server(ServerConfig(port=port, runs_root=tmp_path))
    with pytest.raises(OSError):
        _listen(port)
    handle.close()
    handle.close()  # idempotent
    _listen(port)
    again = start_server(ServerConfig(port=port, runs_root=tmp_path))
    assert again.port == port
    again.close()


def test_a_port_in_use_is_a_clear_error(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        with pytest.raises(ConfigError, match=rf"port {port} .* in use.*--port"):
            start_server(ServerConfig(port=port, runs_root=tmp_path))


def test_listening_on_every_interface_is_logged(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    with caplog.at_level(logging.WARNING, logger="geomanip.web.server"):
        handle = start_server(ServerConfig(host="0.0.0.0", port=0, runs_root=tmp_path))
        handle.close()
    assert any("0.0.0.0" in r.getMessage() for r in caplog.records)


def test_model_flags_without_an_endpoint_are_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["serve", "--model", "some-model"]) == 2
    assert "--endpoint" in capsys.readouterr().err


def test_geomanip_serve_stops_on_sigterm_and_frees_the_port(tmp_path: Path) -> None:
    port = pick_free_port()
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.Popen(
        [sys.executable, "-m", "geomanip.cli", "serve", "--port", str(port), "--runs",
         str(tmp_path)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        deadline = time.monotonic() + 60
        while "geomanip agent at" not in line and time.monotonic() < deadline:
            assert proc.poll() is None, line
            line = proc.stdout.readline()
        assert f":{port}/" in line, line
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 0
        _listen(port)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
