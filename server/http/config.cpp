// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/http/config.hpp"

#include <filesystem>
#include <set>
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

const std::vector<Setting>& settings() {
  using K = Setting::Kind;
  static const std::vector<Setting> t = {
      {"port", K::Number, true, "8080"},
      {"bind", K::Text, true, "\"127.0.0.1\""},
      {"data", K::Text, true, "\"volumes\""},
      {"web_root", K::Text, true, "\"web-client/public\""},
      {"backend", K::Text, true, "\"auto\""},
      {"token", K::Text, true, "\"s3cret\""},
      {"allow_origin", K::List, true, "[\"https://viewer.example.org\"]"},
      {"max_sessions", K::Number, true, "16"},
      {"max_in_flight", K::Number, true, "2"},
      {"max_requests_per_s", K::Number, true, "400"},
      {"gpu_memory_budget_mib", K::Number, true, "8192"},
      {"idle_timeout_s", K::Number, true, "900"},
      {"render_timeout_s", K::Number, true, "120"},
      {"max_frame_samples", K::Number, true, "4e9"},
      {"max_queued_mib", K::Number, true, "16"},
      {"scene", K::Text, true, "\"scene.json\""},
      {"jpeg", K::Text, true, "\"auto\""},
      {"encode_threads", K::Number, true, "4"},
      {"render_threads", K::Number, true, "4"},
      {"io_threads", K::Number, true, "2"},
      {"pacs_url", K::Text, true, "\"http://127.0.0.1:8042/dicom-web\""},
      // Credentials: the file or the environment, never a flag (the process list shows flags).
      {"pacs_user", K::Text, false, "\"viewer\""},
      {"pacs_password", K::Text, false, "\"s3cret\""},
      {"pacs_token", K::Text, false, "\"s3cret\""},
      {"pacs_cache", K::Text, true, "\"/var/cache/cutaway-pacs\""},
      {"pacs_cache_mib", K::Number, true, "4096"},
      {"pacs_timeout_s", K::Number, true, "60"},
      {"drain_timeout_s", K::Number, true, "20"},
      {"instance", K::Text, true, "\"cutaway-0\""},
      {"max_connections", K::Number, true, "4096"},
      {"max_connections_per_ip", K::Number, true, "64"},
      {"handshake_timeout_s", K::Number, true, "10"},
      {"log_format", K::Text, true, "\"text\""},
      {"log_level", K::Text, true, "\"info\""},
  };
  return t;
}

const std::map<std::string, std::string>& renamed_settings() {
  static const std::map<std::string, std::string> m = {
      {"allow_origins", "allow_origin"},         {"gpu_memory_budget", "gpu_memory_budget_mib"},
      {"memory_budget", "gpu_memory_budget_mib"}, {"idle_timeout", "idle_timeout_s"},
      {"render_timeout", "render_timeout_s"},     {"pacs", "pacs_url"},
      {"pacs_cache_mb", "pacs_cache_mib"},        {"pacs_timeout", "pacs_timeout_s"},
      {"drain_seconds", "drain_timeout_s"},       {"handshake_timeout", "handshake_timeout_s"},
  };
  return m;
}

