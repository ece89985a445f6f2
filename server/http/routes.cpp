// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/http/routes.hpp"

#include <spdlog/spdlog.h>
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <vector>

#include "kernels/io/io_util.hpp"

namespace cutaway::server {

namespace {

// Compares a presented secret with the expected one in time that depends on their lengths only,
// not on where they first differ.
bool same_secret(const std::string& given, const std::string& expected) {
  volatile unsigned char diff = given.size() != expected.size();
  for (std::size_t i = 0; i < given.size(); ++i)
    diff = diff | static_cast<unsigned char>(
                      given[i] ^ (expected.empty() ? 0 : expected[i % expected.size()]));
  return diff == 0;
}

// The request carries the token (?token=... or Authorization: Bearer ...), or none is set.
bool has_token(const HttpRequest& req, const std::string& token) {
  return token.empty() || same_secret(query(req.target, "token").value_or(""), token) ||
         same_secret(req.authorization, "Bearer " + token);
}

std::string mime(const std::string& path) {
  for (const auto& [ext, type] :
       std::vector<std::pair<std::string, std::string>>{{".html", "text/html"},
                                                        {".js", "text/javascript"},
                                                        {".css", "text/css"},
                                                        {".json", "application/json"},
                                                        {".png", "image/png"},
                                                        {".svg", "image/svg+xml"}})
    if (path.size() >= ext.size() && path.compare(path.size() - ext.size(), ext.size(), ext) == 0)
      return type;
  return "application/octet-stream";
}

// A session key (the `session` query parameter a client keeps across reconnects, which a gateway
// hashes on to bring it back to the same server): 1 to 128 of A-Z a-z 0-9 . _ ~ -.
bool valid_session_key(const std::string& k) {
  return !k.empty() && k.size() <= 128 &&
         k.find_first_not_of(
             "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789._~-") ==
             std::string::npos;
}

std::string path_of(const std::string& target) { return target.substr(0, target.find('?')); }

HttpResponse answer(int status, std::string body, std::string type = "text/plain") {
  HttpResponse r;
  r.status = status;
  r.body = std::move(body);
  r.type = std::move(type);
  return r;
}

}  // namespace

bool same_origin(const std::string& origin, const std::string& host, bool loopback) {
  if (host.empty() || (origin != "http://" + host && origin != "https://" + host)) return false;
  if (!loopback) return true;
  const std::size_t colon = host.rfind(':');
  const std::string name =
      colon == std::string::npos || host.back() == ']' ? host : host.substr(0, colon);
  return name == "localhost" || name == "[::1]" || name.rfind("127.", 0) == 0;
}

std::optional<std::string> query(const std::string& target, const std::string& key) {
  const auto q = target.find('?');
  if (q == std::string::npos) return std::nullopt;
  const std::string rest = target.substr(q + 1);
  for (std::size_t p = 0; p <= rest.size();) {
    const auto amp = rest.find('&', p);
    const std::string kv = rest.substr(p, amp == std::string::npos ? std::string::npos : amp - p);
    const auto eq = kv.find('=');
    if (eq != std::string::npos && kv.substr(0, eq) == key) return kv.substr(eq + 1);
    if (amp == std::string::npos) break;
    p = amp + 1;
  }
  return std::nullopt;
}

std::optional<HttpResponse> refuse_upgrade(const HttpRequest& req, const RouteState& state) {
  const ServerConfig& cfg = state.cfg;
  if (req.probe_only) return answer(503, "too many connections\n");
  if (path_of(req.target) != "/ws") return answer(404, "the API is at /ws\n");
  if (const auto key = query(req.target, "session"); key && !valid_session_key(*key))
    return answer(400, "session: 1 to 128 of A-Z a-z 0-9 . _ ~ -\n");
  if (!has_token(req, cfg.token)) {
    spdlog::info("{}: WebSocket refused: no valid token", req.peer);
    return answer(401, "a token is required: /ws?token=... or Authorization: Bearer ...\n");
  }
  if (!cfg.allowed_origins.empty()) {
    if (std::find(cfg.allowed_origins.begin(), cfg.allowed_origins.end(), req.origin) ==
        cfg.allowed_origins.end()) {
      spdlog::info("{}: WebSocket refused: Origin not allowed (--allow-origin)", req.peer);
      return answer(403, "origin not allowed\n");
    }
  } else if (!req.origin.empty() && !same_origin(req.origin, req.host, state.loopback)) {
    // A browser page of another site (any page the user visits can open a WebSocket to a
    // loopback server): refused unless --allow-origin names it.
    spdlog::info(
        "{}: WebSocket refused: Origin is not this server's page (--allow-origin to allow one)",
        req.peer);
    return answer(
        403,
        "origin not allowed: only this server's own page may open the API (start the server with "
        "--allow-origin to allow another)\n");
  }
  return std::nullopt;
}

HttpResponse route(const HttpRequest& req, const RouteState& state) {
  const ServerConfig& cfg = state.cfg;
  const std::string path = path_of(req.target);
  const bool probe = path == "/healthz" || path == "/readyz" || path == "/metrics";
  if (req.probe_only && !probe) {
    HttpResponse r = answer(503, "too many connections\n");
    r.close = true;
    return r;
  }
  HttpResponse r = [&] {
    if (req.method != "GET" && req.method != "HEAD") return answer(405, "GET only\n");
    if (path == "/healthz") {
      // Failing while a frame has made no progress for longer than --render-timeout-s: a liveness
      // probe then restarts a server whose GPU stopped finishing frames. A long frame that makes
      // progress (the CPU's tiles) is one slow session, not a stuck process.
      const auto [start, oldest] =
          state.stalled ? state.stalled() : std::pair<std::uint64_t, double>{0, 0};
      if (cfg.render_timeout_s > 0 && oldest > cfg.render_timeout_s) {
        char text[128];
        std::snprintf(text, sizeof text,
                      "a frame has made no progress for %.1f s (--render-timeout-s %g s)", oldest,
                      cfg.render_timeout_s);
        if (!state.stuck_logged || state.stuck_logged->exchange(start) != start)
          spdlog::error("/healthz fails: {}", text);
        return answer(503, std::string(text) + "\n");
      }
      return answer(200, "ok\n");
    }
    if (path == "/readyz") {
      const bool ready = state.ready && state.ready();
      return answer(ready ? 200 : 503, ready ? "ready\n" : "not ready\n");
    }
    if (path == "/metrics") {
      // With a token set, the counters are the operator's too.
      if (!has_token(req, cfg.token))
        return answer(401,
                      "a token is required: /metrics?token=... or Authorization: Bearer ...\n");
      return answer(200, state.metrics ? state.metrics() : std::string(),
                    "text/plain; version=0.0.4");
    }
    // Static files of the web client, confined to its folder.
    if (!cfg.web_root.empty()) {
      std::error_code e;
      const auto file =
          io::path_within(cfg.web_root, "." + (path == "/" ? std::string("/index.html") : path));
      if (file && std::filesystem::is_regular_file(*file, e)) {
        std::ifstream in(*file, std::ios::binary);
        std::string body((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        return answer(200, std::move(body), mime(*file));
      }
    }
    return answer(404, "not found\n");
  }();
  r.close = req.probe_only;  // a probe from the reserve asks once
  return r;
}

}  // namespace cutaway::server
