// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/render/progressive.hpp"

#include <cmath>
#include <string>

#include "kernels/core/error.hpp"
#include "kernels/core/quality.hpp"

namespace cutaway {

double pass_phase(std::uint32_t pass) {
  // The bits of `pass` mirrored about the binary point: 0, 1/2, 1/4, 3/4, 1/8, 5/8, ...
  double x = 0, bit = 0.5;
  for (; pass; pass >>= 1, bit *= 0.5)
    if (pass & 1) x += bit;
  return x;
}

int next_sent_passes(int done, int passes) {
  int next = 1;
  while (next <= done) next *= 2;
  return next < passes ? next : passes;
}

int whole_grid_passes(int n) {
  int p = 1;
  while (p * 2 <= n) p *= 2;
  return p;
}

void StillAccumulator::start(const Image& first) {
  width_ = first.width;
  height_ = first.height;
  passes_ = 1;
  const std::size_t n = std::size_t(width_) * std::size_t(height_);
  last_.resize(3 * n);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t c = 0; c < 3; ++c) last_[3 * i + c] = first.rgba[4 * i + c];
  sum_.assign(last_.begin(), last_.end());
}

bool StillAccumulator::add(const Image& pass, Image& mean) {
  if (passes_ == 0 || pass.width != width_ || pass.height != height_)
    throw InvalidArgument("progressive still: a pass of " + std::to_string(pass.width) + "x" +
                          std::to_string(pass.height) + " after passes of " + std::to_string(width_) + "x" +
                          std::to_string(height_));
  if (passes_ >= kMaxPasses) throw InvalidArgument("progressive still: more than 64 passes");
  ++passes_;
  const std::uint32_t k = std::uint32_t(passes_);
  const std::size_t n = std::size_t(width_) * std::size_t(height_);
  mean = Image(width_, height_);
  bool changed = false;
  for (std::size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      const std::size_t j = 3 * i + std::size_t(c);
      sum_[j] = std::uint16_t(sum_[j] + pass.rgba[4 * i + std::size_t(c)]);
      const auto m = std::uint8_t((std::uint32_t(sum_[j]) * 2 + k) / (2 * k));
      changed = changed || m != last_[j];
      last_[j] = m;
      mean.rgba[4 * i + std::size_t(c)] = m;
    }
    mean.rgba[4 * i + 3] = 255;
  }
  return changed;
}

}  // namespace cutaway
