// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// cutaway-server: the WebSocket service (protocol/PROTOCOL.md).

#include <algorithm>
#include <chrono>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <thread>

#include "kernels/core/error.hpp"
#include "protocol/scene_json.hpp"
#include "server/http/config.hpp"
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
  --token T              require ?token=T (or Authorization: Bearer T) on /ws (or the
                         environment's CUTAWAY_TOKEN, which keeps it out of the process list)
  --allow-origin O       accept WebSocket handshakes only from this Origin (repeatable); without
                         it, a browser page may open the API only from this server's own page
  --max-sessions N       refuse sessions beyond N (default 16)
  --max-in-flight N      unacknowledged frames per session (default 2)
  --gpu-memory-budget MIB  volumes loaded at once, MiB (default 8192; each has one GPU copy of
                         its size); an open past it is refused (--memory-budget: the same)
  --jpeg auto|cpu|gpu    where frames are encoded (auto: nvJPEG on the GPU where built, else CPU)
  --encode-threads N     CPU JPEG threads (default min(4, cores))
  --render-threads N     threads rendering sessions at once (default 4 with cuda, 1 with cpu)
  --io-threads N         threads running the network loop (default 2)
  --pacs URL             a PACS's DICOMweb root (http://HOST:PORT/dicom-web): pacs_search requests
                         and pacs:STUDY/SERIES volumes; credentials from the config file
                         (pacs_user, pacs_password or pacs_token) or the environment
                         (CUTAWAY_PACS_USER, CUTAWAY_PACS_PASSWORD, CUTAWAY_PACS_TOKEN), never flags
  --pacs-cache DIR       where fetched series are kept (default <temp>/cutaway-pacs)
  --pacs-cache-mb N      its bound, MiB (default 4096; the oldest series go first)
  --log-format text|json  log lines as text (default) or JSON objects
  --log-level L          trace, debug, info (default), warn, error
  --max-requests-per-s N  commands a session may send per second (default 400; frame_ack is free)
  --idle-timeout S       close sessions that send nothing for S seconds (default 900)
  --render-timeout S     /healthz answers 503 while a frame has made no progress for more than
                         S seconds (default 120; 0: never), so a liveness probe restarts a stuck GPU
  --max-frame-samples N  the most one frame may cost, in nominal samples (pixels times samples
                         along a ray through the volume; default 4e9): a size, quality or volume
                         past it is refused at receipt, naming the limit
  --max-queued-mib N     replies and frames a connection may leave unread (default 16); past it
                         the connection is closed and its session freed
  --scene FILE           a scene document every new session starts with
  --drain-seconds S      on SIGTERM, keep serving open sessions for up to S seconds (default 20)
                         while /readyz answers 503 and clients move; a second SIGTERM ends it
  --instance NAME        this server's name in hello acks (default: the host name)
  --max-connections N    connections open at once (default 4096); beyond, 503 and closed
  --max-connections-per-ip N  the same per client address (default 64; 0: no cap)
  --handshake-timeout S  a request header or WebSocket handshake must arrive within S seconds
                         (default 10)
  --config FILE          the same settings as JSON, keys with _ for -: {"port": 8080,
                         "data": "volumes", "gpu_memory_budget": 4096, ...}; relative paths
                         are the file's; flags given as well override the file
)";

