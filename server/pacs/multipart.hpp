// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// multipart/related bodies (RFC 2387), as DICOMweb's WADO-RS returns instances. No network here.

#include <cstddef>
#include <map>
#include <string>
#include <string_view>
#include <vector>

namespace cutaway::server::pacs {

struct Part {
  std::map<std::string, std::string> headers;  // names lower-cased
  std::string_view body;                       // into the parsed buffer
};

// The boundary parameter of a Content-Type (quoted or not); throws Error where there is none.
std::string multipart_boundary(const std::string& content_type);

// Splits a body into its parts. Throws Error for a body that does not hold the boundary, a part
// without the blank line after its headers, or a missing closing delimiter.
std::vector<Part> parse_multipart(std::string_view body, const std::string& boundary);

}  // namespace cutaway::server::pacs
