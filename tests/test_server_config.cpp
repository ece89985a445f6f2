// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// cutaway-server's --config documents and its JSON log lines.

#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>

#include "protocol/scene_json.hpp"
#include "server/http/config.hpp"

namespace cutaway::server {
namespace {

using nlohmann::json;

std::string field_of(const json& doc, const std::string& base = "") {
  ServerConfig cfg;
  try {
    apply_config(cfg, doc, base);
  } catch (const ProtocolError& e) {
    return e.field();
  }
  return "(accepted)";
}

TEST(ServerConfig, EverySettingAppliesAndRelativePathsAreTheFiles) {
  const auto dir = std::filesystem::temp_directory_path() / "cutaway-config-test";
  std::filesystem::create_directories(dir);
  {
    std::ofstream(dir / "scene.json") << R"({"volume": "phantom:32"})";
  }
  ServerConfig cfg;
  apply_config(cfg,
               json{{"port", 9001}, {"bind", "0.0.0.0"}, {"data", "volumes"}, {"web_root", "/srv/web"},
                    {"backend", "cpu"}, {"token", "t"}, {"allow_origin", {"http://a", "http://b"}},
                    {"max_sessions", 3}, {"max_in_flight", 4}, {"max_requests_per_s", 50},
                    {"gpu_memory_budget_mib", 512}, {"idle_timeout_s", 60}, {"scene", "scene.json"}, {"jpeg", "cpu"},
                    {"encode_threads", 2}, {"render_threads", 3}, {"io_threads", 4},
                    {"pacs_url", "http://127.0.0.1:8042/dicom-web"}, {"pacs_user", "u"}, {"pacs_password", "p"},
                    {"pacs_token", "t"}, {"pacs_cache", "cache"}, {"pacs_cache_mib", 64},
                    {"pacs_timeout_s", 5}, {"drain_timeout_s", 3}, {"handshake_timeout_s", 2},
                    {"render_timeout_s", 7}, {"log_format", "json"}, {"log_level", "warn"}},
               dir.string());
  EXPECT_EQ(cfg.port, 9001);
  EXPECT_EQ(cfg.bind, "0.0.0.0");
  EXPECT_EQ(cfg.data_dir, (dir / "volumes").string());
  EXPECT_EQ(cfg.web_root, "/srv/web");  // absolute: kept
  EXPECT_EQ(cfg.backend, "cpu");
  EXPECT_EQ(cfg.token, "t");
  EXPECT_EQ(cfg.allowed_origins, (std::vector<std::string>{"http://a", "http://b"}));
  EXPECT_EQ(cfg.max_sessions, 3);
  EXPECT_EQ(cfg.max_in_flight, 4);
  EXPECT_EQ(cfg.max_requests_per_s, 50);
  EXPECT_EQ(cfg.memory_budget_bytes, std::uint64_t(512) << 20);
  EXPECT_EQ(cfg.idle_timeout_s, 60);
  EXPECT_EQ(cfg.jpeg, "cpu");
  EXPECT_EQ(cfg.encode_threads, 2);
  EXPECT_EQ(cfg.render_threads, 3);
  EXPECT_EQ(cfg.io_threads, 4);
  EXPECT_EQ(cfg.pacs_url, "http://127.0.0.1:8042/dicom-web");
  EXPECT_EQ(cfg.pacs_user, "u");
  EXPECT_EQ(cfg.pacs_password, "p");
  EXPECT_EQ(cfg.pacs_token, "t");
  EXPECT_EQ(cfg.pacs_cache_dir, (dir / "cache").string());
  EXPECT_EQ(cfg.pacs_cache_bytes, std::uint64_t(64) << 20);
  EXPECT_EQ(cfg.pacs_timeout_s, 5);
  EXPECT_EQ(cfg.drain_s, 3);
  EXPECT_EQ(cfg.handshake_timeout_s, 2);
  EXPECT_EQ(cfg.render_timeout_s, 7);
  EXPECT_EQ(cfg.log_format, "json");
  EXPECT_EQ(cfg.log_level, "warn");
  const json start = json::parse(cfg.demo_scene);
  EXPECT_EQ(start["type"], "set_scene");
  EXPECT_EQ(start["scene"]["volume"], "phantom:32");
  std::filesystem::remove_all(dir);
}

TEST(ServerConfig, BadSettingsNameTheKey) {
  EXPECT_EQ(field_of(json::array()), "config");
  EXPECT_EQ(field_of(json{{"prot", 1}}), "config.prot");
  EXPECT_EQ(field_of(json{{"port", 70000}}), "config.port");
  EXPECT_EQ(field_of(json{{"port", "80"}}), "config.port");
  EXPECT_EQ(field_of(json{{"max_sessions", 0}}), "config.max_sessions");
  EXPECT_EQ(field_of(json{{"backend", "opengl"}}), "config.backend");
  EXPECT_EQ(field_of(json{{"jpeg", "png"}}), "config.jpeg");
  EXPECT_EQ(field_of(json{{"allow_origin", "http://a"}}), "config.allow_origin");
  EXPECT_EQ(field_of(json{{"allow_origin", {1}}}), "config.allow_origin[0]");
  EXPECT_EQ(field_of(json{{"idle_timeout_s", -1}}), "config.idle_timeout_s");
  EXPECT_EQ(field_of(json{{"idle_timeout", -1}}), "config.idle_timeout_s");  // an old name: the new one's rule
  EXPECT_EQ(field_of(json{{"log_level", "loud"}}), "config.log_level");
  EXPECT_EQ(field_of(json{{"scene", "/nonexistent/scene.json"}}), "config.scene");
  EXPECT_EQ(field_of(json{{"port", 0}}), "(accepted)");
}

// The settings table is the one list of names: every setting's example applies under its key,
// every flag in --help is a setting's (with '-' for '_') or --config/--help, and every setting
// with a flag is in --help; keys carry their units (no bare timeouts or sizes).
TEST(ServerConfig, EveryFlagHasItsConfigKeyAndTheHelpListsThemAll) {
  const std::string usage = server_usage();
  std::set<std::string> in_help;
  const std::regex flag_re("\\n  --([a-z0-9-]+)");
  for (auto it = std::sregex_iterator(usage.begin(), usage.end(), flag_re); it != std::sregex_iterator(); ++it)
    in_help.insert((*it)[1]);
  std::set<std::string> flags = {"config"};
  for (const Setting& s : settings()) {
    SCOPED_TRACE(s.key);
    ServerConfig cfg;
    const json example = json::parse(s.example);
    if (std::string(s.key) != "scene")  // a file: EverySettingAppliesAndRelativePathsAreTheFiles reads one
      EXPECT_NO_THROW(apply_config(cfg, json{{s.key, example}}, "")) << s.example;
    std::string f = s.key;
    std::replace(f.begin(), f.end(), '_', '-');
    if (s.flag) {
      flags.insert(f);
      EXPECT_TRUE(in_help.count(f)) << "--" << f << " is not in --help";
    } else {
      EXPECT_FALSE(in_help.count(f)) << "--" << f << " is config-only but in --help";
    }
    const std::string k = s.key;
    for (const char* bare : {"timeout", "budget", "cache_mb", "seconds"})
      if (k.size() >= std::strlen(bare) && k.compare(k.size() - std::strlen(bare), std::string::npos, bare) == 0)
        ADD_FAILURE() << k << " names no unit";
  }
  for (const std::string& f : in_help) EXPECT_TRUE(flags.count(f)) << "--" << f << " in --help is no setting";
  EXPECT_GE(in_help.size(), 30u);
}

// Old spellings keep working as their new keys, each with a note for the log; both spellings of
// one setting are an error naming the old one.
TEST(ServerConfig, RenamedKeysStillApplyWithANote) {
  ServerConfig cfg;
  const std::vector<std::string> notes =
      apply_config(cfg, json{{"idle_timeout", 60}, {"gpu_memory_budget", 512}, {"allow_origins", {"http://a"}},
                             {"drain_seconds", 7}, {"pacs_cache_mb", 8}},
                   "");
  EXPECT_EQ(cfg.idle_timeout_s, 60);
  EXPECT_EQ(cfg.memory_budget_bytes, std::uint64_t(512) << 20);
  EXPECT_EQ(cfg.allowed_origins, std::vector<std::string>{"http://a"});
  EXPECT_EQ(cfg.drain_s, 7);
  EXPECT_EQ(cfg.pacs_cache_bytes, std::uint64_t(8) << 20);
  ASSERT_EQ(notes.size(), 5u);
  std::string all;
  for (const std::string& n : notes) all += n + "\n";
  EXPECT_NE(all.find("'idle_timeout' is deprecated: use 'idle_timeout_s'"), std::string::npos) << all;
  EXPECT_NE(all.find("'allow_origins' is deprecated: use 'allow_origin'"), std::string::npos) << all;
  for (const auto& [old_key, new_key] : renamed_settings()) {
    bool known = false;
    for (const Setting& s : settings()) known = known || new_key == s.key;
    EXPECT_TRUE(known) << old_key << " -> " << new_key;
  }
  EXPECT_EQ(field_of(json{{"drain_seconds", 5}, {"drain_timeout_s", 7}}), "config.drain_seconds");
  ServerConfig plain;
  EXPECT_TRUE(apply_config(plain, json{{"idle_timeout_s", 60}}, "").empty());
}

TEST(ServerLogging, JsonLinesEscapeTheMessage) {
  std::ostringstream out;
  auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(out);
  sink->set_formatter(log_formatter("json"));
  spdlog::logger log("t", sink);
  log.warn("a \"quoted\" line\nand a second");
  const json line = json::parse(out.str());
  EXPECT_EQ(line["level"], "warning");
  EXPECT_EQ(line["msg"], "a \"quoted\" line\nand a second");
  EXPECT_TRUE(line["thread"].is_number());
  const std::string t = line["time"];  // 2026-12-12T23:59:59.123456+00:00
  ASSERT_GE(t.size(), 26u);
  EXPECT_EQ(t[4], '-');
  EXPECT_EQ(t[10], 'T');
  EXPECT_EQ(t[19], '.');
  EXPECT_THROW(log_formatter("xml"), InvalidArgument);
  EXPECT_THROW(setup_logging("text", "loud"), InvalidArgument);
}

}  // namespace
}  // namespace cutaway::server
