// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/core/quality.hpp"

#include <cmath>

#include "kernels/core/error.hpp"

namespace cutaway {

const std::vector<std::string>& quality_names() {
  static const std::vector<std::string> n = {"interactive", "standard", "high", "reference"};
  return n;
}

Quality quality_preset(const std::string& name) {
  Quality q;
  q.name = name;
  if (name == "interactive") {
    q.step_voxels = 1.0;
    q.resolution_scale = 0.5;
    q.termination_opacity = 0.98;
    q.lut_size = 1024;
  } else if (name == "standard") {
    q.passes = 8;  // otherwise the defaults above
  } else if (name == "high") {
    q.passes = 8;
    q.step_voxels = 0.25;
    q.shading = true;
    q.interpolation = Interpolation::Software;
    q.termination_opacity = 1.0 - 0.5 / 255.0;
    q.lut_size = 4096;
  } else if (name == "reference") {
    q.step_voxels = 1.0 / 16.0;
    q.interpolation = Interpolation::Software;
    q.termination_opacity = 1.0;
    q.empty_space_skipping = false;
    q.lut_size = 65536;
    q.double_precision = true;
    // The ground truth: at 1/16 voxel both classifications converge; post assumes nothing about
    // the field between samples.
    q.classification = Classification::Post;
  } else {
    throw InvalidArgument("unknown quality '" + name +
                          "' (known: interactive, standard, high, reference)");
  }
  return q;
}

const char* classification_name(Classification c) {
  switch (c) {
    case Classification::Post: return "post";
    case Classification::PreIntegrated: return "pre-integrated";
    case Classification::Auto: break;
  }
  return "auto";
}

Classification classification_from_name(const std::string& name) {
  for (const Classification c : {Classification::Post, Classification::PreIntegrated, Classification::Auto})
    if (name == classification_name(c)) return c;
  throw InvalidArgument("unknown classification '" + name + "' (known: post, pre-integrated, auto)");
}

void validate(const Quality& q) {
  if (!(q.step_voxels >= 1e-3 && q.step_voxels <= 16))
    throw InvalidArgument("quality.step_voxels: must be in [0.001, 16]");
  if (!(q.resolution_scale >= 1.0 / 64 && q.resolution_scale <= 1))
    throw InvalidArgument("quality.resolution_scale: must be in [1/64, 1]");
  if (!(q.termination_opacity >= 0.5 && q.termination_opacity <= 1))
    throw InvalidArgument("quality.termination: must be in [0.5, 1]");
  if (q.lut_size < 2 || q.lut_size > 65536) throw InvalidArgument("quality.lut_size: must be in [2, 65536]");
  if (q.passes < 1 || q.passes > kMaxPasses) throw InvalidArgument("quality.passes: must be in [1, 64]");
  if (!(q.target_fps >= 0 && q.target_fps <= 240)) throw InvalidArgument("quality.target_fps: must be in [0, 240]");
}

}  // namespace cutaway
