// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Text that leaves the process (replies, logs, listings) must be valid UTF-8, whatever bytes a
// client, a file or a file name held. These are the only helpers that decide it.

#include <cstddef>
#include <string>
#include <string_view>

namespace cutaway {

// True where `s` is well-formed UTF-8 (no overlong forms, no surrogates, at most U+10FFFF).
bool valid_utf8(std::string_view s);

// The longest prefix of `s` of at most `max_bytes` bytes that ends on a character boundary
// (a cut never splits a multi-byte character), with "..." appended where anything was cut.
std::string utf8_prefix(std::string_view s, std::size_t max_bytes);

// `s` as UTF-8: its well-formed sequences kept, every other byte read as Latin-1 (0xE9 becomes
// U+00E9, "é"). Names of files shown to clients go through it (the catalog maps them back).
std::string to_utf8(std::string_view s);

}  // namespace cutaway
