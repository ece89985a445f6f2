#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""Scale-out on loopback with real processes: three cutaway-servers (CPU backend) behind Debian's
HAProxy, configured as deploy/k8s routes (a consistent hash on the session key in the WebSocket
URL, health checks on /readyz). Checks: sessions spread over the servers; one key always lands
on the same server; a full server gets no new sessions; SIGTERM drains a server, and its clients
(the Python client with reconnect=True) move through HAProxy to the others with their scenes,
seeing no error. Usage: test_scale_out.py SERVER. Exit 77 (skip) without haproxy or
python3-websockets unless CUTAWAY_REQUIRE_DATA is set."""
import csv
import io
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

from cutaway_fixture import Checks, free_port, http_status, start_server as start_cutaway, wait_for

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(root, "protocol", "python"))
require = bool(os.environ.get("CUTAWAY_REQUIRE_DATA"))
try:
    from cutaway_client import SESSION_PARAM, Client, CutawayError
except ImportError as e:
    print(f"scale-out test skipped: {e} (apt-get install python3-websockets)")
    sys.exit(1 if require else 77)
haproxy = shutil.which("haproxy") or ("/usr/sbin/haproxy" if os.path.exists("/usr/sbin/haproxy") else None)
if not haproxy:
    print("scale-out test skipped: no haproxy (apt-get install haproxy)")
    sys.exit(1 if require else 77)

SERVER = sys.argv[1]
MAX_SESSIONS = 6
DRAIN_S = 8
NAMES = ["s1", "s2", "s3"]
check = Checks()

tmp = tempfile.mkdtemp(prefix="cutaway-scale-")
ports = {n: free_port() for n in NAMES}
servers = {}


def start_server(name):
    servers[name], port = start_cutaway(SERVER, ["--backend", "cpu", "--max-sessions", str(MAX_SESSIONS), "--drain-timeout-s",
                                                 str(DRAIN_S), "--instance", name, "--encode-threads", "1"],
                                        os.path.join(tmp, name + ".log"), port=ports[name])
    return port is not None


front, stats = free_port(), free_port()
# What deploy/k8s/base/backendtrafficpolicy.yaml asks of Envoy, in HAProxy's words: a consistent
# hash on the session query parameter; a server whose /readyz fails takes no new connections
# (established WebSockets stay); long-lived tunnels.
cfg = f"""global
  maxconn 4096
defaults
  mode http
  timeout connect 2s
  timeout client 60s
  timeout server 60s
  timeout tunnel 1h
  timeout http-request 10s
frontend cutaway
  bind 127.0.0.1:{front}
  default_backend renderers
backend renderers
  balance url_param {SESSION_PARAM}
  hash-type consistent
  option httpchk
  http-check send meth GET uri /readyz
  http-check expect status 200
  default-server check inter 200ms fall 1 rise 2
""" + "".join(f"  server {n} 127.0.0.1:{ports[n]}\n" for n in NAMES) + f"""frontend stats
  bind 127.0.0.1:{stats}
  stats enable
  stats uri /stats
"""
with open(os.path.join(tmp, "haproxy.cfg"), "w") as f:
    f.write(cfg)


def haproxy_up():
    """Server name -> HAProxy's view of it (UP, DOWN, ...)."""
    with urllib.request.urlopen(f"http://127.0.0.1:{stats}/stats;csv", timeout=5) as r:
        rows = csv.DictReader(io.StringIO(r.read().decode().lstrip("# ")))
        return {row["svname"]: row["status"] for row in rows if row["pxname"] == "renderers" and row["svname"] in NAMES}


