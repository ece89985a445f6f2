// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Checked reads of JSON values for the protocol's parsers: each throws ProtocolError naming the
// field and the allowed range.

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <set>
#include <string>
#include <vector>

#include "protocol/scene_json.hpp"

namespace cutaway::json_checks {

using nlohmann::json;

[[noreturn]] inline void bad(const std::string& field, const std::string& what) { throw ProtocolError(field, what); }

// Unknown fields are errors naming the field and the allowed ones (`keys` and `more`); `field`
// is the object's path from the request ("" for the request itself).
inline void only_keys(const json& j, const std::string& field, std::set<std::string> allowed) {
  if (!j.is_object()) bad(field, "must be an object");
  for (auto it = j.begin(); it != j.end(); ++it)
    if (!allowed.count(it.key())) {
      std::string list;
      for (const auto& k : allowed) list += (list.empty() ? "" : ", ") + k;
      bad(field.empty() ? it.key() : field + "." + it.key(), "unknown field (allowed: " + list + ")");
    }
}

inline void only_keys(const json& j, const std::string& field, std::initializer_list<const char*> keys,
                      std::initializer_list<const char*> more = {}) {
  std::set<std::string> allowed(keys.begin(), keys.end());
  allowed.insert(more.begin(), more.end());
  only_keys(j, field, std::move(allowed));
}

// Old spellings of renamed fields (issue 24's vocabulary: units in names). A parse whose caller
// tells the client about them holds a DeprecationNotes while it runs; renamed() adds a note to
// the innermost one of its thread (none held: the old name is taken silently).
class DeprecationNotes {
 public:
  DeprecationNotes() : outer_(current()) { current() = this; }
  ~DeprecationNotes() { current() = outer_; }
  DeprecationNotes(const DeprecationNotes&) = delete;
  DeprecationNotes& operator=(const DeprecationNotes&) = delete;
  std::vector<std::string> notes;
  static DeprecationNotes*& current() {
    static thread_local DeprecationNotes* c = nullptr;
    return c;
  }

 private:
  DeprecationNotes* outer_;
};

// The value of object j's field `name`, or of its old spelling `old_name` (with a note), and the
// key it was under (for error paths); empty where neither is given. Both given: an error naming
// the old one. `field` is j's path ("" for the request itself); `hint`, where given, ends the
// note (an old name whose meaning a reader may mistake).
struct Named {
  const json* value = nullptr;
  const char* key = nullptr;
  explicit operator bool() const { return value != nullptr; }
  const json& operator*() const { return *value; }
};
inline Named renamed(const json& j, const std::string& field, const char* name, const char* old_name,
                     const char* hint = nullptr) {
  auto path = [&](const char* k) { return field.empty() ? std::string(k) : field + "." + k; };
  const auto now = j.find(name), old = j.find(old_name);
  if (old == j.end()) return now == j.end() ? Named{} : Named{&*now, name};
  if (now != j.end()) throw ProtocolError(path(old_name), std::string("give ") + name + " only (" + old_name + " is its old name)");
  if (DeprecationNotes* n = DeprecationNotes::current())
    n->notes.push_back(path(old_name) + " is deprecated: use " + name + (hint ? std::string(" (") + hint + ")" : ""));
  return Named{&*old, old_name};
}

// A bound as a client reads it: 256, not 256.0; 1e-06 and 9.0072e+15 in %g's form.
inline std::string bound_text(double v) {
  if (v == std::floor(v) && std::fabs(v) < 1e15) return std::to_string(std::int64_t(v));
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}

inline double number(const json& j, const std::string& field, double lo, double hi) {
  if (!j.is_number()) bad(field, "must be a number");
  const double v = j.get<double>();
  if (!std::isfinite(v) || v < lo || v > hi) bad(field, "must be in [" + bound_text(lo) + ", " + bound_text(hi) + "]");
  return v;
}

// A whole number in [lo, hi] (2 and 2.0 are; 2.5 is not).
inline std::int64_t integer(const json& j, const std::string& field, double lo, double hi) {
  if (!j.is_number()) bad(field, "must be an integer");
  const double v = j.is_number_float() ? j.get<double>() : 0;
  if (j.is_number_float() && (!std::isfinite(v) || v != std::floor(v))) bad(field, "must be an integer");
  const double n = j.is_number_unsigned() ? double(j.get<std::uint64_t>())
                   : j.is_number_integer() ? double(j.get<std::int64_t>())
                                           : v;
  if (n < lo || n > hi) bad(field, "must be an integer in [" + bound_text(lo) + ", " + bound_text(hi) + "]");
  return std::int64_t(n);
}

inline bool boolean(const json& j, const std::string& field) {
  if (!j.is_boolean()) bad(field, "must be true or false");
  return j.get<bool>();
}

inline std::string string(const json& j, const std::string& field) {
  if (!j.is_string()) bad(field, "must be a string");
  return j.get<std::string>();
}

inline Vec3d vec3(const json& j, const std::string& field, double lo = -1e9, double hi = 1e9) {
  if (!j.is_array() || j.size() != 3) bad(field, "must be an array of 3 numbers");
  return {number(j[0], field + "[0]", lo, hi), number(j[1], field + "[1]", lo, hi), number(j[2], field + "[2]", lo, hi)};
}

inline json vec3_json(const Vec3d& v) { return json::array({v.x, v.y, v.z}); }

// A non-empty array of labels, each in [1, 65535].
inline std::vector<int> label_list(const json& j, const std::string& field) {
  if (!j.is_array() || j.empty()) bad(field, "must be a non-empty array of labels");
  std::vector<int> out;
  for (std::size_t i = 0; i < j.size(); ++i) out.push_back(int(integer(j[i], field + "[" + std::to_string(i) + "]", 1, 65535)));
  return out;
}


}  // namespace cutaway::json_checks
