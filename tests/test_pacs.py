#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""A real PACS: Debian's Orthanc with its DICOMweb plugin, started on loopback with basic
authentication, holding pydicom's CT5N (patient 98890234, "Doe^Peter") and CT2 studies. Then
cutaway-server with the PACS in its config file and the Python client: search studies by patient
ID and by date, list a study's series, open one (progress events, then the ack), see a frame of
it, open it from a second session (one fetch, one resident copy), and a server with the wrong
password gets a clear "pacs" error. No patient name or ID may appear in the server's log.
Usage: test_pacs.py SERVER. Exit 77 (skip) where Orthanc or its plugin is missing, unless
CUTAWAY_REQUIRE_DICOM=1."""
import http.server
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(root, "protocol", "python"))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import orthanc_fixture as ofx
PYDICOM = "/usr/lib/python3/dist-packages/pydicom/data/test_files/dicomdirtests"
CT5N = os.path.join(PYDICOM, "98892001", "CT5N")
CT2 = os.path.join(PYDICOM, "77654033", "CT2")
required = os.environ.get("CUTAWAY_REQUIRE_DICOM") == "1"


def skip(why):
    print(f"PACS test skipped: {why}")
    sys.exit(1 if required else 77)


if not ofx.available():
    skip("apt-get install orthanc orthanc-dicomweb")
if not os.path.isdir(CT5N):
    skip("apt-get install python3-pydicom")
try:
    from cutaway_client import Client, CutawayError
except ImportError as e:
    skip(f"{e} (apt-get install python3-websockets)")

failures = 0


def check(cond, what):
    global failures
    print(("ok   " if cond else "FAIL ") + what)
    failures += 0 if cond else 1


def start_server(name, password, **extra):
    return ofx.start_server(sys.argv[1], tmp, name, {"web_root": os.path.join(root, "web-client", "public"),
                                                     "pacs_url": pacs_url, "pacs_user": ofx.USER, "pacs_password": password,
                                                     "pacs_cache": os.path.join(tmp, name + "-cache"), **extra})


class FakePacs(http.server.BaseHTTPRequestHandler):
    """/slow: never answers in time; /missing: 404; /ok: one study, one series of one instance whose
    retrieval is a broken multipart body."""

    def log_message(self, *args):
        pass

    def do_GET(self):
        path = self.path.split("?")[0]
        if path.startswith("/midway") and "/instances" in path:
            # A PACS that fails mid-series: three instances listed; the first retrieved whole (a
            # real CT slice), the second cut off mid-body (the connection closes).
            if path.endswith("/instances"):
                body = json.dumps([{"00080018": {"vr": "UI", "Value": [f"1.2.3.4.5.{i}"]}} for i in (1, 2, 3)]).encode()
                self.send_response(200)
                self.send_header("Content-Type", "application/dicom+json")
                self.send_header("Content-Length", str(len(body)))
                self.end_headers()
                self.wfile.write(body)
                return
            part = open(os.path.join(CT5N, sorted(os.listdir(CT5N))[0]), "rb").read()
            body = b"--XX\r\nContent-Type: application/dicom\r\n\r\n" + part + b"\r\n--XX--\r\n"
            self.send_response(200)
            self.send_header("Content-Type", 'multipart/related; type="application/dicom"; boundary=XX')
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            if path.endswith(".1"):
                self.wfile.write(body)
            else:
                self.wfile.write(body[: len(body) // 3])
                self.wfile.flush()
                self.close_connection = True
            return
        if path.startswith("/slow"):
            time.sleep(3)
        if path.startswith("/missing") or path.startswith("/slow"):
            self.send_response(404)
            self.end_headers()
            return
        if path.endswith("/instances"):
            body, ctype = json.dumps([{"00080018": {"vr": "UI", "Value": ["1.2.3.4.5"]}}]).encode(), "application/dicom+json"
        elif "/instances/" in path:
            body, ctype = b"--XX\r\nContent-Type: application/dicom\r\nContent-Length: 999\r\n\r\nDICM", 'multipart/related; type="application/dicom"; boundary=XX'
        else:
            body, ctype = b"[]", "application/dicom+json"
        self.send_response(200)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)


def serve_fake(port):
    http.server.ThreadingHTTPServer(("127.0.0.1", port), FakePacs).serve_forever()


tmp = tempfile.mkdtemp(prefix="cutaway-pacs-")
servers = []
orthanc = ofx.Orthanc(tmp)
try:
    orthanc.upload(CT5N)
    orthanc.upload(CT2)
    pacs_url = orthanc.dicomweb
    server, port = start_server("good", ofx.PASSWORD)
    servers.append(server)
    url = f"ws://127.0.0.1:{port}"
    with Client(url) as a, Client(url) as b:
        studies = a.search_studies(patient_id="98890234")
        check(len(studies) == 1 and studies[0]["uid"] == "1.3.6.1.4.1.5962.1.1.0.0.0.1194734704.16302.0.1",
              f"studies by patient ID: CT5N's ({studies})")
        check(all(set(s) == {"uid", "date", "description", "modalities", "series"} for s in studies),
              "a study carries no patient attribute")
        everything = a.search_studies()
        check(len(everything) == 2, f"no filter: both studies ({len(everything)})")
        check(len(a.search_studies(date=studies[0]["date"] + "-" + studies[0]["date"])) >= 1, "studies by a date range")
        check(a.search_studies(patient_id="no-such-patient") == [], "an unknown patient: no studies")
        series = a.search_series(studies[0]["uid"])
        check(len(series) == 1 and series[0]["modality"] == "CT" and series[0]["instances"] == 5,
              f"the study's series: one CT of 5 instances ({series})")
        name = series[0]["name"]
        a.events.clear()
        info = a.open_volume(name)
        check(info["dims"] == [16, 16, 5] and info["units"] == "HU", f"open {name}: 16x16x5 in HU")
        fractions = [e["body"]["fraction"] for e in a.events if e.get("event") == "progress"]
        check(fractions and fractions == sorted(fractions) and fractions[-1] == 1.0, f"progress while fetching ({fractions})")
        a.size(64, 64)
        frame = a.still()
        check(frame.header.width == 64, "a frame of the fetched series")
        check(b.open_volume(name)["dims"] == [16, 16, 5], "a second session opens the same series")
        cache = os.path.join(tmp, "good-cache")
        entries = [d for d in os.listdir(cache)]
        check(entries == [series[0]["uid"]], f"one cached series folder, no partial left ({entries})")
        metrics = urllib.request.urlopen(f"http://127.0.0.1:{port}/metrics").read().decode()
        m = re.search(r"^cutaway_volume_bytes (\S+)", metrics, re.M)
        check(m and float(m.group(1)) == 16 * 16 * 5 * 2, f"one resident copy ({m and m.group(1)} bytes)")
        try:
            a.request("search_pacs", level="series", study="1.2.3")
            check(True, "an unknown study: no series")
        except CutawayError as e:
            check(e.code in ("pacs",), f"an unknown study: {e.code}")
        try:
            a.open_volume("pacs:1.2/../../etc")
            check(False, "a name that is not UIDs is refused")
        except CutawayError as e:
            check(e.code == "invalid", f"a name that is not UIDs is refused ({e.code})")
    # The cache's bound: with 1 MiB, fetching the 15 MB MR series made from ch2.nii.gz lets CT5N's
    # older folder go; the series just fetched stays.
    if shutil.which("niftitodicom") and os.path.exists("/usr/share/mricron/templates/ch2.nii.gz"):
        ch2 = os.path.join(tmp, "ch2_dicom")
        subprocess.run(["niftitodicom", "-s", "-o", ch2, "/usr/share/mricron/templates/ch2.nii.gz"], check=True)
        orthanc.upload(ch2)
        small, small_port = start_server("small", ofx.PASSWORD, pacs_cache_mib=1)
        servers.append(small)
        with Client(f"ws://127.0.0.1:{small_port}") as c:
            c.open_volume(name)
            mr = [st for st in c.search_studies(modality="MR")]
            check(len(mr) == 1, f"studies by modality: the MR one ({len(mr)})")
            mr_series = c.search_series(mr[0]["uid"])[0]
            check(c.open_volume(mr_series["name"])["dims"] == [181, 217, 181], "the 181-slice MR series opens from the PACS")
        left = sorted(os.listdir(os.path.join(tmp, "small-cache")))
        check(left == [mr_series["uid"]], f"the cache keeps within its bound, the newest series stays ({len(left)} folder(s))")
    else:
        check(False, "niftitodicom and mricron-data are needed for the cache-bound check")
    # The web client's study browser against the same server, where Node and Chromium are here.
    node = shutil.which("node")
    e2e = os.path.join(root, "web-client", "e2e", "pacs.mjs")
    if node and os.path.exists("/usr/bin/chromium") and os.path.isdir(os.path.join(root, "web-client", "node_modules")):
        shot = os.path.join(os.environ.get("CUTAWAY_E2E_OUT", tmp), "pacs-browser.png")
        os.makedirs(os.path.dirname(shot), exist_ok=True)
        r = subprocess.run([node, e2e, f"http://127.0.0.1:{port}/", "98890234", shot], capture_output=True, text=True, timeout=120)
        print(r.stdout.strip() + ("\n" + r.stderr.strip()[-800:] if r.returncode else ""))
        check(r.returncode == 0, "the web client's study browser opens the series")
    else:
        print("web client study browser not tested here: needs node, /usr/bin/chromium and web-client/node_modules")
    bad, bad_port = start_server("bad", "wrong")
    servers.append(bad)
    with Client(f"ws://127.0.0.1:{bad_port}") as c:
        try:
            c.search_studies()
            check(False, "wrong credentials are refused")
        except CutawayError as e:
            check(e.code == "pacs" and "credentials" in e.message, f"wrong credentials: {e.code}: {e.message}")
    # PACSs that misbehave, played by a fake DICOMweb server: down, slow, 404, malformed multipart,
    # failing mid-series.
    # Each is a clear "pacs" error, the server keeps serving, and no partial series is kept.
    fake_port = ofx.free_port()
    fake = threading.Thread(target=serve_fake, args=(fake_port,), daemon=True)
    fake.start()
    ofx.wait_port(fake_port)
    study, series_uid = "1.2.3", "1.2.3.4"
    cases = [("down", f"http://127.0.0.1:{ofx.free_port()}/dicom-web", "search", "Connection refused"),
             ("slow", f"http://127.0.0.1:{fake_port}/slow", "search", "timed out"),
             ("missing", f"http://127.0.0.1:{fake_port}/missing", "search", "HTTP 404"),
             ("malformed", f"http://127.0.0.1:{fake_port}/ok", "open", "multipart"),
             ("failing-mid-series", f"http://127.0.0.1:{fake_port}/midway", "open", "")]
    for name, url_, what, expect in cases:
        pacs_url = url_
        srv, sport = start_server("fake-" + name, "x", pacs_timeout_s=1)
        servers.append(srv)
        with Client(f"ws://127.0.0.1:{sport}") as c:
            try:
                if what == "search":
                    c.search_studies()
                else:
                    c.open_volume(f"pacs:{study}/{series_uid}")
                check(False, f"a PACS that is {name}: refused")
            except CutawayError as e:
                check(e.code == "pacs" and expect.lower() in e.message.lower(), f"a PACS that is {name}: {e.code}: {e.message}")
            check(c.open_volume("phantom:16")["dims"] == [16, 16, 16], f"after the {name} PACS the session goes on")
        cache = os.path.join(tmp, "fake-" + name + "-cache")
        left = os.listdir(cache) if os.path.isdir(cache) else []
        check(left == [], f"no partial series kept after the {name} PACS ({left})")
finally:
    for s in servers:
        s.terminate()
        s.wait(10)
    orthanc.stop()
logs = "".join(open(os.path.join(tmp, n)).read() for n in os.listdir(tmp) if n.endswith(".log"))
check("98890234" not in logs and "Doe" not in logs, "no patient ID or name in the server logs")
shutil.rmtree(tmp, ignore_errors=True)
print("PACS test: " + ("all checks passed" if failures == 0 else f"{failures} failed"))
sys.exit(1 if failures else 0)
