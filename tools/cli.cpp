// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "tools/cli.hpp"

#include <algorithm>

#include <fstream>

#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>

#include "kernels/core/error.hpp"
#include "kernels/core/scene.hpp"

namespace cutaway::cli {

Args::Args(int argc, char** argv, const std::vector<std::string>& flags, const std::vector<std::string>& options,
           const std::map<std::string, std::string>& renamed) {
  const std::set<std::string> f(flags.begin(), flags.end()), o(options.begin(), options.end());
  for (int i = 1; i < argc; ++i) {
    std::string a = argv[i];
    if (a.rfind("--", 0) != 0) throw InvalidArgument("unexpected argument '" + a + "'");
    a = a.substr(2);
    std::string value;
    const auto eq = a.find('=');
    bool inline_value = eq != std::string::npos;
    if (inline_value) {
      value = a.substr(eq + 1);
      a = a.substr(0, eq);
    }
    if (const auto r = renamed.find(a); r != renamed.end()) {
      std::fprintf(stderr, "%s: --%s is deprecated, use --%s\n", argc > 0 ? argv[0] : "cutaway", a.c_str(), r->second.c_str());
      a = r->second;
    }
    if (f.count(a)) {
      values_[a].push_back("1");
    } else if (o.count(a)) {
      if (!inline_value) {
        if (i + 1 >= argc) throw InvalidArgument("--" + a + " needs a value");
        value = argv[++i];
      }
      values_[a].push_back(value);
    } else {
      std::string known;
      for (const auto& k : f) known += " --" + k;
      for (const auto& k : o) known += " --" + k;
      throw InvalidArgument("unknown option --" + a + " (known:" + known + ")");
    }
  }
}

bool Args::boolean(const std::string& name, bool fallback) const {
  if (!has(name)) return fallback;
  const std::string v = get(name);
  if (v == "on" || v == "true" || v == "yes" || v == "1") return true;
  if (v == "off" || v == "false" || v == "no" || v == "0") return false;
  throw InvalidArgument("--" + name + " must be on or off (or true, false), not '" + v + "'");
}

std::string Args::get(const std::string& name, const std::string& fallback) const {
  const auto it = values_.find(name);
  return it == values_.end() ? fallback : it->second.back();
}

const std::vector<std::string>& Args::all(const std::string& name) const {
  static const std::vector<std::string> none;
  const auto it = values_.find(name);
  return it == values_.end() ? none : it->second;
}

double Args::number(const std::string& name, double fallback, double lo, double hi) const {
  if (!has(name)) return fallback;
  const std::string s = get(name);
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  if (end == s.c_str() || *end || !std::isfinite(v) || v < lo || v > hi) {
    std::ostringstream m;
    m << "--" << name << " must be a number in [" << lo << ", " << hi << "], got '" << s << "'";
    throw InvalidArgument(m.str());
  }
  return v;
}

void Args::size(const std::string& name, int& w, int& h) const {
  if (!has(name)) return;
  const std::string s = get(name);
  int a = 0, b = 0;
  char x = 0, extra = 0;
  if (std::sscanf(s.c_str(), "%d%c%d%c", &a, &x, &b, &extra) != 3 || (x != 'x' && x != 'X') || a < 1 || b < 1 ||
      a > kMaxImageSide || b > kMaxImageSide)
    throw InvalidArgument("--" + name + " must be WxH with each in [1, " + std::to_string(kMaxImageSide) + "], got '" + s + "'");
  w = a;
  h = b;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string cur;
  std::istringstream in(s);
  while (std::getline(in, cur, sep))
    if (!cur.empty()) out.push_back(cur);
  return out;
}

std::string read_text(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw Error(path + ": cannot open");
  return std::string((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const double pos = std::clamp(q, 0.0, 1.0) * double(v.size() - 1);
  const std::size_t i = std::size_t(pos);
  const double f = pos - double(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}


}  // namespace cutaway::cli
