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
  // `renamed`: old spellings still accepted, each as the option it names now, with a warning on
  // stderr (scripts keep working; the help shows the new names only).
  Args(int argc, char** argv, const std::vector<std::string>& flags, const std::vector<std::string>& options,
       const std::map<std::string, std::string>& renamed = {});
  bool has(const std::string& name) const { return values_.count(name) > 0; }
  std::string get(const std::string& name, const std::string& fallback = "") const;
  const std::vector<std::string>& all(const std::string& name) const;
  double number(const std::string& name, double fallback, double lo, double hi) const;
  // on|off, true|false, yes|no or 1|0 (JSON's booleans and the words a shell user types); any
  // other value is an error naming the option.
  bool boolean(const std::string& name, bool fallback) const;
  // "WxH"
  void size(const std::string& name, int& w, int& h) const;

 private:
  std::map<std::string, std::vector<std::string>> values_;
};

std::vector<std::string> split(const std::string& s, char sep);

// The q-quantile (0..1) of v, interpolated linearly between the order statistics (position
// q (n - 1), the definition of NumPy's default and of R's type 7); 0 for none. Every tool's
// percentiles are this one.
double percentile(std::vector<double> v, double q);

// The whole of a text file; throws Error naming the file when it cannot be read.
std::string read_text(const std::string& path);

}  // namespace cutaway::cli
