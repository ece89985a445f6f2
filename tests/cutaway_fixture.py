# SPDX-License-Identifier: Apache-2.0
"""What the Python system tests share: checks that count failures, free ports, HTTP status of a
path, a cutaway-server started on a port and waited for."""
import importlib
import os
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request


def import_or_skip(module, package, what):
    """The module, or exit 77 (skip: the test says why) where it is missing; 1 (fail) instead
    where CUTAWAY_REQUIRE_DATA is set, as in CI."""
    try:
        return importlib.import_module(module)
    except ImportError as e:
        print(f"{what} skipped: {e} (apt-get install {package})")
        sys.exit(1 if os.environ.get("CUTAWAY_REQUIRE_DATA") else 77)


class Checks:
    def __init__(self):
        self.failures = 0

    def __call__(self, cond, what):
        print(("ok   " if cond else "FAIL ") + what, flush=True)
        self.failures += 0 if cond else 1
        return cond

    def finish(self, name):
        print(f"{name}: " + ("all checks passed" if not self.failures else f"{self.failures} failure(s)"))
        sys.exit(1 if self.failures else 0)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def http_get(port, path, timeout=5):
    """(status, body) of GET path on 127.0.0.1:port; (None, "") when nothing listens."""
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=timeout) as r:
            return r.status, r.read().decode(errors="replace")
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode(errors="replace")
    except (urllib.error.URLError, OSError):
        return None, ""


def http_status(port, path):
    return http_get(port, path)[0]


def wait_for(cond, timeout, what=""):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return True
        time.sleep(0.05)
    print(f"     (timed out after {timeout} s waiting for {what})")
    return False


def start_server(binary, args, log_path, port=None, env=None, cwd=None):
    """Starts cutaway-server with args (plus --port) logging to log_path; returns (process, port)
    once /healthz answers, or (process, None) where it did not within 20 s."""
    port = port or free_port()
    log = open(log_path, "w")
    p = subprocess.Popen([binary, *args, "--port", str(port)], stdout=log, stderr=subprocess.STDOUT, env=env, cwd=cwd)
    up = wait_for(lambda: p.poll() is not None or http_status(port, "/healthz") == 200, 20, f"{binary} to listen")
    return p, (port if up and p.poll() is None else None)


def stop_server(p):
    """SIGTERM, and again until it exits: the second ends the drain at once. (Two sent back to back
    can arrive as one, a pending signal being kept once, and a loaded machine leaves the server
    the whole drain: a later one is sent until it goes.)"""
    t0 = time.monotonic()
    while p.poll() is None and time.monotonic() - t0 < 30:
        p.terminate()
        try:
            p.wait(0.25)
        except subprocess.TimeoutExpired:
            pass
    return p.wait(15)


def ws_handshake_status(port, target, headers=None):
    """The HTTP status a WebSocket handshake to target gets (101 when accepted)."""
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        extra = "".join(f"{k}: {v}\r\n" for k, v in (headers or {}).items())
        s.sendall((f"GET {target} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                   f"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n{extra}\r\n").encode())
        line = s.recv(4096).split(b"\r\n", 1)[0].decode()
        return int(line.split()[1]) if line.startswith("HTTP/") else None
