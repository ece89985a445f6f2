#!/usr/bin/env python3
# SPDX-License-Identifier: Apache-2.0
"""deploy/k8s against the server it deploys. Every overlay is rendered with `kubectl kustomize`;
the rendered objects are then checked against the real cutaway-server, started with the
overlay's ConfigMap (paths moved to local ones): the config is one the server accepts; the probe
paths answer on the port the probes name; the grace period covers the drain; GPU requests and
resource limits are set; the pods run as the image's non-root user on a read-only root with
writable mounts where the server writes; the routing hashes on the key the clients send, and the
server takes that key; the Service, route, policy, budget, monitor, network policy and autoscaler
point at what exists. Usage: check_k8s.py SERVER. Exit 77 (skip) without kubectl or python3-yaml
unless CUTAWAY_REQUIRE_KUBECTL is set."""
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile

from cutaway_fixture import Checks, http_get, start_server, stop_server, ws_handshake_status

root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
require = bool(os.environ.get("CUTAWAY_REQUIRE_KUBECTL"))
try:
    import yaml
except ImportError:
    print("Kubernetes check skipped: no python3-yaml (apt-get install python3-yaml)")
    sys.exit(1 if require else 77)
kubectl = shutil.which("kubectl")
if not kubectl:
    print("Kubernetes check skipped: no kubectl to render the overlays with (kubectl kustomize)")
    sys.exit(1 if require else 77)
sys.path.insert(0, os.path.join(root, "protocol", "python"))
from cutaway_client import SESSION_PARAM  # noqa: E402

SERVER = sys.argv[1]
OVERLAYS = ["dev", "prod"]
check = Checks()

# The key the web client sends, from its source (state.ts: export const SESSION_PARAM = "...").
m = re.search(r'SESSION_PARAM\s*=\s*"([^"]+)"', open(os.path.join(root, "web-client/src/state.ts")).read())
WEB_PARAM = m.group(1) if m else None
check(WEB_PARAM == SESSION_PARAM, f"the web client and the Python client send the same session key parameter ({WEB_PARAM}, {SESSION_PARAM})")
# The image's user (deploy/container/Dockerfile's last USER).
users = re.findall(r"^USER\s+(\d+)", open(os.path.join(root, "deploy/container/Dockerfile")).read(), re.M)
IMAGE_UID = int(users[-1]) if users else None


def port_of(container, ref):
    for p in container.get("ports", []):
        if ref in (p.get("name"), p.get("containerPort")):
            return p["containerPort"]
    return None


def matches(selector, labels):
    return bool(selector) and all(labels.get(k) == v for k, v in selector.items())


