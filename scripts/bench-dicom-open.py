#!/usr/bin/python3
# SPDX-License-Identifier: Apache-2.0
"""Time to open the 181-slice MR series (made from mricron's ch2.nii.gz with niftitodicom) in
cutaway-server: from a DICOM folder on disk, from Orthanc over DICOMweb with an empty cache, and
from the server's cache on disk (a fresh server, the series fetched before). The time runs from
open_volume's send to its ack (the volume loaded and ready). Prints a table, writes JSON.
Usage: bench-dicom-open.py SERVER [--json FILE] [--runs N]"""
import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

here = os.path.dirname(os.path.abspath(__file__))
root = os.path.dirname(here)
sys.path.insert(0, os.path.join(root, "protocol", "python"))
sys.path.insert(0, os.path.join(root, "tests"))
import orthanc_fixture as ofx  # noqa: E402
from cutaway_client import Client  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("server")
ap.add_argument("--json")
ap.add_argument("--runs", type=int, default=3)
a = ap.parse_args()
tmp = tempfile.mkdtemp(prefix="cutaway-bench-dicom-")
series_dir = os.path.join(tmp, "data", "ch2_dicom")
subprocess.run(["niftitodicom", "-s", "-o", series_dir, "/usr/share/mricron/templates/ch2.nii.gz"], check=True)
orthanc = ofx.Orthanc(tmp)
servers = []
rows = []


def timed_open(port, name):
    with Client(f"ws://127.0.0.1:{port}") as c:
        t = time.perf_counter()
        info = c.open_volume(name)
        return (time.perf_counter() - t) * 1000, info["dims"]


try:
    t = time.perf_counter()
    orthanc.upload(series_dir)
    upload_ms = (time.perf_counter() - t) * 1000
    for run in range(a.runs):
        cache = os.path.join(tmp, f"cache{run}")
        common = {"data": os.path.join(tmp, "data"), "pacs_url": orthanc.dicomweb, "pacs_user": ofx.USER,
                  "pacs_password": ofx.PASSWORD, "pacs_cache": cache}
        for where in ("disk", "orthanc", "cache"):
            srv, port = ofx.start_server(a.server, tmp, f"{where}{run}", common)
            servers.append(srv)
            if where == "disk":
                name = "ch2_dicom"
            else:
                with Client(f"ws://127.0.0.1:{port}") as c:
                    study = c.search_studies()[0]["uid"]
                    name = c.search_series(study)[0]["name"]
            ms, dims = timed_open(port, name)
            rows.append({"source": where, "run": run, "ms": round(ms, 1), "dims": dims})
            srv.terminate()
            srv.wait(10)
finally:
    for s in servers:
        if s.poll() is None:
            s.terminate()
    orthanc.stop()
    shutil.rmtree(tmp, ignore_errors=True)
print(f"181-slice MR series (181x217x181, 16-bit), Orthanc upload {upload_ms:.0f} ms")
print(f"{'source':<10} {'median ms':>10} {'runs':>20}")
summary = {}
for where in ("disk", "orthanc", "cache"):
    ms = sorted(r["ms"] for r in rows if r["source"] == where)
    summary[where] = ms[len(ms) // 2]
    print(f"{where:<10} {summary[where]:>10.1f} {str(ms):>20}")
if a.json:
    with open(a.json, "w") as f:
        json.dump({"series": "ch2.nii.gz via niftitodicom, 181 files", "upload_ms": upload_ms, "median_ms": summary, "runs": rows}, f, indent=1)
