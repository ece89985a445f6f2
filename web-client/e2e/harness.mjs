// SPDX-License-Identifier: Apache-2.0
// What the browser tests share: a free port, the real cutaway-server (CPU backend) on the demo
// scene serving the built web client, and its SIGTERM.
import { spawn } from "node:child_process";
import { createServer } from "node:net";
import path from "node:path";
import { fileURLToPath } from "node:url";

export const root = path.resolve(path.dirname(fileURLToPath(import.meta.url)), "../..");

export function freePort() {
  return new Promise((resolve) => {
    const s = createServer();
    s.listen(0, "127.0.0.1", () => {
      const p = s.address().port;
      s.close(() => resolve(p));
    });
  });
}

// Resolves once the server listens; p.log collects its stdout.
export function startServer(serverBin, port, extra = []) {
  const p = spawn(serverBin, ["--port", String(port), "--backend", "cpu", "--web-root", path.join(root, "web-client/public"),
    "--scene", path.join(root, "protocol/examples/demo_scene.json"), "--drain-timeout-s", "15", ...extra], { stdio: ["ignore", "pipe", "pipe"] });
  p.log = "";
  p.stdout.on("data", (d) => (p.log += String(d)));
  p.stderr.on("data", (d) => process.stderr.write(`[server] ${d}`));
  return new Promise((resolve, reject) => {
    p.stdout.on("data", (d) => {
      if (String(d).includes("listening")) resolve(p);
    });
    p.on("exit", (c) => reject(new Error(`server exited ${c}`)));
  });
}

export function stopServer(p) {
  return new Promise((resolve) => {
    if (p.exitCode !== null) return resolve(p.exitCode);
    p.removeAllListeners("exit");
    p.on("exit", resolve);
    p.kill("SIGTERM");
  });
}