std::vector<std::string> apply_config(ServerConfig& cfg, const nlohmann::json& given, const std::string& base_dir) {
  if (!given.is_object()) throw ProtocolError("config", "must be a JSON object");
  // Old spellings first: each becomes its new key, with a note (both given: an error, as in a
  // request).
  std::vector<std::string> notes;
  nlohmann::json doc = nlohmann::json::object();
  for (auto it = given.begin(); it != given.end(); ++it) {
    const auto r = renamed_settings().find(it.key());
    if (r == renamed_settings().end()) {
      doc[it.key()] = it.value();
      continue;
    }
    if (given.contains(r->second))
      throw ProtocolError("config." + it.key(), "give " + r->second + " only (" + it.key() + " is its old name)");
    notes.push_back("'" + it.key() + "' is deprecated: use '" + r->second + "'");
    doc[r->second] = it.value();
  }
  std::set<std::string> keys;
  for (const Setting& s : settings()) keys.insert(s.key);
  jc::only_keys(doc, "config", keys);
  auto num = [&](const char* k, double lo, double hi) { return jc::number(doc[k], std::string("config.") + k, lo, hi); };
  auto str = [&](const char* k) { return jc::string(doc[k], std::string("config.") + k); };
  auto one_of = [&](const char* k, std::initializer_list<const char*> allowed) {
    std::string v = str(k), list;
    for (const char* a : allowed) {
      if (v == a) return v;
      list += list.empty() ? a : std::string(", ") + a;
    }
    throw ProtocolError(std::string("config.") + k, "must be one of " + list);
  };
  for (auto it = doc.begin(); it != doc.end(); ++it) {
    const std::string& k = it.key();
    const char* key = k.c_str();
    if (k == "port") cfg.port = int(num(key, 0, 65535));
    else if (k == "bind") cfg.bind = str(key);
    else if (k == "data") cfg.data_dir = path_in(base_dir, str(key));
    else if (k == "web_root") cfg.web_root = path_in(base_dir, str(key));
    else if (k == "backend") cfg.backend = one_of(key, {"cpu", "cuda", "auto"});
    else if (k == "token") cfg.token = str(key);
    else if (k == "allow_origin") {
      if (!it->is_array()) throw ProtocolError("config.allow_origin", "must be an array of strings");
      cfg.allowed_origins.clear();
      for (std::size_t i = 0; i < it->size(); ++i)
        cfg.allowed_origins.push_back(jc::string((*it)[i], "config.allow_origin[" + std::to_string(i) + "]"));
    } else if (k == "max_sessions") cfg.max_sessions = int(num(key, 1, 10000));
    else if (k == "max_in_flight") cfg.max_in_flight = int(num(key, 1, 64));
    else if (k == "max_requests_per_s") cfg.max_requests_per_s = int(num(key, 1, 100000));
    else if (k == "gpu_memory_budget_mib") cfg.memory_budget_bytes = std::uint64_t(num(key, 1, 1 << 24)) << 20;
    else if (k == "idle_timeout_s") cfg.idle_timeout_s = num(key, 1, 1e7);
    else if (k == "render_timeout_s") cfg.render_timeout_s = num(key, 0, 1e7);
    else if (k == "max_frame_samples") cfg.max_frame_samples = num(key, 1e6, 1e15);
    else if (k == "max_queued_mib") cfg.max_queued_bytes = std::uint64_t(num(key, 1, 4096)) << 20;
    else if (k == "scene") cfg.demo_scene = start_scene_request(read_json_file(path_in(base_dir, str(key)), "config.scene"));
    else if (k == "jpeg") cfg.jpeg = one_of(key, {"auto", "cpu", "gpu"});
    else if (k == "encode_threads") cfg.encode_threads = int(num(key, 0, 256));
    else if (k == "render_threads") cfg.render_threads = int(num(key, 0, 64));
    else if (k == "io_threads") cfg.io_threads = int(num(key, 0, 64));
    else if (k == "pacs_url") cfg.pacs_url = str(key);
    else if (k == "pacs_user") cfg.pacs_user = str(key);
    else if (k == "pacs_password") cfg.pacs_password = str(key);
    else if (k == "pacs_token") cfg.pacs_token = str(key);
    else if (k == "pacs_cache") cfg.pacs_cache_dir = path_in(base_dir, str(key));
    else if (k == "pacs_cache_mib") cfg.pacs_cache_bytes = std::uint64_t(num(key, 1, 1 << 24)) << 20;
    else if (k == "pacs_timeout_s") cfg.pacs_timeout_s = num(key, 0.1, 3600);
    else if (k == "drain_timeout_s") cfg.drain_s = num(key, 0, 3600);
    else if (k == "max_connections") cfg.max_connections = int(num(key, 1, 1e6));
    else if (k == "max_connections_per_ip") cfg.max_connections_per_ip = int(num(key, 0, 1e6));
    else if (k == "handshake_timeout_s") cfg.handshake_timeout_s = num(key, 0.1, 3600);
    else if (k == "log_format") cfg.log_format = one_of(key, {"text", "json"});
    else if (k == "log_level") cfg.log_level = one_of(key, {"trace", "debug", "info", "warn", "error", "off"});
    else if (k == "instance") {
      cfg.instance = str(key);
      if (cfg.instance.size() > 253 || cfg.instance.find_first_not_of("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789.-_") != std::string::npos)
        throw ProtocolError("config.instance", "must be at most 253 letters, digits, '.', '-' or '_'");
    } else {
      throw ProtocolError("config." + k, "is in the settings table but not applied");  // a defect, caught by the tests
    }
  }
  return notes;
}

