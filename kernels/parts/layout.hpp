// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The force-based exploded-view layout: explosion away from the selected part (or the volume's
// centre), a viewing force that clears the line of sight to the selected part, spacing that keeps
// parts apart, and a return force toward the rest position. Each force is minus the gradient of
// an energy, and the layout is the energy's minimum found by L-BFGS with a backtracking line
// search, so the energy falls at every iteration (no oscillation) for every coefficient.

#include <cstdint>
#include <vector>

#include "kernels/core/math.hpp"

namespace cutaway {

struct LayoutCoefficients {
  // The scene document's names (protocol/SCENE.md): distance (was explode) and progress (was
  // factor).
  double distance = 0.5;  // k_e in [0, 2]: alone, a part moves k_e x progress x scale mm out
  double view = 0;        // k_v in [0, 10]: clear the line of sight to the selection (0: off)
  double spacing = 1;     // k_s in [0, 10]: keep bounding spheres apart
  double ret = 1;         // k_r in [0.25, 10]: stiffness of the pull back to the rest position
  double progress = 0;    // how far the explosion has gone, in [0, 1]; 0 leaves every part at rest
};

enum class Constraint : std::uint8_t { None, Axis, Plane, Pinned };

struct LayoutBody {
  Vec3d rest_center;  // mm, patient space
  double radius;      // bounding-sphere radius, mm, >= 0
  Constraint constraint = Constraint::None;
  Vec3d direction{0, 0, 1};  // the axis (Axis) or the plane's normal (Plane)
};

struct LayoutProblem {
  std::vector<LayoutBody> bodies;
  int selected = -1;            // index into bodies, or -1 for none
  Vec3d volume_center{0, 0, 0};
  double scale = 100;           // mm: the volume's size; forces and tolerances scale with it
  Vec3d eye{0, 0, 0};           // camera position (viewing force only)
  LayoutCoefficients k;
};

struct LayoutResult {
  std::vector<Vec3d> offsets;  // displacement of each body, mm
  int iterations = 0;
  bool converged = false;
  double residual = 0;            // largest force left over (stiffest coefficient x scale): ~ distance to the minimum / scale
  std::vector<double> energies;   // the layout energy before the first and after each iteration
};

// Throws InvalidArgument for coefficients outside their ranges or non-finite input.
void validate(const LayoutProblem& p);

// Deterministic: the same problem gives the same result. `start` (optional, one per body) warm
// starts from a previous layout.
LayoutResult solve_layout(const LayoutProblem& p, const std::vector<Vec3d>* start = nullptr, int max_iterations = 1000,
                          double tolerance = 1e-4);

// The direction used when two centres coincide: a fixed point of a golden-angle spiral on the
// sphere, one per body index.
Vec3d fallback_direction(int index);

// Smooth animation between layouts: offsets at time t of a transition of `duration` seconds.
std::vector<Vec3d> animate(const std::vector<Vec3d>& from, const std::vector<Vec3d>& to, double t, double duration);

}  // namespace cutaway
