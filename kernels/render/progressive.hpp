// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Progressive stills (Quality::passes): pass k of a still shifts the sample grid along every ray
// by the fraction pass_phase(k) of a step, and the passes' images are averaged. The shifts are
// the van der Corput sequence (base 2): the first n of them leave no gap wider than 2/n, and the
// first 2^m are exactly the grid i / 2^m, so the mean of 2, 4, 8 passes samples every ray as a
// step of 1/2, 1/4, 1/8 would. The sampling pattern of a thin transfer-function feature (the
// wood grain) averages out; what stays is the bias of compositing whole steps.

#include <cstdint>
#include <vector>

#include "kernels/core/image.hpp"

namespace cutaway {

// The radical inverse of k in base 2 (0, 1/2, 1/4, 3/4, 1/8, ...); 0 for pass 0 (the still itself).
double pass_phase(std::uint32_t pass);

// The pass counts whose means are sent: 1 (the still), 2, 4, 8, ... (each the regular grid of that
// many phases; between them the mean is an uneven quadrature whose error can rise) and `passes`,
// the last. The count after `done` passes: the next power of two above it, at most `passes`.
int next_sent_passes(int done, int passes);
// The most passes, up to n, whose mean is a whole grid: the largest power of two at most n.
int whole_grid_passes(int n);

// The running mean of a still's passes, exact: 16-bit sums of the 8-bit passes (64 passes of
// 255 fit), the mean rounded to nearest.
class StillAccumulator {
 public:
  // Starts over with the still's first pass.
  void start(const Image& first);
  // Adds the next pass (same size as the first; else InvalidArgument) and writes the mean of
  // all so far into `mean`. Returns whether the mean differs from the last one in any 8-bit
  // level (false: the still has converged).
  bool add(const Image& pass, Image& mean);
  int passes() const { return passes_; }

 private:
  int width_ = 0, height_ = 0, passes_ = 0;
  std::vector<std::uint16_t> sum_;  // RGB per pixel
  std::vector<std::uint8_t> last_;  // the last mean's RGB
};

}  // namespace cutaway