// The flags as a --config document (keys with _ for -).
nlohmann::json flags_as_config(const cli::Args& a) {
  auto key = [](std::string k) {
    std::replace(k.begin(), k.end(), '-', '_');
    return k;
  };
  nlohmann::json j = nlohmann::json::object();
  for (const char* k : {"bind", "data", "web-root", "backend", "token", "jpeg", "scene", "pacs-cache", "instance"})
    if (a.has(k)) j[key(k)] = a.get(k);
  for (const char* k : {"port", "max-sessions", "max-in-flight", "gpu-memory-budget", "memory-budget", "idle-timeout",
                        "encode-threads", "render-threads", "io-threads", "max-requests-per-s", "pacs-cache-mb", "drain-seconds",
                        "max-connections", "max-connections-per-ip", "handshake-timeout", "render-timeout",
                        "max-frame-samples", "max-queued-mib"})
    if (a.has(k)) {
      const std::string v = a.get(k);
      char* end = nullptr;
      const double d = std::strtod(v.c_str(), &end);
      j[key(k)] = v.empty() || *end ? nlohmann::json(v) : nlohmann::json(d);  // a non-number is refused by name
    }
  if (a.has("allow-origin")) j["allow_origins"] = a.all("allow-origin");
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const cli::Args a(argc, argv, {"help"},
                      {"port", "bind", "data", "web-root", "backend", "token", "allow-origin", "max-sessions",
                       "max-in-flight", "scene", "config", "gpu-memory-budget", "memory-budget", "idle-timeout", "jpeg",
                       "encode-threads", "render-threads", "io-threads", "log-format", "log-level", "max-requests-per-s",
                       "pacs", "pacs-cache", "pacs-cache-mb", "drain-seconds", "instance",
                       "max-connections", "max-connections-per-ip", "handshake-timeout", "render-timeout",
                       "max-frame-samples", "max-queued-mib"});
    if (a.has("help")) {
      std::cout << kUsage;
      return 0;
    }
    server::setup_logging(a.get("log-format", "text"), a.get("log-level", "info"));
    server::ServerConfig cfg;
    if (a.has("config")) {
      const std::string path = a.get("config");
      nlohmann::json doc;
      try {
        doc = nlohmann::json::parse(cli::read_text(path));
      } catch (const nlohmann::json::exception& e) {
        throw InvalidArgument("--config " + path + ": not JSON: " + e.what());
      }
      try {
        server::apply_config(cfg, doc, std::filesystem::path(path).parent_path().string());
      } catch (const ProtocolError& e) {
        throw InvalidArgument("--config " + path + ": " + e.what());
      }
    }
    // Flags override the file; one parser checks both.
    try {
      server::apply_config(cfg, flags_as_config(a), "");
    } catch (const ProtocolError& e) {
      std::string flag = e.field().substr(e.field().find('.') + 1);
      std::replace(flag.begin(), flag.end(), '_', '-');
      throw InvalidArgument("--" + flag + ": " + e.message());
    }
    if (a.has("pacs")) cfg.pacs_url = a.get("pacs");
    // PACS credentials from the environment where the config file gave none.
    for (auto [var, field] : {std::pair<const char*, std::string*>{"CUTAWAY_PACS_USER", &cfg.pacs_user},
                              {"CUTAWAY_PACS_PASSWORD", &cfg.pacs_password}, {"CUTAWAY_PACS_TOKEN", &cfg.pacs_token}})
      if (const char* v = std::getenv(var); v && field->empty()) *field = v;
    if (const char* v = std::getenv("CUTAWAY_TOKEN"); v && *v && cfg.token.empty()) cfg.token = v;
    server::Server srv(cfg);
    // SIGTERM and SIGINT: the first drains (sessions told to move, then closed with 1001), a
    // second ends the drain at once. The signals are blocked in every thread and taken here, which
    // also works where the server is a container's PID 1 (blocked signals reach it).
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);
    // Whatever holds the server up (a frame that does not end, a library's thread), the process
    // is gone within the drain time and a grace period of the first signal: a watchdog ends it.
    const double grace_s = cfg.drain_s + 15;
    std::thread signals([&srv, set, grace_s]() mutable {
      for (int n = 0;; ++n) {
        int sig = 0;
        sigwait(&set, &sig);
        if (n == 0) {
          spdlog::info("signal {}: draining", sig);
          std::thread([grace_s] {
            std::this_thread::sleep_for(std::chrono::milliseconds(std::int64_t(grace_s * 1000)));
            spdlog::error("not stopped {} s after the signal: exiting now", grace_s);
            spdlog::shutdown();
            std::_Exit(1);
          }).detach();
          srv.drain();
        } else {
          spdlog::info("signal {}: stopping now", sig);
          srv.stop();
        }
      }
    });
    signals.detach();
    srv.run();
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cutaway-server: %s\n", e.what());
    return 2;
  }
}
