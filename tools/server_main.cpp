// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// cutaway-server: the WebSocket service (protocol/PROTOCOL.md).

#include <csignal>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <thread>

#include "kernels/core/error.hpp"
#include "server/http/server.hpp"
#include "tools/cli.hpp"

using namespace cutaway;

namespace {

const char* kUsage = R"(cutaway-server: serve volumes to browser and scripted clients over WebSocket

  --port N               TCP port (default 8080; 0: any free port)
  --bind ADDR            address to listen on (default 127.0.0.1)
  --data DIR             volumes offered besides phantom:N (names resolve only inside DIR)
  --web-root DIR         the web client's files, served at /
  --backend NAME         cpu | cuda | auto (default auto)
  --token T              require ?token=T (or Authorization: Bearer T) on /ws
  --allow-origin O       accept WebSocket handshakes only from this Origin (repeatable)
  --max-sessions N       refuse sessions beyond N (default 16)
  --max-in-flight N      unacknowledged frames per session (default 2)
  --memory-budget MIB    volumes loaded at once, MiB (default 8192); an open past it is refused
  --idle-timeout S       close sessions that send nothing for S seconds (default 900)
  --scene FILE           a scene document every new session starts with
  --config FILE          the same settings as JSON: {"port": 8080, "data": "...", ...}
)";

}  // namespace

int main(int argc, char** argv) {
  try {
    const cli::Args a(argc, argv, {"help"},
                      {"port", "bind", "data", "web-root", "backend", "token", "allow-origin", "max-sessions",
                       "max-in-flight", "scene", "config", "memory-budget", "idle-timeout"});
    if (a.has("help")) {
      std::cout << kUsage;
      return 0;
    }
    server::ServerConfig cfg;
    if (a.has("config")) {
      const nlohmann::json j = nlohmann::json::parse(cli::read_text(a.get("config")));
      for (auto it = j.begin(); it != j.end(); ++it) {
        const std::string& k = it.key();
        if (k == "port") cfg.port = it->get<int>();
        else if (k == "bind") cfg.bind = it->get<std::string>();
        else if (k == "data") cfg.data_dir = it->get<std::string>();
        else if (k == "web_root") cfg.web_root = it->get<std::string>();
        else if (k == "backend") cfg.backend = it->get<std::string>();
        else if (k == "token") cfg.token = it->get<std::string>();
        else if (k == "allow_origins") cfg.allowed_origins = it->get<std::vector<std::string>>();
        else if (k == "max_sessions") cfg.max_sessions = it->get<int>();
        else if (k == "max_in_flight") cfg.max_in_flight = it->get<int>();
        else if (k == "memory_budget_mib") cfg.memory_budget_bytes = it->get<std::uint64_t>() << 20;
        else if (k == "idle_timeout") cfg.idle_timeout_s = it->get<double>();
        else if (k == "scene")
          cfg.demo_scene = nlohmann::json{{"id", 0}, {"type", "set_scene"}, {"scene", nlohmann::json::parse(cli::read_text(it->get<std::string>()))}}.dump();
        else throw InvalidArgument("--config: unknown setting '" + k + "'");
      }
    }
    if (a.has("port")) cfg.port = int(a.number("port", 8080, 0, 65535));
    if (a.has("bind")) cfg.bind = a.get("bind");
    if (a.has("data")) cfg.data_dir = a.get("data");
    if (a.has("web-root")) cfg.web_root = a.get("web-root");
    if (a.has("backend")) cfg.backend = a.get("backend");
    if (a.has("token")) cfg.token = a.get("token");
    for (const auto& o : a.all("allow-origin")) cfg.allowed_origins.push_back(o);
    if (a.has("max-sessions")) cfg.max_sessions = int(a.number("max-sessions", 16, 1, 10000));
    if (a.has("max-in-flight")) cfg.max_in_flight = int(a.number("max-in-flight", 2, 1, 64));
    if (a.has("memory-budget")) cfg.memory_budget_bytes = std::uint64_t(a.number("memory-budget", 8192, 1, 1 << 24)) << 20;
    if (a.has("idle-timeout")) cfg.idle_timeout_s = a.number("idle-timeout", 900, 1, 1e7);
    if (a.has("scene")) {
      // Sessions start from the document: sent to each as its first set_scene request.
      const nlohmann::json doc = nlohmann::json::parse(cli::read_text(a.get("scene")));
      cfg.demo_scene = nlohmann::json{{"id", 0}, {"type", "set_scene"}, {"scene", doc}}.dump();
    }
    server::Server srv(cfg);
    // SIGTERM and SIGINT: stop accepting, close sessions with 1001, exit.
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
    std::thread signals([&] {
      int sig = 0;
      sigwait(&set, &sig);
      spdlog::info("signal {}: draining", sig);
      srv.stop();
    });
    signals.detach();
    srv.run();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cutaway-server: %s\n", e.what());
    return 2;
  }
}
