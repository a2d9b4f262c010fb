"""`activepusher learn --labels remote` against a wrong, odd or absent robot, on 127.0.0.1: each
ends in one clear line, with no traceback, and a refusal found while checking the server comes
before --out is made. Also: a dataset collected again at the same path is another run on the
server (not a conflict), and one `learn` writes an --out at a time."""

from __future__ import annotations

import http.server
import json
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

LEARN = ["--model", "mlp", "--strategy", "random", "--seed", "0", "--rounds", "0", "--initial", "4",
         "--pool", "40", "--test", "15", "--epochs", "2"]
INFO = {"protocol": "activepusher-labeller/1", "executor": "x:Y", "object": None, "can_reset": False,
        "push_bounds": {"offset_max": 0.4, "distance_max": 0.3}}

ECHO = '''
class Echo:
    """Moves the object 1 cm along x from where the dataset recorded it."""

    def push(self, command):
        s = command.start_hint
        return (s.x, s.y, s.theta), (s.x + 0.01, s.y, s.theta)
'''


def learn(dataset: Path, out: Path, url: str, token: Path, *extra: str) -> tuple[int, list[str]]:
    """`learn` in this process: its exit status and its stderr lines."""
    import contextlib
    import io

    from orchestration.cli.main import main

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(["learn", "--data", str(dataset), *LEARN, "--labels", "remote", "--robot", url,
                   "--token-file", str(token), "--out", str(out), *extra])
    return rc, err.getvalue().strip().splitlines()


@pytest.fixture
def token(tmp_path: Path) -> Path:
    t = tmp_path / "token"
    t.write_text("k" * 43 + "\n")
    t.chmod(0o600)
    return t


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def fake() -> Iterator[Any]:
    """`fake(replies)`: an HTTP server on 127.0.0.1 answering each path with its JSON reply (200,
    or a (status, reply) pair), standing for a server that speaks something else than the protocol,
    or a robot server in one state."""
    servers: list[http.server.ThreadingHTTPServer] = []

    def start(replies: dict[str, Any]) -> str:
        class Handler(http.server.BaseHTTPRequestHandler):
            def _answer(self) -> None:
                length = int(self.headers.get("Content-Length") or 0)
                self.rfile.read(length)
                reply = replies[self.path]
                status, reply = reply if isinstance(reply, tuple) else (200, reply)
                body = json.dumps(reply).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)

            do_GET = do_POST = _answer

            def log_message(self, *args: Any) -> None:
                pass

        srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        threading.Thread(target=srv.serve_forever, daemon=True).start()
        servers.append(srv)
        return f"http://127.0.0.1:{srv.server_address[1]}"

    yield start
    for srv in servers:
        srv.shutdown()
        srv.server_close()


def test_a_web_server_that_is_not_a_labeller_is_one_line_before_out_is_made(dataset, tmp_path, token) -> None:
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "http.server", "--bind", "127.0.0.1", str(port)], cwd=tmp_path,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        while socket.socket().connect_ex(("127.0.0.1", port)) != 0:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        rc, lines = learn(dataset, tmp_path / "out", f"http://127.0.0.1:{port}", token)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    assert rc == 2 and len(lines) == 1, lines
    assert "GET /v1/info answered HTTP 404 outside the labeller protocol" in lines[0]
    assert "an `activepusher robot serve`?" in lines[0]
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("info, words", [
    ({}, ["answered no ServerInfo", "executor: Field required"]),
    ([1, 2], ["answered a JSON list, not an object"]),
    ({**INFO, "push_bounds": {"offset_max": -1, "distance_max": 0.3}}, ["push_bounds.offset_max", "greater than"]),
    ({**INFO, "push_bounds": {"offset_max": 0.4, "distance_max": "far"}}, ["push_bounds.distance_max"]),
], ids=["empty", "list", "negative-bound", "text-bound"])
def test_a_reply_outside_the_protocol_is_one_line(dataset, tmp_path, token, fake, info, words) -> None:
    rc, lines = learn(dataset, tmp_path / "out", fake({"/v1/info": info}), token)
    assert rc == 2 and len(lines) == 1, lines
    assert all(w in lines[0] for w in words), lines
    assert "Traceback" not in lines[0] and not (tmp_path / "out").exists()


