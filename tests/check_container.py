#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""deploy/container without a container engine (none runs on CI): the Dockerfile's structure (base
images as build arguments, CUDA 13 development and runtime images, a non-root numeric user, the
entry point and config it names), and the install tree its build stage makes, laid out by the same
deploy/container/stage.sh from a finished build: the server runs from it with an empty
environment and only the libraries in the tree and the system's C/C++ runtimes, with the image's
config, serving the web client, the probes and the demo scene. Usage: check_container.py
BUILD_DIR."""
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

from cutaway_fixture import Checks, http_get, start_server, stop_server

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
build = os.path.abspath(sys.argv[1])
check = Checks()
text = open(os.path.join(root, "deploy/container/Dockerfile")).read()
lines = [ln.strip() for ln in text.splitlines() if ln.strip() and not ln.strip().startswith("#")]

# Structure.
froms = [ln for ln in lines if ln.startswith("FROM ")]
args = {m.group(1): m.group(2) for m in (re.match(r"ARG (\w+)=(\S+)", ln) for ln in lines) if m}
check(len(froms) == 2 and froms[0] == "FROM ${BUILD_IMAGE} AS build" and froms[1] == "FROM ${RUNTIME_IMAGE}",
      f"two stages on the build arguments BUILD_IMAGE and RUNTIME_IMAGE ({froms})")
check(re.match(r"nvidia/cuda:\$\{CUDA_VERSION\}-devel-", args.get("BUILD_IMAGE", "")) is not None
      and re.match(r"nvidia/cuda:\$\{CUDA_VERSION\}-runtime-", args.get("RUNTIME_IMAGE", "")) is not None
      and args.get("CUDA_VERSION", "").startswith("13."), f"CUDA 13 devel and runtime images by default ({args})")
final = lines[lines.index(froms[1]):]
users = [ln.split()[1] for ln in final if ln.startswith("USER ")]
check(users and re.fullmatch(r"[1-9]\d*(:[1-9]\d*)?", users[-1]) is not None, f"the image runs as a numeric non-root user ({users})")
check(not any("apt-get install" in ln for ln in final), "the runtime stage installs nothing (only what the build stage made)")
check(any(ln == "COPY --from=build /opt/cutaway /opt/cutaway" for ln in final), "the runtime stage copies the install tree only")
entry = json.loads(next(ln for ln in final if ln.startswith("ENTRYPOINT"))[len("ENTRYPOINT"):])
cmd = json.loads(next(ln for ln in final if ln.startswith("CMD"))[len("CMD"):])
check(any("deploy/container/build.sh /opt/cutaway" in ln for ln in lines), "the build stage runs deploy/container/build.sh into /opt/cutaway")
ignore = open(os.path.join(root, ".dockerignore")).read().split()
check(all(p in ignore for p in (".git", "build*", "**/node_modules")), "the build context leaves out .git, builds and node_modules")

# The install tree, as the build stage lays it out.
tmp = tempfile.mkdtemp(prefix="cutaway-image-")
prefix = os.path.join(tmp, "opt", "cutaway")
try:
    r = subprocess.run([os.path.join(root, "deploy/container/stage.sh"), build, prefix], capture_output=True, text=True)
    check(r.returncode == 0, f"stage.sh lays out the tree ({(r.stdout + r.stderr).strip()[-300:]})")
    rel = lambda p: os.path.join(tmp, p.lstrip("/"))  # an image path in the staged tree
    server = rel(entry[0])
    check(entry[0] == "/opt/cutaway/bin/cutaway-server" and os.access(server, os.X_OK), f"the entry point exists ({entry})")
    cfg_path = cmd[cmd.index("--config") + 1]
    cfg = json.load(open(rel(cfg_path)))
    check(cfg.get("bind") == "0.0.0.0" and f"EXPOSE {cfg.get('port')}" in final, f"the image's config listens on the exposed port ({cfg.get('port')})")
    base = os.path.dirname(rel(cfg_path))
    for key in ("data", "web_root", "scene"):
        check(os.path.exists(os.path.join(base, cfg[key])), f"the config's {key} ({cfg[key]}) is in the image")
    # Shared libraries: everything not in the C/C++ runtime resolves inside the tree.
    ldd = subprocess.run(["ldd", server], capture_output=True, text=True, env={}).stdout
    runtime = r"\s*(linux-vdso|ld-linux|libc\.|libm\.|libdl\.|librt\.|libpthread\.|libstdc\+\+|libgcc_s|libz\.|libcuda|libnvjpeg)"
    # The C/C++ runtimes and CUDA's libraries come with the runtime image (and the driver): they may
    # be missing here (nvJPEG on a machine without it); anything else must be in the tree.
    outside = [ln.split()[0] for ln in ldd.splitlines() if "=>" in ln and prefix not in ln and not re.match(runtime, ln)]
    check(not outside, f"the server's libraries come from the tree or the runtime image ({outside})")
    # Run it as the image would: the image's config, from /, an empty environment (the CPU backend
    # and a free port here, as flags over the config).
    proc, port = start_server(server, ["--config", rel(cfg_path), "--backend", "cpu", "--bind", "127.0.0.1"],
                              os.path.join(tmp, "server.log"), env={"TMPDIR": tmp}, cwd="/")
    if check(port is not None, "the staged server starts with the image's config"):
        try:
            for path in ("/healthz", "/readyz"):
                check(http_get(port, path)[0] == 200, f"{path} answers 200")
            status, body = http_get(port, "/")
            check(status == 200 and "<canvas" in body, "the web client is served at /")
            # Its script and every module that imports, transitively (main.js wires the others).
            served, todo, missing, text = set(), ["main.js"], [], ""
            while todo:
                name = todo.pop()
                if name in served:
                    continue
                served.add(name)
                status, body = http_get(port, "/js/" + name)
                if status != 200:
                    missing.append(f"{name} {status}")
                    continue
                text += body
                todo += re.findall(r'(?:from|import)\s*"\./([\w.-]+\.js)"', body)
            check(not missing and len(served) > 1 and "new WebSocket" in text,
                  f"its script and the {len(served)} modules it imports are served ({', '.join(missing) or 'all 200'})")
            sys.path.insert(0, os.path.join(root, "protocol", "python"))
            try:
                from cutaway_client import Client
            except ImportError as e:
                check(not os.environ.get("CUTAWAY_REQUIRE_DATA"), f"no Python client to open a session ({e})")
            else:
                with Client(f"ws://127.0.0.1:{port}", timeout=60) as c:
                    names = [v["name"] for v in c.list_volumes()]
                    check("ch2better.nii.gz" in names and "aal.nii.gz" in names, f"the demo volumes are offered ({names})")
                    c.size(64, 64)
                    f = c.still()
                    check(f.header.width == 64 and f.jpeg[:2] == b"\xff\xd8", "the demo scene renders")
        finally:
            stop_server(proc)
    log = open(os.path.join(tmp, "server.log")).read() if os.path.exists(os.path.join(tmp, "server.log")) else ""
    if check.failures:
        print(log[-3000:])
finally:
    shutil.rmtree(tmp, ignore_errors=True)
check.finish("container")
