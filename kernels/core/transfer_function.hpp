// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "kernels/core/math.hpp"

namespace cutaway {

enum class RenderMode : std::uint8_t { Composite, Mip, Minip };
const char* to_string(RenderMode m);

struct OpacityPoint {
  double value;  // data value (HU for CT)
  double alpha;  // opacity over one unit_distance, in [0, 1]
};

struct ColorPoint {
  double value;
  Vec3d rgb;  // each in [0, 1]
};

// Blinn–Phong coefficients, used when shading is on.
struct Material {
  double ambient = 0.2, diffuse = 0.8, specular = 0.2, shininess = 10;
};

// Maps the control points' span [first, last value] onto [level - width/2, level + width/2].
struct WindowLevel {
  double width;  // > 0
  double level;
};

// A 1D RGBA transfer function: piecewise-linear opacity and colour over the data value, constant
// beyond the first and last points. Opacity is per unit_distance_mm of ray length (VTK's scalar
// opacity unit distance), so an image does not change with the step size.
struct TransferFunction {
  std::string name;
  std::vector<OpacityPoint> opacity;  // ascending values, at least one
  std::vector<ColorPoint> color;      // ascending values, at least one
  double unit_distance_mm = 1.0;
  RenderMode mode = RenderMode::Composite;
  Material material;
  std::optional<WindowLevel> window;

  // Opacity and colour at data value v, window/level applied.
  double alpha_at(double v) const;
  Vec3d color_at(double v) const;
  // The control points' own span, before window/level.
  double span_lo() const;
  double span_hi() const;
  // A stable 64-bit digest of everything that changes an image; caches key on it.
  std::uint64_t digest() const;
};

// Throws InvalidArgument naming the offending field.
void validate(const TransferFunction& tf);

// Names of the built-in presets, in display order.
const std::vector<std::string>& preset_names();
// Builds preset `name` (3D Slicer's volume-rendering presets, plus MIP and MinIP, whose grey ramp
// spans [vmin, vmax]). Throws InvalidArgument for an unknown name.
TransferFunction make_preset(const std::string& name, double vmin, double vmax);

// Extinction per mm for opacity `alpha` over `unit_distance_mm`: -log1p(-alpha) / unit.
// Opacity 1 maps to kMaxExtinction, finite so that extinction * length never makes NaN.
inline constexpr double kMaxExtinction = 1e20;
double extinction_from_alpha(double alpha, double unit_distance_mm);

}  // namespace cutaway