def test_a_short_label_list_is_one_line(dataset, tmp_path, token, fake) -> None:
    url = fake({"/v1/info": INFO, "/v1/label": {"labels": [{"push_id": 0, "status": "ok"}]}})
    rc, lines = learn(dataset, tmp_path / "out", url, token)
    assert rc == 2 and len(lines) == 1 and "robot labeller answered [(0, 0)] for the pushes" in lines[0], lines


def test_an_unreachable_robot_is_given_up_after_the_stated_time(dataset, tmp_path, token) -> None:
    t0 = time.monotonic()
    rc, lines = learn(dataset, tmp_path / "out", f"http://127.0.0.1:{free_port()}", token, "--give-up-after", "1.5")
    assert rc == 1 and len(lines) == 2, lines
    assert "unreachable: cannot connect (Connection refused); waiting" in lines[0] and "giving up after 1.5 s" in lines[0]
    assert "giving up (learning.remote.give_up_after = 1.5 s)" in lines[1] and "the same command resumes" in lines[1]
    assert 1.5 <= time.monotonic() - t0 < 30
    assert not (tmp_path / "out").exists()


def test_a_server_that_stays_shutting_down_is_waited_for_then_given_up(dataset, tmp_path, token, fake) -> None:
    """503 `shutting_down` is a server on its way back: waited for like an unreachable one."""
    stopping = (503, {"error": "shutting_down", "message": "the server is stopping"})
    rc, lines = learn(dataset, tmp_path / "out", fake({"/v1/info": stopping}), token, "--give-up-after", "1")
    assert rc == 1 and len(lines) == 2, lines
    assert "unreachable: shutting_down: the server is stopping; waiting" in lines[0] and "giving up" in lines[1]


def test_a_dataset_collected_again_at_its_path_is_another_run(dataset, tmp_path, robot) -> None:
    """Collected again with another seed at the same path: new pushes, so a new run name on the
    server (the old name's push ids now mean other pushes: a 409 conflict before)."""
    from orchestration.cli.main import main

    (tmp_path / "echo.py").write_text(ECHO)
    server = robot("--executor", "echo:Echo", cwd=tmp_path)
    data = tmp_path / "data.parquet"
    data.write_bytes(dataset.read_bytes())
    assert learn(data, tmp_path / "first", server.url, server.token_file)[0] == 0
    assert main(["collect", "--object", "cracker_box", "--n", "60", "--seed", "1", "--out", str(tmp_path / "s1.parquet"),
                 "--backend", "local"]) == 0
    os.replace(tmp_path / "s1.parquet", data)
    rc, lines = learn(data, tmp_path / "second", server.url, server.token_file)
    assert rc == 0, lines
    runs = {r[0] for r in server.rows("labels")}
    assert len(runs) == 2 and len(server.rows("labels")) == 8


def test_one_learn_writes_an_out_at_a_time(dataset, tmp_path, capsys) -> None:
    from orchestration.cli.main import main
    from orchestration.store.lock import output_lock

    out = tmp_path / "out"
    with output_lock(out, f"--out {out}"):  # as a running `learn` holds it
        rc = main(["learn", "--data", str(dataset), *LEARN, "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and f"--out {out} is being written by pid {os.getpid()}" in err
    assert not out.exists()


def test_learn_help_describes_it_and_offers_the_sweeps_labels(capsys) -> None:
    from orchestration.cli.main import main

    assert main(["learn", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "One active-learning run in this process" in text and "{pool,simulator,remote}" in text


def test_an_https_url_to_a_plain_http_server_is_one_line_at_once(dataset, tmp_path, token, fake) -> None:
    """A TLS handshake that fails is a setting to fix, not an outage: not waited for (900 s before)."""
    url = fake({"/v1/info": INFO}).replace("http://", "https://")
    t0 = time.monotonic()
    rc, lines = learn(dataset, tmp_path / "out", url, token)
    assert rc == 2 and len(lines) == 1, lines
    assert "the TLS handshake failed" in lines[0] and "plain http://" in lines[0], lines
    assert time.monotonic() - t0 < 60 and not (tmp_path / "out").exists()
