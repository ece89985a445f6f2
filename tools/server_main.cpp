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
#include <map>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <thread>
#include <vector>

#include "kernels/core/error.hpp"
#include "protocol/scene_json.hpp"
#include "server/http/config.hpp"
#include "server/http/server.hpp"
#include "tools/cli.hpp"

using namespace cutaway;

namespace {

// A setting's flag: its key with '-' for '_'.
std::string flag_of(std::string key) {
  std::replace(key.begin(), key.end(), '_', '-');
  return key;
}

// The flags as a --config document: one parser checks both.
nlohmann::json flags_as_config(const cli::Args& a) {
  nlohmann::json j = nlohmann::json::object();
  for (const server::Setting& s : server::settings()) {
    const std::string f = flag_of(s.key);
    if (!s.flag || !a.has(f)) continue;
    if (s.kind == server::Setting::Kind::List) {
      nlohmann::json list = nlohmann::json::array();
      for (const std::string& v : a.all(f))
        for (const std::string& item : cli::split(v, ','))
          if (!item.empty()) list.push_back(item);
      j[s.key] = list;
    } else if (s.kind == server::Setting::Kind::Number) {
      const std::string v = a.get(f);
      char* end = nullptr;
      const double d = std::strtod(v.c_str(), &end);
      j[s.key] = v.empty() || *end ? nlohmann::json(v) : nlohmann::json(d);  // a non-number is refused by name
    } else {
      j[s.key] = a.get(f);
    }
  }
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::vector<std::string> options = {"config"};
    for (const server::Setting& s : server::settings())
      if (s.flag) options.push_back(flag_of(s.key));
    std::map<std::string, std::string> renamed;
    for (const auto& [old_key, new_key] : server::renamed_settings()) renamed[flag_of(old_key)] = flag_of(new_key);
    const cli::Args a(argc, argv, {"help"}, options, renamed);
    if (a.has("help")) {
      std::cout << server::server_usage();
      return 0;
    }
    server::ServerConfig cfg;
    std::vector<std::string> notes;
    if (a.has("config")) {
      const std::string path = a.get("config");
      nlohmann::json doc;
      try {
        doc = nlohmann::json::parse(cli::read_text(path));
      } catch (const nlohmann::json::exception& e) {
        throw InvalidArgument("--config " + path + ": not JSON: " + e.what());
      }
      try {
        notes = server::apply_config(cfg, doc, std::filesystem::path(path).parent_path().string());
      } catch (const ProtocolError& e) {
        throw InvalidArgument("--config " + path + ": " + e.what());
      }
    }
    // Flags override the file; one parser checks both.
    try {
      server::apply_config(cfg, flags_as_config(a), "");
    } catch (const ProtocolError& e) {
      throw InvalidArgument("--" + flag_of(e.field().substr(e.field().find('.') + 1)) + ": " + e.message());
    }
    server::setup_logging(cfg.log_format, cfg.log_level);
    for (const std::string& n : notes) spdlog::warn("--config {}: {}", a.get("config"), n);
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
