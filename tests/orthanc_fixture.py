# SPDX-License-Identifier: Apache-2.0
"""Debian's Orthanc with its DICOMweb plugin on loopback for tests and benchmarks: a free port,
basic authentication, no DICOM listener, storage in a temporary folder; series uploaded through
its REST API."""
import base64
import json
import os
import socket
import subprocess
import time
import urllib.request

ORTHANC = "/usr/sbin/Orthanc"
PLUGIN = "/usr/share/orthanc/plugins/libOrthancDicomWeb.so"
USER, PASSWORD = "cutaway", "s3cret"


def available():
    return os.path.exists(ORTHANC) and os.path.exists(PLUGIN)


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_port(port, tries=100):
    for _ in range(tries):
        try:
            socket.create_connection(("127.0.0.1", port), 0.2).close()
            return True
        except OSError:
            time.sleep(0.1)
    return False


class Orthanc:
    def __init__(self, tmp):
        self.port = free_port()
        cfg = os.path.join(tmp, "orthanc.json")
        db = os.path.join(tmp, "orthanc-db")
        with open(cfg, "w") as f:
            json.dump({"Name": "cutaway-test", "StorageDirectory": db, "IndexDirectory": db, "HttpPort": self.port,
                       "DicomServerEnabled": False, "RemoteAccessAllowed": False, "AuthenticationEnabled": True,
                       "RegisteredUsers": {USER: PASSWORD}, "Plugins": [PLUGIN],
                       "DicomWeb": {"Enable": True, "Root": "/dicom-web/"}}, f)
        self.proc = subprocess.Popen([ORTHANC, cfg], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        self.auth = "Basic " + base64.b64encode(f"{USER}:{PASSWORD}".encode()).decode()
        self.dicomweb = f"http://127.0.0.1:{self.port}/dicom-web"
        for _ in range(100):
            try:
                urllib.request.urlopen(urllib.request.Request(f"http://127.0.0.1:{self.port}/system",
                                                              headers={"Authorization": self.auth}), timeout=1)
                return
            except OSError:
                time.sleep(0.1)
        raise RuntimeError("Orthanc did not start")

    def upload(self, folder):
        for name in sorted(os.listdir(folder)):
            with open(os.path.join(folder, name), "rb") as f:
                urllib.request.urlopen(urllib.request.Request(f"http://127.0.0.1:{self.port}/instances", data=f.read(),
                                                              headers={"Authorization": self.auth}, method="POST"))

    def stop(self):
        self.proc.terminate()
        self.proc.wait(10)


def start_server(binary, tmp, name, extra):
    """cutaway-server with a config file of `extra` settings (CPU backend, a free port)."""
    port = free_port()
    cfg = os.path.join(tmp, name + ".json")
    with open(cfg, "w") as f:
        json.dump({"port": port, "backend": "cpu", **extra}, f)
    log = open(os.path.join(tmp, name + ".log"), "w")
    p = subprocess.Popen([binary, "--config", cfg], stdout=log, stderr=subprocess.STDOUT)
    wait_port(port)
    return p, port