std::string server_usage() {
  std::string text = R"(cutaway-server: serve volumes to browser and scripted clients over WebSocket

  --port N               TCP port (default 8080; 0: any free port)
  --bind ADDR            address to listen on (default 127.0.0.1)
  --data DIR             volumes offered besides phantom:N (names resolve only inside DIR)
  --web-root DIR         the web client's files, served at /
  --backend NAME         cpu | cuda | auto (default auto)
  --token T              require ?token=T (or Authorization: Bearer T) on /ws (or the
                         environment's CUTAWAY_TOKEN, which keeps it out of the process list)
  --allow-origin O       accept WebSocket handshakes only from this Origin (repeatable, or a
                         comma-separated list); without it, a browser page may open the API only
                         from this server's own page
  --max-sessions N       refuse sessions beyond N (default 16)
  --max-in-flight N      unacknowledged frames per session (default 2)
  --gpu-memory-budget-mib N  volumes loaded at once, MiB (default 8192; each has one GPU copy of
                         its size); an open past it is refused
  --jpeg auto|cpu|gpu    where frames are encoded (auto: nvJPEG on the GPU where built, else CPU)
  --encode-threads N     CPU JPEG threads (default min(4, cores))
  --render-threads N     threads rendering sessions at once (default 4 with cuda, 1 with cpu)
  --io-threads N         threads running the network loop (default 2)
  --pacs-url URL         a PACS's DICOMweb root (http://HOST:PORT/dicom-web): search_pacs requests
                         and pacs:STUDY/SERIES volumes; credentials from the config file
                         (pacs_user, pacs_password or pacs_token) or the environment
                         (CUTAWAY_PACS_USER, CUTAWAY_PACS_PASSWORD, CUTAWAY_PACS_TOKEN), never flags
  --pacs-cache DIR       where fetched series are kept (default <temp>/cutaway-pacs)
  --pacs-cache-mib N     its bound, MiB (default 4096; the oldest series go first)
  --pacs-timeout-s S     the most one HTTP exchange with the PACS may take (default 60)
  --log-format text|json  log lines as text (default) or JSON objects
  --log-level L          trace, debug, info (default), warn, error, off
  --max-requests-per-s N  commands a session may send per second (default 400; ack_frame is free)
  --idle-timeout-s S     close sessions that send nothing for S seconds (default 900)
  --render-timeout-s S   /healthz answers 503 while a frame has made no progress for more than
                         S seconds (default 120; 0: never), so a liveness probe restarts a stuck GPU
  --max-frame-samples N  the most one frame may cost, in nominal samples (pixels times samples
                         along a ray through the volume; default 4e9): a size, quality or volume
                         past it is refused at receipt, naming the limit
  --max-queued-mib N     replies and frames a connection may leave unread (default 16); past it
                         the connection is closed and its session freed
  --scene FILE           a scene document every new session starts with
  --drain-timeout-s S    on SIGTERM, keep serving open sessions for up to S seconds (default 20)
                         while /readyz answers 503 and clients move; a second SIGTERM ends it
  --instance NAME        this server's name in hello acks (default: the host name)
  --max-connections N    connections open at once (default 4096); beyond, 503 and closed
  --max-connections-per-ip N  the same per client address (default 64; 0: no cap)
  --handshake-timeout-s S  a request header or WebSocket handshake must arrive within S seconds
                         (default 10)
  --config FILE          the same settings as JSON, keys with _ for -: {"port": 8080,
                         "data": "volumes", "gpu_memory_budget_mib": 4096, ...}; relative paths
                         are the file's; flags given as well override the file

  Old names still work, with a warning (as flags with - for _, and as config keys):
)";
  // From the table itself, so the help cannot miss a rename.
  std::string line = " ";
  for (const auto& [old_key, new_key] : renamed_settings()) {
    const std::string item = " " + old_key + " (" + new_key + ")";
    if (line.size() + item.size() > 98) {
      text += line + "\n";
      line = " ";
    }
    line += item;
  }
  return text + line + "\n";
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