tmp = tempfile.mkdtemp(prefix="cutaway-k8s-")
try:
    for overlay in OVERLAYS:
        print(f"-- overlay {overlay}")
        r = subprocess.run([kubectl, "kustomize", os.path.join(root, "deploy/k8s/overlays", overlay)], capture_output=True, text=True)
        if not check(r.returncode == 0, f"{overlay}: kubectl kustomize renders it ({r.stderr.strip()[:300]})"):
            continue
        objs = [o for o in yaml.safe_load_all(r.stdout) if o]
        by = {}
        for o in objs:
            by.setdefault(o["kind"], []).append(o)
        kinds = sorted(by)
        want = {"ConfigMap", "Deployment", "Service", "HTTPRoute", "BackendTrafficPolicy", "PodDisruptionBudget", "ServiceMonitor",
                "NetworkPolicy"}
        check(want <= set(kinds), f"{overlay}: objects {kinds}")
        dep = by["Deployment"][0]
        pod = dep["spec"]["template"]
        spec = pod["spec"]
        c = spec["containers"][0]
        labels = pod["metadata"]["labels"]
        # The config: the file --config names, from the ConfigMap mounted there.
        args = c.get("args", [])
        cfg_path = args[args.index("--config") + 1] if "--config" in args else ""
        mounts = {mnt["mountPath"]: mnt for mnt in c.get("volumeMounts", [])}
        vols = {v["name"]: v for v in spec.get("volumes", [])}
        cm_mount = mounts.get(os.path.dirname(cfg_path))
        cm_name = vols.get(cm_mount["name"], {}).get("configMap", {}).get("name") if cm_mount else None
        cms = {o["metadata"]["name"]: o for o in by["ConfigMap"]}
        config_text = cms.get(cm_name, {}).get("data", {}).get(os.path.basename(cfg_path)) if cm_name else None
        if not check(config_text is not None, f"{overlay}: --config {cfg_path} is a key of the mounted ConfigMap {cm_name}"):
            continue
        config = json.loads(config_text)
        port = config.get("port", 8080)
        check(port_of(c, "http") == port, f"{overlay}: the container port is the config's port ({port_of(c, 'http')}, {port})")
        check(config.get("bind") == "0.0.0.0", f"{overlay}: the server binds every address (bind {config.get('bind')})")

        # The real server with this config (paths moved to local ones; the CPU backend).
        local = dict(config)
        local.update({"bind": "127.0.0.1", "backend": "cpu", "data": "/usr/share/mricron/templates",
                      "web_root": os.path.join(root, "web-client/public"), "pacs_cache": os.path.join(tmp, "pacs")})
        if "scene" in local:
            local["scene"] = os.path.join(root, "protocol/examples/demo_scene.json")
        local.pop("port")
        cfg_file = os.path.join(tmp, overlay + ".json")
        with open(cfg_file, "w") as f:
            json.dump(local, f)
        env = dict(os.environ, CUTAWAY_TOKEN="t0ken") if "CUTAWAY_TOKEN" in {e["name"] for e in c.get("env", [])} else None
        proc, sport = start_server(SERVER, ["--config", cfg_file], os.path.join(tmp, overlay + ".log"), env=env)
        if not check(sport is not None, f"{overlay}: cutaway-server starts with the overlay's config"):
            print(open(os.path.join(tmp, overlay + ".log")).read()[-2000:])
            continue
        try:
            for probe in ("startupProbe", "livenessProbe", "readinessProbe"):
                pr = c.get(probe, {}).get("httpGet")
                if not check(pr is not None, f"{overlay}: {probe} is an HTTP probe"):
                    continue
                check(port_of(c, pr["port"]) == port, f"{overlay}: {probe} port {pr['port']} is the server's port")
                status, _ = http_get(sport, pr["path"])
                check(status == 200, f"{overlay}: {probe} {pr['path']} answers {status} on the server")
            check(c["readinessProbe"]["httpGet"]["path"] == "/readyz", f"{overlay}: readiness is /readyz (503 when full or draining)")
            # Grace period, drain and readiness timing.
            drain = float(config.get("drain_timeout_s", 20))
            grace = spec.get("terminationGracePeriodSeconds", 30)
            check(grace >= drain + 10, f"{overlay}: terminationGracePeriodSeconds {grace} covers the {drain:g} s drain with 10 s to spare")
            rp = c["readinessProbe"]
            notice = rp.get("periodSeconds", 10) * rp.get("failureThreshold", 3)
            check(notice <= drain / 2, f"{overlay}: readiness turns within {notice} s, in the first half of the drain")
            hook = " ".join(c.get("lifecycle", {}).get("preStop", {}).get("exec", {}).get("command", []))
            check("kill -TERM 1" in hook and "kill -0 1" in hook, f"{overlay}: preStop sends SIGTERM to the server and waits for it ({hook})")
            # Resources.
            res = c.get("resources", {})
            req, lim = res.get("requests", {}), res.get("limits", {})
            check(all(k in req and k in lim for k in ("cpu", "memory")), f"{overlay}: CPU and memory requests and limits ({req}, {lim})")
            check(int(lim.get("nvidia.com/gpu", 0)) >= 1 and str(req.get("nvidia.com/gpu")) == str(lim.get("nvidia.com/gpu")),
                  f"{overlay}: a GPU requested (nvidia.com/gpu {req.get('nvidia.com/gpu')}/{lim.get('nvidia.com/gpu')})")
            # Security context.
            psc, csc = spec.get("securityContext", {}), c.get("securityContext", {})
            check(psc.get("runAsNonRoot") is True and psc.get("runAsUser", 0) > 0 and psc.get("runAsUser") == IMAGE_UID,
                  f"{overlay}: pods run as non-root user {psc.get('runAsUser')} (the image's USER {IMAGE_UID})")
            check(csc.get("readOnlyRootFilesystem") is True and csc.get("allowPrivilegeEscalation") is False
                  and csc.get("capabilities", {}).get("drop") == ["ALL"], f"{overlay}: read-only root, no privilege escalation, no capabilities")
            check(psc.get("seccompProfile", {}).get("type") == "RuntimeDefault", f"{overlay}: the runtime's seccomp profile")
            writable = [p for p, mnt in mounts.items() if not mnt.get("readOnly") and "emptyDir" in vols.get(mnt["name"], {})]
            need = [config.get("pacs_cache", "/tmp"), "/tmp"]
            check(all(any(n == w or n.startswith(w.rstrip("/") + "/") for w in writable) for n in need),
                  f"{overlay}: where the server writes ({need}) is a writable emptyDir ({writable})")
            data_mount = mounts.get(config.get("data"))
            check(data_mount is None or data_mount.get("readOnly") is True, f"{overlay}: the data directory is mounted read-only")
            check(spec.get("automountServiceAccountToken") is False, f"{overlay}: no service account token in the pods")
            # Secrets: every secretKeyRef names a Secret rendered here or the one production makes.
            secrets = {o["metadata"]["name"] for o in by.get("Secret", [])}
            refs = {e["valueFrom"]["secretKeyRef"]["name"] for e in c.get("env", []) if "secretKeyRef" in e.get("valueFrom", {})}
            check(refs and all(n in secrets or n == "cutaway-secrets" for n in refs), f"{overlay}: secret references {sorted(refs)}")
            # Service and routing.
            svc = by["Service"][0]
            sp = svc["spec"]["ports"][0]
            check(matches(svc["spec"]["selector"], labels) and port_of(c, sp["targetPort"]) == port,
                  f"{overlay}: the Service selects the pods and targets the server's port")
            route = by["HTTPRoute"][0]
            backends = [b for rule in route["spec"]["rules"] for b in rule.get("backendRefs", [])]
            check(any(b["name"] == svc["metadata"]["name"] and b.get("port") == sp["port"] for b in backends),
                  f"{overlay}: the HTTPRoute sends to the Service's port")
            check(all(rule.get("timeouts", {}).get("request") == "0s" for rule in route["spec"]["rules"]),
                  f"{overlay}: no request timeout on the route (WebSockets live for hours)")
            btp = by["BackendTrafficPolicy"][0]
            check(any(t["kind"] == "HTTPRoute" and t["name"] == route["metadata"]["name"] for t in btp["spec"]["targetRefs"]),
                  f"{overlay}: the BackendTrafficPolicy is attached to the route")
            ch = btp["spec"].get("loadBalancer", {}).get("consistentHash", {})
            names = [q["name"] for q in ch.get("queryParams", [])]
            check(btp["spec"]["loadBalancer"]["type"] == "ConsistentHash" and ch.get("type") == "QueryParams" and names == [SESSION_PARAM],
                  f"{overlay}: Envoy hashes on the query parameter the clients send ({ch.get('type')} {names})")
            hc = btp["spec"].get("healthCheck", {}).get("active", {}).get("http", {})
            check(hc.get("path") == "/readyz" and http_get(sport, hc["path"])[0] == 200, f"{overlay}: Envoy's health check is /readyz")
            # The server takes the key (a bad one is refused: it reads the parameter).
            hdr = {"Origin": config["allow_origin"][0]} if config.get("allow_origin") else {}
            tok = "&token=t0ken" if env else ""
            bad = ws_handshake_status(sport, f"/ws?{SESSION_PARAM}=bad%20key{tok}", hdr)
            good = ws_handshake_status(sport, f"/ws?{SESSION_PARAM}=Zm9vYmFy_-{tok}", hdr)
            check(bad == 400 and good == 101, f"{overlay}: the server takes a {SESSION_PARAM} key and refuses a malformed one (HTTP {good}, {bad})")
            # Budget, monitor, network policy, autoscaler.
            pdb = by["PodDisruptionBudget"][0]
            check(matches(pdb["spec"]["selector"]["matchLabels"], labels), f"{overlay}: the PodDisruptionBudget selects the pods")
            sm = by["ServiceMonitor"][0]
            ep = sm["spec"]["endpoints"][0]
            # Prometheus sends the Secret's token where the ServiceMonitor names one (the server's
            # /metrics wants it whenever a token is set).
            cred = ep.get("authorization", {}).get("credentials", {})
            scrape = ep["path"] + ("?token=t0ken" if env and cred.get("name") == "cutaway-secrets" and cred.get("key") == "token" else "")
            status, body = http_get(sport, scrape)
            check(matches(sm["spec"]["selector"]["matchLabels"], svc["metadata"]["labels"]) and ep["port"] == sp["name"]
                  and status == 200 and "cutaway_sessions " in body, f"{overlay}: the ServiceMonitor scrapes {ep['path']} on the Service's port")
            np = by["NetworkPolicy"][0]
            allowed = [p["port"] for rule in np["spec"].get("ingress", []) for p in rule.get("ports", [])]
            check(matches(np["spec"]["podSelector"]["matchLabels"], labels) and any(port_of(c, p) == port for p in allowed),
                  f"{overlay}: the NetworkPolicy lets the gateway reach the server's port")
            for so in by.get("ScaledObject", []):
                trig = so["spec"]["triggers"][0]["metadata"]
                metric = re.match(r"\w+\((\w+)", trig["query"])
                check(so["spec"]["scaleTargetRef"]["name"] == dep["metadata"]["name"], f"{overlay}: KEDA scales the Deployment")
                check(metric and f"{metric.group(1)} " in body and float(trig["threshold"]) < config.get("max_sessions", 16),
                      f"{overlay}: KEDA's query uses a metric the server exports ({trig['query']}, below max_sessions)")
                check(so["spec"]["minReplicaCount"] >= 2, f"{overlay}: at least two renderers, so a drain has somewhere to go")
            if overlay == "dev":
                check(spec.get("volumes") and all("persistentVolumeClaim" not in v for v in spec["volumes"]),
                      f"{overlay}: no volume claim (the image's demo volumes)")
                check(dep["spec"]["replicas"] == 1, f"{overlay}: one renderer")
        finally:
            stop_server(proc)
finally:
    shutil.rmtree(tmp, ignore_errors=True)
check.finish("k8s")