url = f"ws://127.0.0.1:{front}"
proxy = None
clients = []
try:
    for n in NAMES:
        check(start_server(n) and servers[n].poll() is None, f"server {n} listens on {ports[n]}")
    proxy = subprocess.Popen([haproxy, "-db", "-f", os.path.join(tmp, "haproxy.cfg")],
                             stdout=open(os.path.join(tmp, "haproxy.log"), "w"), stderr=subprocess.STDOUT)
    all_up = lambda: http_status(stats, "/stats") == 200 and set(haproxy_up().values()) == {"UP"}
    check(wait_for(all_up, 20, "HAProxy to see three servers up"), "HAProxy sees the three servers up")

    # 1. Sessions spread over the servers (12 fixed keys, at most 6 per server).
    home = {}
    for i in range(12):
        c = Client(url, session_key=f"spread-{i}", timeout=20)
        clients.append(c)
        home[c.session_key] = c.instance
    counts = {n: sum(1 for v in home.values() if v == n) for n in NAMES}
    check(all(counts[n] >= 1 for n in NAMES), f"12 sessions spread over the three servers ({counts})")
    for c in clients:
        c.close()
    clients.clear()
    check(wait_for(all_up, 10, "the servers to be ready again"), "closed sessions free their places")

    # 2. One key always lands on the same server.
    same = True
    for key in ("spread-0", "spread-1", "spread-2", "spread-3"):
        seen = set()
        for _ in range(3):
            with Client(url, session_key=key, timeout=20) as c:
                seen.add(c.instance)
        same = same and seen == {home[key]}
        if seen != {home[key]}:
            print(f"     {key}: {seen}, first {home[key]}")
    check(same, "a session key lands on the same server on every reconnect")

    # 3. A full server gets no new sessions: fill s1 directly, then open sessions through HAProxy
    # with keys whose home is s1 and with new keys.
    direct = [Client(f"ws://127.0.0.1:{ports['s1']}", session_key=f"direct-{i}", timeout=20) for i in range(MAX_SESSIONS)]
    check(http_status(ports["s1"], "/readyz") == 503, "a full server's /readyz answers 503")
    check(wait_for(lambda: haproxy_up().get("s1") != "UP", 10, "HAProxy to mark s1 down"), "HAProxy stops sending to the full server")
    keys = [k for k, v in home.items() if v == "s1"] + [f"full-{i}" for i in range(6)]
    placed, errors = {}, []
    for k in keys:
        try:
            c = Client(url, session_key=k, timeout=20)
            placed[k] = c.instance
            clients.append(c)
        except Exception as e:  # noqa: BLE001 - any failure is the finding
            errors.append(f"{k}: {e}")
    check(not errors and len(placed) == len(keys) and "s1" not in placed.values(),
          f"{len(keys)} new sessions while s1 is full: none on s1, no errors ({sorted(set(placed.values()))} {errors})")
    for c in clients + direct:
        c.close()
    clients.clear()
    check(wait_for(all_up, 10, "s1 to be ready again"), "s1 takes sessions again once it has room")

    # 4. SIGTERM drains s2: its clients move through HAProxy to the others with their scenes.
    keys = [k for k, v in home.items() if v == "s2"][:3] + [k for k, v in home.items() if v != "s2"][:3]
    presets = ["CT-Bone", "CT-Muscle", "MR-Default", "CT-AAA", "CT-Lung", "CT-Soft-Tissue"]
    before = {}
    for i, k in enumerate(keys):
        c = Client(url, session_key=k, timeout=20, reconnect=True)
        c.open_volume("phantom:32")
        c.size(48, 48)
        c.quality(interactive="interactive", still="interactive", idle_s=0.05)
        c.transfer_function(preset=presets[i])
        c.cut({"slabs": {"axis": "z", "count": 2 + i % 3}})
        clients.append(c)
        before[k] = (c.instance, c.get_scene())
    on_s2 = [c for c in clients if before[c.session_key][0] == "s2"]
    check(len(on_s2) >= 1, f"{len(on_s2)} of the {len(clients)} drained-test sessions are on s2")
    stop = threading.Event()
    errors, last_azimuth, frames = [], {}, {}

    def drive(c):
        a, n = 0, 0
        while not stop.is_set():
            try:
                a = (a + 15) % 360
                c.camera(orbit={"azimuth": a, "elevation": 10})
                last_azimuth[c.session_key] = a
                n += 1
                if n % 5 == 0:
                    c.still()
                    frames[c.session_key] = frames.get(c.session_key, 0) + 1
            except Exception as e:  # noqa: BLE001
                errors.append(f"{c.session_key} on {c.instance}: {type(e).__name__}: {e}")
                return
            time.sleep(0.02)

    threads = [threading.Thread(target=drive, args=(c,)) for c in clients]
    for t in threads:
        t.start()
    time.sleep(1.0)
    t0 = time.monotonic()
    frames_before = dict(frames)
    servers["s2"].send_signal(signal.SIGTERM)
    try:
        code = servers["s2"].wait(DRAIN_S + 10)
    except subprocess.TimeoutExpired:
        code = None
    drained_in = time.monotonic() - t0
    time.sleep(1.0)  # the moved sessions go on for a while on their new servers
    stop.set()
    for t in threads:
        t.join(30)
    check(code == 0, f"s2 exits 0 after SIGTERM (exit {code})")
    check(drained_in < DRAIN_S, f"s2 drained in {drained_in:.1f} s, before its {DRAIN_S} s were up (every session moved)")
    log = open(os.path.join(tmp, "s2.log")).read()
    check("drained: 0 session(s) left" in log, "s2's log: no session was left to close")
    check(not errors, f"no client saw an error ({errors})")
    moved = [c for c in on_s2 if c.reconnects >= 1 and c.instance in ("s1", "s3")]
    check(len(moved) == len(on_s2), f"every session of s2 moved to s1 or s3 ({[(c.session_key, c.instance, c.reconnects) for c in on_s2]})")
    stayed = [c for c in clients if c not in on_s2]
    check(all(c.reconnects == 0 and c.instance == before[c.session_key][0] for c in stayed),
          "the other sessions stayed where they were, without a reconnect")
    # The scenes: what each session shows now against what it had (transfer function, cut) and a
    # control session that is sent the same last camera on a server never drained.
    ok = True
    for c in clients:
        now = c.get_scene()
        was = before[c.session_key][1]
        same_look = now.get("transfer_function") == was.get("transfer_function") and now.get("cut") == was.get("cut")
        with Client(f"ws://127.0.0.1:{ports['s1']}", timeout=20) as ctl:
            ctl.set_scene(was)
            ctl.size(48, 48)
            ctl.camera(orbit={"azimuth": last_azimuth[c.session_key], "elevation": 10})
            want = ctl.get_scene()["camera"]
        same_camera = all(abs(x - y) < 1e-6 * max(1.0, abs(y)) for key in ("position", "focal_point", "view_up")
                          for x, y in zip(now["camera"][key], want[key]))
        if not (same_look and same_camera):
            ok = False
            print(f"     {c.session_key}: look {same_look}, camera {same_camera}")
    check(ok, "every session shows its scene: the same transfer function and cut, and the camera last asked for")
    after = {c.session_key: frames.get(c.session_key, 0) - frames_before.get(c.session_key, 0) for c in on_s2}
    check(all(n >= 3 for n in after.values()), f"the moved sessions went on getting still frames ({after} since the SIGTERM)")
    check(wait_for(lambda: haproxy_up().get("s2") != "UP", 5, "HAProxy to mark s2 down"), "HAProxy marks the drained server down")
finally:
    for c in clients:
        try:
            c.close()
        except Exception:  # noqa: BLE001
            pass
    if proxy:
        proxy.terminate()
        proxy.wait(10)
    for p in servers.values():
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            p.send_signal(signal.SIGTERM)  # the second ends the drain at once
            p.wait(10)
logs = "".join(open(os.path.join(tmp, n)).read() for n in os.listdir(tmp) if n.endswith(".log"))
if check.failures:
    print(logs[-4000:])
shutil.rmtree(tmp, ignore_errors=True)
check.finish("scale-out")
