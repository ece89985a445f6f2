// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/core/scene.hpp"

#include <cmath>
#include <string>

#include "kernels/core/error.hpp"

namespace cutaway {

void validate(const Scene& s) {
  if (!s.volume) throw InvalidArgument("scene.volume: no volume");
  if (s.width < 1 || s.width > kMaxImageSide || s.height < 1 || s.height > kMaxImageSide)
    throw InvalidArgument("scene.size: width and height must be in [1, " + std::to_string(kMaxImageSide) + "]");
  for (int c = 0; c < 3; ++c)
    if (!(s.background[c] >= 0 && s.background[c] <= 1))
      throw InvalidArgument("scene.background: each channel in [0, 1]");
  validate(s.transfer_function);
  validate(s.camera);
  validate(s.quality);
  if (s.parts.size() > std::size_t(kMaxParts))
    throw InvalidArgument("scene.parts: at most " + std::to_string(kMaxParts) + " parts");
  if (!(s.context_opacity >= 0 && s.context_opacity <= 10))
    throw InvalidArgument("scene.context.opacity: must be in [0, 10]");
  if (s.context_transfer_function) validate(*s.context_transfer_function);
  if (s.labels) {
    const auto& a = s.volume->dims();
    const auto& b = s.labels->dims();
    if (a != b)
      throw InvalidArgument("scene.labels: the label map is " + std::to_string(b[0]) + "x" + std::to_string(b[1]) + "x" +
                            std::to_string(b[2]) + " but the volume is " + std::to_string(a[0]) + "x" +
                            std::to_string(a[1]) + "x" + std::to_string(a[2]));
  }
  for (std::size_t i = 0; i < s.parts.size(); ++i) {
    const ScenePart& p = s.parts[i];
    const std::string f = "scene.parts[" + std::to_string(i) + "]";
    if (p.region.size() > std::size_t(kMaxPartPlanes))
      throw InvalidArgument(f + ".region: at most " + std::to_string(kMaxPartPlanes) + " planes");
    for (const HalfSpace& h : p.region) {
      const double n = length(h.normal);
      if (!std::isfinite(n) || !(n > 1e-12) || !std::isfinite(h.offset))
        throw InvalidArgument(f + ".region: a plane needs a finite, non-zero normal and a finite offset");
    }
    if (!p.labels.empty() && !s.labels) throw InvalidArgument(f + ".labels: the scene has no label map");
    for (int l : p.labels)
      if (l < 1 || l > 65535) throw InvalidArgument(f + ".labels: " + std::to_string(l) + " is not in [1, 65535]");
    for (int a = 0; a < 3; ++a)
      if (!std::isfinite(p.offset[a]) || std::abs(p.offset[a]) > 1e6 || !std::isfinite(p.pivot[a]))
        throw InvalidArgument(f + ".offset: each component finite and within 1e6 mm");
    // A rotation: orthonormal with determinant +1.
    const Mat3d rtr = transpose(p.rotation) * p.rotation;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c)
        if (!(std::abs(rtr.m[r][c] - (r == c ? 1.0 : 0.0)) < 1e-6))
          throw InvalidArgument(f + ".rotation: not a rotation (R^T R must be the identity)");
    if (!(determinant(p.rotation) > 0)) throw InvalidArgument(f + ".rotation: a reflection, not a rotation");
    if (!(p.opacity >= 0 && p.opacity <= 10)) throw InvalidArgument(f + ".opacity: must be in [0, 10]");
    if (p.transfer_function) validate(*p.transfer_function);
  }
}

}  // namespace cutaway
