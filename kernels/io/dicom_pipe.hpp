// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The messages between cutaway-server and its DICOM reader process (dicom_isolated.cpp the
// parent's side, dicom_reader_child.cpp the child's): a type byte, a 64-bit length in host order
// (one build on one machine), the payload, written by Out and read by In.

#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

namespace cutaway::dicom_pipe {

enum : char { kFile = 'F', kProgress = 'P', kSeries = 'S', kVolume = 'V', kData = 'D', kError = 'E' };

// Any message but the voxels is small; a larger length is a broken child.
constexpr std::uint64_t kMaxMessage = std::uint64_t(64) << 20;

class Out {  // a payload being written
 public:
  void u64(std::uint64_t v) { bytes_.append(reinterpret_cast<const char*>(&v), 8); }
  void f64(double v) { bytes_.append(reinterpret_cast<const char*>(&v), 8); }
  void str(const std::string& s) {
    u64(s.size());
    bytes_ += s;
  }
  const std::string& bytes() const { return bytes_; }

 private:
  std::string bytes_;
};

class In {  // a payload being read
 public:
  explicit In(const std::string& b) : b_(b) {}
  std::uint64_t u64() {
    std::uint64_t v;
    take(&v, 8);
    return v;
  }
  double f64() {
    double v;
    take(&v, 8);
    return v;
  }
  std::string str() {
    const std::uint64_t n = u64();
    if (n > b_.size() - at_) throw std::length_error("a message shorter than its contents");
    std::string s = b_.substr(at_, std::size_t(n));
    at_ += std::size_t(n);
    return s;
  }

 private:
  void take(void* p, std::size_t n) {
    if (n > b_.size() - at_) throw std::length_error("a message shorter than its contents");
    std::memcpy(p, b_.data() + at_, n);
    at_ += n;
  }
  const std::string& b_;
  std::size_t at_ = 0;
};

}  // namespace cutaway::dicom_pipe
