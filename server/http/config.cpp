// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/http/config.hpp"

#include <filesystem>
#include <fstream>
#include <sstream>
#include <spdlog/pattern_formatter.h>
#include <spdlog/spdlog.h>

#include "kernels/core/error.hpp"
#include "protocol/json_checks.hpp"

namespace cutaway::server {

namespace jc = json_checks;

namespace {

std::string path_in(const std::string& base, const std::string& p) {
  if (p.empty() || std::filesystem::path(p).is_absolute() || base.empty()) return p;
  return (std::filesystem::path(base) / p).lexically_normal().string();
}

nlohmann::json read_json_file(const std::string& path, const std::string& field) {
  std::ifstream in(path);
  if (!in) throw ProtocolError(field, "cannot read '" + path + "'");
  std::stringstream ss;
  ss << in.rdbuf();
  try {
    return nlohmann::json::parse(ss.str());
  } catch (const nlohmann::json::exception& e) {
    throw ProtocolError(field, "'" + path + "' is not JSON: " + e.what());
  }
}

// The message of a log record as a JSON string's body.
class JsonEscapedMessage final : public spdlog::custom_flag_formatter {
 public:
  void format(const spdlog::details::log_msg& msg, const std::tm&, spdlog::memory_buf_t& dest) override {
    const std::string s = nlohmann::json(std::string(msg.payload.data(), msg.payload.size()))
                              .dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
    dest.append(s.data() + 1, s.data() + s.size() - 1);  // without the quotes
  }
  std::unique_ptr<custom_flag_formatter> clone() const override { return std::make_unique<JsonEscapedMessage>(); }
};

}  // namespace

void apply_config(ServerConfig& cfg, const nlohmann::json& doc, const std::string& base_dir) {
  jc::only_keys(doc, "config",
                {"port", "bind", "data", "web_root", "backend", "token", "allow_origins", "max_sessions",
                 "max_in_flight", "max_requests_per_s", "gpu_memory_budget", "memory_budget", "idle_timeout",
                 "scene", "jpeg", "encode_threads", "render_threads", "io_threads", "pacs_url", "pacs_user", "pacs_password",
                 "pacs_token", "pacs_cache", "pacs_cache_mb", "pacs_timeout", "drain_seconds", "instance", "max_connections",
                 "max_connections_per_ip", "handshake_timeout", "render_timeout", "max_frame_samples", "max_queued_mib"});
  auto num = [&](const char* k, double lo, double hi) { return jc::number(doc[k], std::string("config.") + k, lo, hi); };
  auto str = [&](const char* k) { return jc::string(doc[k], std::string("config.") + k); };
  for (auto it = doc.begin(); it != doc.end(); ++it) {
    const std::string& k = it.key();
    const char* key = k.c_str();
    if (k == "port") cfg.port = int(num(key, 0, 65535));
    else if (k == "bind") cfg.bind = str(key);
    else if (k == "data") cfg.data_dir = path_in(base_dir, str(key));
    else if (k == "web_root") cfg.web_root = path_in(base_dir, str(key));
    else if (k == "backend") {
      cfg.backend = str(key);
      if (cfg.backend != "cpu" && cfg.backend != "cuda" && cfg.backend != "auto")
        throw ProtocolError("config.backend", "must be one of cpu, cuda, auto");
    } else if (k == "token") cfg.token = str(key);
    else if (k == "allow_origins") {
      if (!it->is_array()) throw ProtocolError("config.allow_origins", "must be an array of strings");
      cfg.allowed_origins.clear();
      for (std::size_t i = 0; i < it->size(); ++i)
        cfg.allowed_origins.push_back(jc::string((*it)[i], "config.allow_origins[" + std::to_string(i) + "]"));
    } else if (k == "max_sessions") cfg.max_sessions = int(num(key, 1, 10000));
    else if (k == "max_in_flight") cfg.max_in_flight = int(num(key, 1, 64));
    else if (k == "max_requests_per_s") cfg.max_requests_per_s = int(num(key, 1, 100000));
    else if (k == "gpu_memory_budget" || k == "memory_budget") cfg.memory_budget_bytes = std::uint64_t(num(key, 1, 1 << 24)) << 20;
    else if (k == "idle_timeout") cfg.idle_timeout_s = num(key, 1, 1e7);
    else if (k == "render_timeout") cfg.render_timeout_s = num(key, 0, 1e7);
    else if (k == "max_frame_samples") cfg.max_frame_samples = num(key, 1e6, 1e15);
    else if (k == "max_queued_mib") cfg.max_queued_bytes = std::uint64_t(num(key, 1, 4096)) << 20;
    else if (k == "scene") cfg.demo_scene = start_scene_request(read_json_file(path_in(base_dir, str(key)), "config.scene"));
    else if (k == "jpeg") {
      cfg.jpeg = str(key);
      if (cfg.jpeg != "auto" && cfg.jpeg != "cpu" && cfg.jpeg != "gpu")
        throw ProtocolError("config.jpeg", "must be one of auto, cpu, gpu");
    } else if (k == "encode_threads") cfg.encode_threads = int(num(key, 0, 256));
    else if (k == "render_threads") cfg.render_threads = int(num(key, 0, 64));
    else if (k == "io_threads") cfg.io_threads = int(num(key, 0, 64));
    else if (k == "pacs_url") cfg.pacs_url = str(key);
    else if (k == "pacs_user") cfg.pacs_user = str(key);
    else if (k == "pacs_password") cfg.pacs_password = str(key);
    else if (k == "pacs_token") cfg.pacs_token = str(key);
    else if (k == "pacs_cache") cfg.pacs_cache_dir = path_in(base_dir, str(key));
    else if (k == "pacs_cache_mb") cfg.pacs_cache_bytes = std::uint64_t(num(key, 1, 1 << 24)) << 20;
    else if (k == "pacs_timeout") cfg.pacs_timeout_s = num(key, 0.1, 3600);
    else if (k == "drain_seconds") cfg.drain_s = num(key, 0, 3600);
    else if (k == "max_connections") cfg.max_connections = int(num(key, 1, 1e6));
    else if (k == "max_connections_per_ip") cfg.max_connections_per_ip = int(num(key, 0, 1e6));
    else if (k == "handshake_timeout") cfg.handshake_timeout_s = num(key, 0.1, 3600);
    else if (k == "instance") {
      cfg.instance = str(key);
      if (cfg.instance.size() > 253 || cfg.instance.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789.-_") != std::string::npos)
        throw ProtocolError("config.instance", "must be at most 253 letters, digits, '.', '-' or '_'");
    }
  }
}

std::string start_scene_request(const nlohmann::json& scene) {
  return nlohmann::json{{"id", 0}, {"type", "set_scene"}, {"scene", scene}}.dump();
}

void setup_logging(const std::string& format, const std::string& level) {
  const spdlog::level::level_enum l = spdlog::level::from_str(level);
  if (l == spdlog::level::off && level != "off")
    throw InvalidArgument("--log-level: unknown level '" + level + "' (trace, debug, info, warn, error, off)");
  spdlog::set_level(l);
  spdlog::set_formatter(log_formatter(format));
}

std::unique_ptr<spdlog::formatter> log_formatter(const std::string& format) {
  if (format == "text") return std::make_unique<spdlog::pattern_formatter>();
  if (format != "json") throw InvalidArgument("--log-format: must be text or json");
  auto f = std::make_unique<spdlog::pattern_formatter>();
  f->add_flag<JsonEscapedMessage>('*');
  f->set_pattern(R"({"time":"%Y-%m-%dT%H:%M:%S.%f%z","level":"%l","thread":%t,"msg":"%*"})");
  return f;
}

}  // namespace cutaway::server
