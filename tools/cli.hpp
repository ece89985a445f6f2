// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <map>
#include <string>
#include <vector>

namespace cutaway::cli {

// --name value and --flag arguments. Unknown names are an error listing the known ones.
class Args {
 public:
  // `flags`: names that take no value; `options`: names that take one (repeatable ones keep all).
  Args(int argc, char** argv, const std::vector<std::string>& flags, const std::vector<std::string>& options);
  bool has(const std::string& name) const { return values_.count(name) > 0; }
  std::string get(const std::string& name, const std::string& fallback = "") const;
  const std::vector<std::string>& all(const std::string& name) const;
  double number(const std::string& name, double fallback, double lo, double hi) const;
  // "WxH"
  void size(const std::string& name, int& w, int& h) const;

 private:
  std::map<std::string, std::vector<std::string>> values_;
};

std::vector<std::string> split(const std::string& s, char sep);

// The q-quantile (0..1, nearest rank) of v; 0 for none.
double percentile(std::vector<double> v, double q);

// The whole of a text file; throws Error naming the file when it cannot be read.
std::string read_text(const std::string& path);

}  // namespace cutaway::cli
