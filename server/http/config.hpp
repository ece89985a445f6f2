// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// cutaway-server's settings from a JSON file (--config) and its logging. No Beast here.

#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <spdlog/formatter.h>
#include <string>
#include <vector>

#include "server/http/server.hpp"

namespace cutaway::server {

// cutaway-server's settings: each a key of the --config document and, but for the PACS
// credentials, a flag of the same name with '-' for '_' (tools/server_main.cpp builds its flags
// from this table; a test checks its usage text against it). Names carry their unit where one
// exists (_s, _mib). `example` is a valid JSON value.
struct Setting {
  enum class Kind { Text, Number, List };
  const char* key;
  Kind kind;
  bool flag;
  const char* example;
};
const std::vector<Setting>& settings();
// Old spellings still accepted, each to its new key (flags alike, with '-'), with a warning.
const std::map<std::string, std::string>& renamed_settings();

// Applies a --config document: an object of settings() keys ({"port": 8080, "data":
// "/srv/volumes", "gpu_memory_budget_mib": 4096, ...}), checked as the flags are. Relative paths
// (data, web_root, scene, pacs_cache) resolve against base_dir, the file's folder. Old spellings
// (renamed_settings) apply as their new keys (both spellings of one: an error); the return value
// has a note for each, for the log.
// Throws ProtocolError naming the key for an unknown key, a wrong type or a value out of range.
std::vector<std::string> apply_config(ServerConfig& cfg, const nlohmann::json& doc, const std::string& base_dir);

// cutaway-server's --help.
std::string server_usage();

// The request every new session starts with, from a scene document.
std::string start_scene_request(const nlohmann::json& scene);

// spdlog's default logger as text (the default) or JSON lines ({"time", "level", "thread", "msg"},
// the message escaped), at a level (trace, debug, info, warn, error). Throws InvalidArgument.
void setup_logging(const std::string& format, const std::string& level);
// The formatter setup_logging installs for a format ("text" or "json").
std::unique_ptr<spdlog::formatter> log_formatter(const std::string& format);

}  // namespace cutaway::server
