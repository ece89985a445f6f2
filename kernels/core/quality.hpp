// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace cutaway {

enum class Interpolation : std::uint8_t { Hardware, Software };

// How a segment between two samples is classified: the transfer function at one value (post),
// its integral between the values at the segment's ends (pre-integrated; docs/RENDERING.md), or
// pre-integrated where a table the frame draws with has a feature the step can miss and post
// elsewhere (auto: on smooth tables post is as accurate and cheaper; docs/PERFORMANCE.md).
enum class Classification : std::uint8_t { Post, PreIntegrated, Auto };

// The knobs that trade speed for accuracy. A preset is a named set of them; each can be set alone.
struct Quality {
  std::string name = "standard";
  double step_voxels = 0.5;       // sample spacing along a ray, in units of the smallest voxel spacing
  double resolution_scale = 1.0;  // internal image size over output size, in (0, 1]
  bool shading = false;           // Blinn–Phong with central-difference gradients
  bool jitter = false;            // per-pixel random offset of the sample grid
  Interpolation interpolation = Interpolation::Hardware;  // CUDA's texture filter or software
  // Stop a ray once its opacity reaches this; 1 disables termination.
  double termination_opacity = 1.0 - 1.0 / 255.0;
  bool empty_space_skipping = true;
  int lut_size = 2048;            // transfer-function table entries, in [2, 65536]
  Classification classification = Classification::Auto;
  bool double_precision = false;  // the reference renderer's arithmetic
  // Progressive stills: passes of the still, each with its sample grid shifted along the rays
  // (pass k by the radical inverse of k in base 2 of a step: 1/2, 1/4, 3/4, ...), averaged into the
  // still image and sent as each ends; they stop early once a pass changes no 8-bit level. 1: the
  // still alone. In [1, kMaxPasses]; the interactive quality ignores it.
  int passes = 1;
  // Frames per second to hold while moving (0: off). A session's interactive frames then render
  // at the resolution scale that its measured frame time says holds this rate, between
  // kMinAdaptiveScale and resolution_scale; the still never does.
  double target_fps = 0;
};

inline constexpr int kMaxPasses = 64;

// The smallest resolution scale a target_fps may choose: 1/16 of the output's rays per axis.
inline constexpr double kMinAdaptiveScale = 1.0 / 16;

const char* classification_name(Classification c);  // "post", "pre-integrated", "auto"
// Throws InvalidArgument for another name.
Classification classification_from_name(const std::string& name);

// interactive, standard, high, reference. Throws InvalidArgument for an unknown name.
Quality quality_preset(const std::string& name);
const std::vector<std::string>& quality_names();
// Throws InvalidArgument naming the knob and its range.
void validate(const Quality& q);

}  // namespace cutaway
