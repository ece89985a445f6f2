// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/parts/polyhedron.hpp"

#include <algorithm>
#include <cmath>

namespace cutaway {

HalfSpace half_space_below(const Vec3d& point, const Vec3d& normal) { return {normal, dot(normal, point)}; }

ConvexPolyhedron ConvexPolyhedron::volume_box(const VolumeGeometry& g) {
  const std::array<Vec3d, 8> c = g.corners();  // bit 0: x, bit 1: y, bit 2: z (index space)
  ConvexPolyhedron p;
  // Faces of the index-space cube, counter-clockwise seen from outside for a right-handed map;
  // a left-handed direction matrix (det < 0) mirrors them, so reverse then.
  p.faces_ = {{c[0], c[4], c[6], c[2]}, {c[1], c[3], c[7], c[5]}, {c[0], c[1], c[5], c[4]},
              {c[2], c[6], c[7], c[3]}, {c[0], c[2], c[3], c[1]}, {c[4], c[5], c[7], c[6]}};
  if (determinant(g.direction) < 0)
    for (auto& f : p.faces_) std::reverse(f.begin(), f.end());
  return p;
}

void ConvexPolyhedron::clip(const HalfSpace& h) {
  const double scale = std::max(1.0, length(h.normal));
  const double eps = 1e-9 * scale;
  std::vector<std::vector<Vec3d>> out;
  std::vector<Vec3d> cap;
  for (const auto& f : faces_) {
    std::vector<Vec3d> kept;
    const std::size_t n = f.size();
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3d& a = f[i];
      const Vec3d& b = f[(i + 1) % n];
      const double da = dot(h.normal, a) - h.offset, db = dot(h.normal, b) - h.offset;
      const bool ina = da <= eps, inb = db <= eps;
      if (ina) kept.push_back(a);
      if (ina != inb) {
        const double t = da / (da - db);
        const Vec3d x = a + (b - a) * t;
        kept.push_back(x);
        cap.push_back(x);
      } else if (ina && std::fabs(da) <= eps) {
        cap.push_back(a);
      }
    }
    if (kept.size() >= 3) out.push_back(std::move(kept));
  }
  // The cap: the crossing points, ordered counter-clockwise about the outward normal +n.
  if (cap.size() >= 3) {
    Vec3d c{0, 0, 0};
    for (const auto& p : cap) c = c + p;
    c = c / double(cap.size());
    const Vec3d n = normalize(h.normal);
    Vec3d u = std::fabs(n.x) < 0.9 ? cross(n, Vec3d{1, 0, 0}) : cross(n, Vec3d{0, 1, 0});
    u = normalize(u);
    const Vec3d v = cross(n, u);
    std::sort(cap.begin(), cap.end(), [&](const Vec3d& a, const Vec3d& b) {
      return std::atan2(dot(a - c, v), dot(a - c, u)) < std::atan2(dot(b - c, v), dot(b - c, u));
    });
    std::vector<Vec3d> dedup;
    for (const auto& p : cap)
      if (dedup.empty() || length(p - dedup.back()) > 1e-9) dedup.push_back(p);
    while (dedup.size() > 1 && length(dedup.front() - dedup.back()) <= 1e-9) dedup.pop_back();
    if (dedup.size() >= 3) out.push_back(std::move(dedup));
  }
  faces_ = std::move(out);
}

double ConvexPolyhedron::volume() const {
  double v = 0;
  for (const auto& f : faces_)
    for (std::size_t i = 1; i + 1 < f.size(); ++i) v += dot(f[0], cross(f[i], f[i + 1]));
  return v / 6.0;
}

Vec3d ConvexPolyhedron::centroid() const {
  double v = 0;
  Vec3d c{0, 0, 0};
  for (const auto& f : faces_)
    for (std::size_t i = 1; i + 1 < f.size(); ++i) {
      const double t = dot(f[0], cross(f[i], f[i + 1]));  // 6 x the tetrahedron (origin, a, b, c)
      v += t;
      c = c + (f[0] + f[i] + f[i + 1]) * (t / 4.0);
    }
  return v != 0 ? c / v : Vec3d{0, 0, 0};
}

void ConvexPolyhedron::bounds(Vec3d& lo, Vec3d& hi) const {
  lo = {1e300, 1e300, 1e300};
  hi = {-1e300, -1e300, -1e300};
  for (const auto& f : faces_)
    for (const auto& p : f)
      for (int a = 0; a < 3; ++a) {
        lo[a] = std::min(lo[a], p[a]);
        hi[a] = std::max(hi[a], p[a]);
      }
}

}  // namespace cutaway
