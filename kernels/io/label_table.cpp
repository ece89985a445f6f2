// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/io/label_table.hpp"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <vector>

#include "kernels/core/text.hpp"
#include "kernels/io/io_util.hpp"

namespace cutaway::io {
namespace {

bool integer(const std::string& t, long& v) {
  if (t.empty()) return false;
  char* end = nullptr;
  v = std::strtol(t.c_str(), &end, 10);
  return *end == '\0';
}

bool number(const std::string& t, double& v) {
  if (t.empty()) return false;
  char* end = nullptr;
  v = std::strtod(t.c_str(), &end);
  return *end == '\0';
}

std::string clean_name(std::string_view s) {
  std::string n = to_utf8(s.substr(0, kMaxLabelName));
  while (!valid_utf8(n) || n.size() > kMaxLabelName) n.pop_back();  // a cut character
  return n;
}

}  // namespace

LabelTable parse_label_table(std::string_view text) {
  LabelTable table;
  std::istringstream in{std::string(text.substr(0, kMaxLabelTableBytes))};
  std::string line;
  while (std::getline(in, line)) {
    if (const std::size_t hash = line.find('#'); hash != std::string::npos && line.find('"') == std::string::npos)
      line.erase(hash);
    std::string quoted;
    if (const std::size_t q = line.find('"'); q != std::string::npos) {
      const std::size_t e = line.find('"', q + 1);
      if (e == std::string::npos) continue;
      quoted = line.substr(q + 1, e - q - 1);
      line.erase(q);
    }
    std::istringstream words(line);
    std::vector<std::string> w;
    for (std::string t; words >> t && w.size() < 16;) w.push_back(t);
    long index = 0;
    if (w.empty() || !integer(w[0], index) || index < 1 || index > 65535) continue;
    LabelEntry e;
    double rgb[3];
    if (!quoted.empty()) {
      // ITK-SNAP: IDX R G B A VIS MESH "NAME".
      e.name = clean_name(quoted);
      if (w.size() >= 4 && number(w[1], rgb[0]) && number(w[2], rgb[1]) && number(w[3], rgb[2]))
        e.color = std::array<double, 3>{rgb[0] / 255, rgb[1] / 255, rgb[2] / 255};
    } else {
      // mricron/FSL: IDX NAME [VALUE]; Slicer, FreeSurfer: IDX NAME R G B A.
      if (w.size() < 2) continue;
      e.name = clean_name(w[1]);
      if (w.size() >= 5 && number(w[2], rgb[0]) && number(w[3], rgb[1]) && number(w[4], rgb[2]))
        e.color = std::array<double, 3>{rgb[0] / 255, rgb[1] / 255, rgb[2] / 255};
    }
    if (e.color)
      for (double& c : *e.color) c = std::clamp(c, 0.0, 1.0);
    if (!e.name.empty()) table[int(index)] = std::move(e);
  }
  return table;
}

LabelTable read_label_table_beside(const std::string& path, const std::string& root) {
  namespace fs = std::filesystem;
  std::string base = path;
  if (base.size() > 3 && base.compare(base.size() - 3, 3, ".gz") == 0) base.resize(base.size() - 3);
  std::string stem = base;
  if (const std::size_t dot = stem.rfind('.'); dot != std::string::npos && stem.find('/', dot) == std::string::npos)
    stem.resize(dot);
  for (const std::string& c : {base + ".txt", stem + ".txt", stem + ".ctbl", stem + ".label"}) {
    std::error_code ec;
    if (!fs::is_regular_file(c, ec)) continue;
    if (!root.empty() && !path_within(root, fs::path(c).lexically_relative(root).string()))
      return {};  // a link out of the data directory
    const auto size = fs::file_size(c, ec);
    if (ec || size > kMaxLabelTableBytes) return {};
    std::ifstream f(c, std::ios::binary);
    std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
    return parse_label_table(text);
  }
  return {};
}

}  // namespace cutaway::io
