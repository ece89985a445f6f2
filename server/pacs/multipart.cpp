// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/pacs/multipart.hpp"

#include <algorithm>
#include <cctype>

#include "kernels/core/error.hpp"

namespace cutaway::server::pacs {

namespace {

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string trim(std::string_view s) {
  std::size_t a = 0, b = s.size();
  while (a < b && (s[a] == ' ' || s[a] == '\t')) ++a;
  while (b > a && (s[b - 1] == ' ' || s[b - 1] == '\t')) --b;
  return std::string(s.substr(a, b - a));
}

}  // namespace

std::string multipart_boundary(const std::string& content_type) {
  const std::string l = lower(content_type);
  if (l.rfind("multipart/", 0) != 0) throw Error("not a multipart body (Content-Type: " + content_type.substr(0, 100) + ")");
  const std::size_t k = l.find("boundary=");
  if (k == std::string::npos) throw Error("multipart Content-Type without a boundary");
  std::string b = content_type.substr(k + 9);
  if (!b.empty() && b[0] == '"') {
    const std::size_t e = b.find('"', 1);
    if (e == std::string::npos) throw Error("multipart boundary with an open quote");
    b = b.substr(1, e - 1);
  } else {
    b = b.substr(0, std::min(b.find(';'), b.size()));
    b = trim(b);
  }
  if (b.empty() || b.size() > 200) throw Error("multipart boundary empty or longer than 200 characters");
  return b;
}

std::vector<Part> parse_multipart(std::string_view body, const std::string& boundary) {
  const std::string delim = "--" + boundary;
  std::vector<Part> parts;
  std::size_t pos = body.find(delim);
  if (pos == std::string_view::npos) throw Error("multipart body without its boundary");
  for (;;) {
    pos += delim.size();
    if (body.substr(pos, 2) == "--") return parts;  // the closing delimiter
    // The rest of the delimiter line.
    const std::size_t eol = body.find("\r\n", pos);
    if (eol == std::string_view::npos) throw Error("multipart body ends inside a delimiter line");
    std::size_t h = eol + 2;
    Part p;
    for (;;) {
      const std::size_t e = body.find("\r\n", h);
      if (e == std::string_view::npos) throw Error("multipart part without the blank line after its headers");
      if (e == h) {
        h += 2;
        break;
      }
      const std::string_view line = body.substr(h, e - h);
      const std::size_t colon = line.find(':');
      if (colon == std::string_view::npos) throw Error("multipart header line without a colon");
      p.headers[lower(trim(line.substr(0, colon)))] = trim(line.substr(colon + 1));
      h = e + 2;
    }
    // With a Content-Length the body is that long and the delimiter must follow it; without
    // one it runs to the CRLF before the next delimiter.
    const std::string next_delim = "\r\n" + delim;
    std::size_t next;
    if (auto it = p.headers.find("content-length"); it != p.headers.end()) {
      const std::string& v = it->second;
      if (v.empty() || v.size() > 15 || !std::all_of(v.begin(), v.end(), [](char c) { return c >= '0' && c <= '9'; }))
        throw Error("multipart part's Content-Length is not a number: " + v.substr(0, 20));
      const std::size_t len = std::size_t(std::stoull(v));
      if (len > body.size() - h || body.substr(h + len, next_delim.size()) != next_delim)
        throw Error("multipart part's Content-Length " + v + " does not end at a delimiter");
      next = h + len;
    } else {
      next = body.find(next_delim, h);
      if (next == std::string_view::npos) throw Error("multipart body without its closing delimiter");
    }
    p.body = body.substr(h, next - h);
    parts.push_back(p);
    pos = next + 2;
  }
}

}  // namespace cutaway::server::pacs
