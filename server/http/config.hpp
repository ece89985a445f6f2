// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// cutaway-server's settings from a JSON file (--config) and its logging. No Beast here.

#include <memory>
#include <nlohmann/json.hpp>
#include <spdlog/formatter.h>
#include <string>

#include "server/http/server.hpp"

namespace cutaway::server {

// Applies a --config document: an object whose keys are the flags' names with '_' for '-'
// ({"port": 8080, "data": "/srv/volumes", "gpu_memory_budget": 4096, ...}), checked as the flags
// are. Relative paths (data, web_root, scene) resolve against base_dir, the file's folder.
// Throws ProtocolError naming the key for an unknown key, a wrong type or a value out of range.
void apply_config(ServerConfig& cfg, const nlohmann::json& doc, const std::string& base_dir);

// The request every new session starts with, from a scene document.
std::string start_scene_request(const nlohmann::json& scene);

// spdlog's default logger as text (the default) or JSON lines ({"time", "level", "thread", "msg"},
// the message escaped), at a level (trace, debug, info, warn, error). Throws InvalidArgument.
void setup_logging(const std::string& format, const std::string& level);
// The formatter setup_logging installs for a format ("text" or "json").
std::unique_ptr<spdlog::formatter> log_formatter(const std::string& format);

}  // namespace cutaway::server
