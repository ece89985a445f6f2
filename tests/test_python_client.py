#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""The Python client (protocol/python) against the real cutaway-server (CPU backend, a free
port): hello, list, open, camera moves, a still frame whose header matches, an error reply as a
typed exception, save and restore, and the orbit example. Usage: test_python_client.py SERVER.
Exit 77 (skip) without python3-websockets unless CUTAWAY_REQUIRE_DATA is set."""
import os
import re
import struct
import subprocess
import sys
import tempfile

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(root, "protocol", "python"))
try:
    from cutaway_client import Client, CutawayError
except ImportError as e:
    print(f"Python client test skipped: {e} (apt-get install python3-websockets)")
    sys.exit(1 if os.environ.get("CUTAWAY_REQUIRE_DATA") else 77)

server = subprocess.Popen([sys.argv[1], "--port", "0", "--backend", "cpu"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
port = None
for line in server.stdout:
    m = re.search(r"listening on http://127\.0\.0\.1:(\d+)/", line)
    if m:
        port = int(m.group(1))
        break
failures = 0


def check(cond, what):
    global failures
    print(("ok   " if cond else "FAIL ") + what)
    failures += 0 if cond else 1


try:
    url = f"ws://127.0.0.1:{port}"
    with Client(url) as c:
        check(c.server["version"] == 1 and "pick" in c.server["capabilities"], "hello: version and capabilities")
        names = [v["name"] for v in c.list_volumes()]
        check(any(n.startswith("phantom") for n in names), f"list_volumes offers the phantom ({names})")
        info = c.open_volume("phantom:64")
        check(info["dims"] == [64, 64, 64] and len(info["histogram"]["bins"]) == 128, "open_volume: dims and histogram")
        c.size(96, 64)
        c.quality(interactive="interactive", still="standard", idle_s=0)
        c.transfer_function(preset="CT-Bone")
        c.orbit(azimuth=20, elevation=5)
        f = c.still()
        check(f.header.still and f.header.width == 96 and f.header.height == 64, f"a still frame of 96x64 ({f.header})")
        check(f.jpeg[:2] == b"\xff\xd8" and f.jpeg[-2:] == b"\xff\xd9", "its JPEG is whole")
        check(f.header.last_command >= 1, "its header names the last command applied")
        e = c.export(192, 128)
        check(e.header.exported and e.header.png and (e.header.width, e.header.height) == (192, 128)
              and e.jpeg[:8] == b"\x89PNG\r\n\x1a\n" and struct.unpack(">II", e.jpeg[16:24]) == (192, 128),
              f"export(192, 128): a PNG of that size, its IHDR says so ({e.header})")
        check(c.still().header.width == 96, "the view's still is still the view's size after an export")
        try:
            c.zoom(0)
            check(False, "zoom(0) is refused")
        except CutawayError as e:
            check(e.field == "factor" and e.code == "invalid" and "0.001" in e.message, f"zoom(0) raises CutawayError naming the field ({e})")
        check(c.cut({"slabs": {"axis": "z", "count": 3}}) == 3, "cut into 3 slabs")
        c.layout(progress=1, animation_s=0)
        c.parts(colors="table", parts=[{"part": 1, "color": [0, 0.5, 1]}])
        scene = c.get_scene()
        check(scene["cut"]["slabs"]["count"] == 3, "get_scene keeps the cut")
        colors = [p.get("color") for p in scene["parts"]]
        check(len(colors) == 3 and colors[1] == [0, 0.5, 1] and all(isinstance(x, list) and len(x) == 3 for x in colors),
              f"parts(colors='table') colours every slab (a palette: slabs have no labels), one its own ({colors})")
    with Client(url) as d:
        d.set_scene(scene)
        d.size(96, 64)
        check(d.still().header.still, "another session restores the scene and renders it")
    with tempfile.TemporaryDirectory() as out:
        r = subprocess.run([sys.executable, os.path.join(root, "protocol/python/examples/orbit.py"), "--url", url, "--volume", "phantom:48",
                            "--frames", "3", "--size", "64x64", "--out", out], capture_output=True, text=True, timeout=120)
        files = sorted(os.listdir(out))
        check(r.returncode == 0 and files == ["frame_000.jpg", "frame_001.jpg", "frame_002.jpg"], f"orbit.py saves 3 stills ({files}, {r.stderr.strip()})")
        sizes = {os.path.getsize(os.path.join(out, n)) for n in files}
        check(len(sizes) > 1, "the stills differ (the camera moved)")
finally:
    server.terminate()
    server.wait(10)
print("Python client: " + ("all checks passed" if not failures else f"{failures} failure(s)"))
sys.exit(1 if failures else 0)
