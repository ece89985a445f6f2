// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// cutaway-server's --config documents and its JSON log lines.

#include <gtest/gtest.h>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>

#include <filesystem>
#include <fstream>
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
                    {"backend", "cpu"}, {"token", "t"}, {"allow_origins", {"http://a", "http://b"}},
                    {"max_sessions", 3}, {"max_in_flight", 4}, {"max_requests_per_s", 50},
                    {"gpu_memory_budget", 512}, {"idle_timeout", 60}, {"scene", "scene.json"}, {"jpeg", "cpu"},
                    {"encode_threads", 2}, {"render_threads", 3}, {"io_threads", 4},
                    {"pacs_url", "http://127.0.0.1:8042/dicom-web"}, {"pacs_user", "u"}, {"pacs_password", "p"},
                    {"pacs_token", "t"}, {"pacs_cache", "cache"}, {"pacs_cache_mb", 64}},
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
  EXPECT_EQ(field_of(json{{"allow_origins", "http://a"}}), "config.allow_origins");
  EXPECT_EQ(field_of(json{{"allow_origins", {1}}}), "config.allow_origins[0]");
  EXPECT_EQ(field_of(json{{"idle_timeout", -1}}), "config.idle_timeout");
  EXPECT_EQ(field_of(json{{"scene", "/nonexistent/scene.json"}}), "config.scene");
  EXPECT_EQ(field_of(json{{"port", 0}}), "(accepted)");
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
