// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include <gtest/gtest.h>

#include <cmath>
#include <tuple>

#include "kernels/core/error.hpp"
#include "kernels/parts/layout.hpp"
#include "kernels/parts/exploded.hpp"
#include "kernels/io/volume_io.hpp"

namespace cutaway {
namespace {

bool finite(const Vec3d& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

// n parts on a grid filling a 200 mm cube, like the cells of a slab and plane cut.
LayoutProblem grid_problem(int nx, int ny, int nz) {
  LayoutProblem p;
  p.scale = 200;
  for (int k = 0; k < nz; ++k)
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        p.bodies.push_back({{(i + 0.5) * 200.0 / nx - 100, (j + 0.5) * 200.0 / ny - 100, (k + 0.5) * 200.0 / nz - 100},
                            0.5 * std::sqrt(std::pow(200.0 / nx, 2) + std::pow(200.0 / ny, 2) + std::pow(200.0 / nz, 2))});
  p.k.progress = 1;
  return p;
}

TEST(Layout, ExplodeZeroLeavesEveryPartAtRest) {
  LayoutProblem p = grid_problem(2, 2, 2);
  p.k.progress = 0;
  const LayoutResult r = solve_layout(p);
  EXPECT_TRUE(r.converged);
  for (const auto& o : r.offsets) EXPECT_EQ(length(o), 0.0);
}

TEST(Layout, OnePartMovesByTheExplodeDistance) {
  LayoutProblem p;
  p.scale = 100;
  p.bodies = {{{0, 0, 0}, 10}};  // on the centre of explosion: r = 0
  p.k = {0.5, 0, 1, 1, 1};
  const LayoutResult r = solve_layout(p);
  ASSERT_TRUE(r.converged);
  EXPECT_TRUE(finite(r.offsets[0]));
  EXPECT_NEAR(length(r.offsets[0]), 0.5 * 100, 0.5);  // k_e f R
  EXPECT_NEAR(length(r.offsets[0] / length(r.offsets[0]) - fallback_direction(0)), 0, 1e-6);
}

TEST(Layout, CoincidentCentresSeparateDeterministically) {
  LayoutProblem p;
  p.scale = 100;
  for (int i = 0; i < 6; ++i) p.bodies.push_back({{5, 5, 5}, 8});
  p.volume_center = {5, 5, 5};
  p.k.progress = 1;
  const LayoutResult a = solve_layout(p), b = solve_layout(p);
  ASSERT_TRUE(a.converged);
  for (std::size_t i = 0; i < a.offsets.size(); ++i) {
    EXPECT_TRUE(finite(a.offsets[i]));
    EXPECT_EQ(a.offsets[i].x, b.offsets[i].x);  // bitwise the same
    for (std::size_t j = 0; j < i; ++j) EXPECT_GT(length(a.offsets[i] - a.offsets[j]), 1.0);
  }
}

class LayoutExtremes : public ::testing::TestWithParam<std::tuple<double, double, double, double>> {};

TEST_P(LayoutExtremes, TwoHundredFiftySixPartsConvergeWithoutOscillation) {
  const auto [ke, kv, ks, kr] = GetParam();
  LayoutProblem p = grid_problem(8, 8, 4);
  p.k = {ke, kv, ks, kr, 1};
  p.selected = 100;
  p.eye = {0, -600, 0};
  const LayoutResult r = solve_layout(p);
  EXPECT_TRUE(r.converged) << "residual " << r.residual << " after " << r.iterations;
  EXPECT_LE(r.iterations, 1000);
  for (const auto& o : r.offsets) ASSERT_TRUE(finite(o));
  // No oscillation: the layout energy never rises.
  for (std::size_t i = 1; i < r.energies.size(); ++i) ASSERT_LE(r.energies[i], r.energies[i - 1]) << "iteration " << i;
}

INSTANTIATE_TEST_SUITE_P(Coefficients, LayoutExtremes,
                         ::testing::Combine(::testing::Values(0.0, 2.0), ::testing::Values(0.0, 10.0),
                                            ::testing::Values(0.0, 10.0), ::testing::Values(0.25, 10.0)));

TEST(Layout, ConstraintsAndPins) {
  LayoutProblem p = grid_problem(2, 2, 1);
  p.bodies[0].constraint = Constraint::Axis;
  p.bodies[0].direction = {0, 0, 1};
  p.bodies[1].constraint = Constraint::Plane;
  p.bodies[1].direction = {0, 0, 1};
  p.bodies[2].constraint = Constraint::Pinned;
  const LayoutResult r = solve_layout(p);
  EXPECT_NEAR(r.offsets[0].x, 0, 1e-9);
  EXPECT_NEAR(r.offsets[0].y, 0, 1e-9);
  EXPECT_NEAR(r.offsets[1].z, 0, 1e-9);
  EXPECT_GT(length(r.offsets[1]), 1);
  EXPECT_EQ(length(r.offsets[2]), 0.0);
  EXPECT_GT(length(r.offsets[3]), 1);
}

TEST(Layout, ViewingForceClearsTheLineOfSight) {
  LayoutProblem p;
  p.scale = 100;
  p.bodies = {{{0, 0, 0}, 10}, {{0, -30, 0}, 10}};  // part 1 sits between the eye and part 0
  p.selected = 0;
  p.eye = {0, -500, 0};
  p.k = {0.0, 5, 0, 1, 1};
  const LayoutResult r = solve_layout(p);
  ASSERT_TRUE(r.converged);
  const Vec3d q = p.bodies[1].rest_center + r.offsets[1];
  EXPECT_GT(std::hypot(q.x, q.z), 10.0) << "moved well off the line of sight";
  p.k.view = 0;
  EXPECT_LT(length(solve_layout(p).offsets[1]), 1e-9);
}

TEST(Layout, ValidationAndAnimation) {
  LayoutProblem p = grid_problem(1, 1, 2);
  p.k.ret = 0;
  EXPECT_THROW(solve_layout(p), InvalidArgument);
  p.k.ret = 1;
  p.k.progress = 1.5;
  EXPECT_THROW(solve_layout(p), InvalidArgument);
  p.k.progress = 1;
  p.selected = 7;
  EXPECT_THROW(solve_layout(p), InvalidArgument);
  const std::vector<Vec3d> a = {{0, 0, 0}}, b = {{10, 0, 0}};
  EXPECT_EQ(animate(a, b, 0, 1)[0].x, 0);
  EXPECT_EQ(animate(a, b, 0.5, 1)[0].x, 5);
  EXPECT_EQ(animate(a, b, 2, 1)[0].x, 10);
}

TEST(ExplodedView, SolvesOnlyWhenItsInputsChangeAndAnimates) {
  const VolumePtr v = make_phantom(48, 48, 48);
  CutSpec cut;
  cut.slab_axis = 2, cut.slabs = 5;
  ExplodedView view(v, nullptr, cut);
  view.set_animation(1.0);
  ExplodeSpec ex;
  ex.k.progress = 1;
  const Vec3d eye{0, -300, 0};
  EXPECT_TRUE(view.set_layout(ex, eye, 0.0));
  EXPECT_FALSE(view.set_layout(ex, eye, 0.1));                  // nothing changed
  EXPECT_FALSE(view.set_layout(ex, Vec3d{300, 0, 0}, 0.2));     // the eye, with the viewing force off
  EXPECT_EQ(view.solves(), 1u);
  // The animation: at rest at t = 0, part way at 0.5, there at 1, and smooth (no overshoot).
  const double top = view.layout().offsets[4].z;
  ASSERT_GT(top, 1);
  EXPECT_NEAR(view.parts_at(0.0)[4].offset.z, 0, 1e-12);
  const double mid = view.parts_at(0.5)[4].offset.z;
  EXPECT_NEAR(mid, 0.5 * top, 1e-9);
  EXPECT_NEAR(view.parts_at(1.0)[4].offset.z, top, 1e-12);
  EXPECT_NEAR(view.parts_at(5.0)[4].offset.z, top, 1e-12);
  EXPECT_FALSE(view.animating(1.5));
  // The viewing force on: now the eye is an input.
  ex.k.view = 1;
  ex.selected = 2;
  EXPECT_TRUE(view.set_layout(ex, eye, 2.0));
  EXPECT_FALSE(view.set_layout(ex, eye, 2.1));
  EXPECT_TRUE(view.set_layout(ex, Vec3d{300, 0, 0}, 2.2));
  EXPECT_EQ(view.solves(), 3u);
  // A new layout mid-animation starts from where the parts are, not from where they were going.
  const double before = view.parts_at(2.2)[4].offset.z;
  ex.k.progress = 0;
  EXPECT_TRUE(view.set_layout(ex, eye, 2.2));
  EXPECT_NEAR(view.parts_at(2.2)[4].offset.z, before, 1e-9);
  EXPECT_NEAR(view.parts_at(3.2)[4].offset.z, 0, 1e-9);
}

}  // namespace
}  // namespace cutaway
