// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/render/pick.hpp"

#include <algorithm>
#include <cmath>
#include <memory>

#include "kernels/core/error.hpp"
#include "kernels/parts/labels.hpp"
#include "kernels/render/frame_setup.hpp"
#include "kernels/render/raycast.hpp"

namespace cutaway {

Pick pick_part(const Scene& s, double x, double y) {
  if (!(x >= 0 && x <= 1 && y >= 0 && y <= 1)) throw InvalidArgument("pick: x and y must be in [0, 1]");
  validate(s);
  Pick best;
  if (s.parts.empty()) return best;
  const int w = s.width, h = s.height;
  const FrameParams<double> fp = make_frame_params<double>(s, w, h);
  const int px = std::min(w - 1, int(x * w)), py = std::min(h - 1, int(y * h));
  const Ray<double> ray = make_ray(fp.camera, px, py, w, h);

  // Each visible part's way from patient space (moved) back to its rest frame, and its index box.
  const VolumeGeometry& g = s.volume->geometry();
  const Affine<double> p2i = g.patient_to_index();
  struct Moved {
    Affine<double> to_rest;
    const TransferFunction* tf;
    double opacity;
  };
  std::vector<Moved> moved(s.parts.size());
  for (std::size_t i = 0; i < s.parts.size(); ++i) {
    const ScenePart& p = s.parts[i];
    moved[i] = {inverse(p.motion()), p.transfer_function ? &*p.transfer_function : &s.transfer_function, p.opacity};
  }
  std::shared_ptr<const std::vector<std::uint16_t>> labels;
  if (s.labels) labels = label_voxels(*s.labels);

  // March the union of the parts' moved boxes: from the nearest to the farthest corner.
  double t0 = 1e300, t1 = -1e300;
  const std::array<Vec3d, 8> corners = g.corners();
  for (std::size_t i = 0; i < s.parts.size(); ++i) {
    const ScenePart& p = s.parts[i];
    if (!p.visible) continue;
    const Affine<double> motion = p.motion();
    for (const Vec3d& c : corners) {
      const double t = dot(motion.apply(c) - ray.origin, ray.dir);
      t0 = std::min(t0, t);
      t1 = std::max(t1, t);
    }
  }
  t0 = std::max(t0, ray.t_min);
  if (!(t1 > t0)) return best;
  const double spacing = std::min({g.spacing.x, g.spacing.y, g.spacing.z});
  const double step = std::max(0.5 * spacing, (t1 - t0) / 20000);  // at most 20000 steps
  std::vector<double> gained(s.parts.size(), 0);
  double transmittance = 1;
  const auto& d = g.dims;
  for (double t = t0 + 0.5 * step; t < t1; t += step) {
    const Vec3d world = ray.origin + ray.dir * t;
    for (std::size_t i = 0; i < s.parts.size(); ++i) {
      const ScenePart& p = s.parts[i];
      if (!p.visible || p.opacity <= 0) continue;
      const Vec3d rest = moved[i].to_rest.apply(world);
      const Vec3d q = p2i.apply(rest);
      const std::int64_t vi = std::llround(q.x), vj = std::llround(q.y), vk = std::llround(q.z);
      if (vi < 0 || vj < 0 || vk < 0 || vi >= d[0] || vj >= d[1] || vk >= d[2]) continue;
      bool inside = true;
      for (const HalfSpace& hs : p.region) inside = inside && hs.contains(rest);
      if (!inside) continue;
      if (!p.labels.empty()) {
        if (!labels) continue;
        const int l = (*labels)[std::size_t((vk * d[1] + vj) * d[0] + vi)];
        if (std::find(p.labels.begin(), p.labels.end(), l) == p.labels.end()) continue;
      }
      const double alpha = moved[i].tf->alpha_at(s.volume->value(vi, vj, vk));
      const double sigma = extinction_from_alpha(alpha, moved[i].tf->unit_distance_mm) * moved[i].opacity;
      const double a = 1 - std::exp(-sigma * step);
      gained[i] += transmittance * a;
      transmittance *= 1 - a;
      if (transmittance < 0.5) {
        best.part = int(i);
        best.opacity = 1 - transmittance;
        best.point = rest;
        return best;
      }
      break;  // parts at rest tile space: one part per point
    }
  }
  const auto top = std::max_element(gained.begin(), gained.end());
  best.opacity = 1 - transmittance;
  if (*top > 1e-3) best.part = int(top - gained.begin());
  return best;
}

}  // namespace cutaway
