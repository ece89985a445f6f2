// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <stdexcept>
#include <string>

namespace cutaway {

// Base of every error Cutaway throws on purpose; the server's boundary turns these into replies.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// A parameter outside its documented range (a request, a CLI flag, a scene document).
class InvalidArgument : public Error {
 public:
  using Error::Error;
};

// A parameter outside its range that names its field, rooted at what the caller parsed
// ("transfer_function.opacity[2]", "scene.layout.select.label"): the protocol's errors
// (protocol/scene_json.hpp calls it ProtocolError) and the scene building's (kernels/parts).
class FieldError : public InvalidArgument {
 public:
  FieldError(const std::string& field, const std::string& what)
      : InvalidArgument(field + ": " + what), field_(field), message_(what) {}
  const std::string& field() const { return field_; }
  const std::string& message() const { return message_; }  // what() without the field

 private:
  std::string field_, message_;
};

// f(), with an InvalidArgument that names no field turned into a FieldError naming `field`
// (a FieldError passes as it is).
template <class F>
auto rethrow_as(const std::string& field, F&& f) {
  try {
    return f();
  } catch (const FieldError&) {
    throw;
  } catch (const InvalidArgument& e) {
    throw FieldError(field, e.what());
  }
}

// A volume file that cannot be read: names the file and what is wrong with it.
class VolumeError : public Error {
 public:
  enum class Kind { NotFound, Io, Truncated, BadHeader, Unsupported, TooLarge, BadData };
  VolumeError(Kind kind, const std::string& path, const std::string& what)
      : Error(path + ": " + what), kind_(kind), path_(path) {}
  Kind kind() const { return kind_; }
  const std::string& path() const { return path_; }

 private:
  Kind kind_;
  std::string path_;
};

const char* to_string(VolumeError::Kind kind);

}  // namespace cutaway
