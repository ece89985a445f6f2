// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// HTTP routing of cutaway-server as plain functions (no Beast): which WebSocket upgrades go on,
// and the answer to every other request (probes, /metrics, the web client's files). The
// connections (server.cpp) read and write; these decide, and the tests call them directly.

#include <atomic>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <utility>

#include "server/http/server.hpp"

namespace cutaway::server {

struct HttpRequest {
  std::string method = "GET";
  std::string target;  // path and query
  std::string authorization, origin, host;
  bool upgrade = false;     // asks for a WebSocket
  bool probe_only = false;  // admitted from the reserve over the connection caps: probes only
  std::string peer;         // the client's address, for the log
};

struct HttpResponse {
  int status = 200;
  std::string body;
  std::string type = "text/plain";
  bool close = false;  // close the connection after this answer
};

// What routing reads of the running server.
struct RouteState {
  const ServerConfig& cfg;
  bool loopback = false;                                      // bound to a loopback address
  std::function<std::pair<std::uint64_t, double>()> stalled;  // Scheduler::stalled
  std::function<bool()> ready;                                // not draining, below max_sessions
  std::function<std::string()> metrics;                       // the /metrics text
  std::atomic<std::uint64_t>* stuck_logged = nullptr;  // the stalled frame /healthz last logged
};

// Why a WebSocket upgrade is refused (the answer to send), or nothing where it may go on: the
// path, the session key, the token, and the Origin (--allow-origin's list, or else only this
// server's own page; clients that send no Origin are scripts and go on).
std::optional<HttpResponse> refuse_upgrade(const HttpRequest& req, const RouteState& state);

// The answer to a request that is not an upgrade.
HttpResponse route(const HttpRequest& req, const RouteState& state);

// Whether a browser's Origin is this server's own page for the Host it asked ("http://HOST" or
// "https://HOST"); bound to loopback, the Host must be a loopback name too (DNS rebinding).
bool same_origin(const std::string& origin, const std::string& host, bool loopback);

// Query parameter `key` of a target; nothing where it is absent.
std::optional<std::string> query(const std::string& target, const std::string& key);

}  // namespace cutaway::server
