// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/core/volume.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "kernels/core/error.hpp"
#include "kernels/core/thread_pool.hpp"

namespace cutaway {

const char* to_string(VolumeError::Kind kind) {
  switch (kind) {
    case VolumeError::Kind::NotFound: return "not_found";
    case VolumeError::Kind::Io: return "io";
    case VolumeError::Kind::Truncated: return "truncated";
    case VolumeError::Kind::BadHeader: return "bad_header";
    case VolumeError::Kind::Unsupported: return "unsupported";
    case VolumeError::Kind::TooLarge: return "too_large";
    case VolumeError::Kind::BadData: return "bad_data";
  }
  return "unknown";
}

std::size_t scalar_size(ScalarType t) {
  switch (t) {
    case ScalarType::U8: return 1;
    case ScalarType::I16:
    case ScalarType::U16: return 2;
    case ScalarType::F32: return 4;
  }
  return 1;
}

const char* to_string(ScalarType t) {
  switch (t) {
    case ScalarType::U8: return "u8";
    case ScalarType::I16: return "i16";
    case ScalarType::U16: return "u16";
    case ScalarType::F32: return "f32";
  }
  return "?";
}

Affine<double> VolumeGeometry::index_to_patient() const {
  Mat3d m = direction;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.m[r][c] *= spacing[c];
  return {m, origin};
}

Affine<double> VolumeGeometry::patient_to_index() const { return inverse(index_to_patient()); }

Vec3d VolumeGeometry::center() const {
  const Vec3d c{(dims[0] - 1) * 0.5, (dims[1] - 1) * 0.5, (dims[2] - 1) * 0.5};
  return index_to_patient().apply(c);
}

std::array<Vec3d, 8> VolumeGeometry::corners() const {
  std::array<Vec3d, 8> out;
  const Affine<double> a = index_to_patient();
  for (int i = 0; i < 8; ++i) {
    const Vec3d p{(i & 1) ? dims[0] - 0.5 : -0.5, (i & 2) ? dims[1] - 0.5 : -0.5,
                  (i & 4) ? dims[2] - 0.5 : -0.5};
    out[i] = a.apply(p);
  }
  return out;
}

void validate(const VolumeGeometry& g) {
  std::int64_t total = 1;
  for (int i = 0; i < 3; ++i) {
    if (g.dims[i] < 1 || g.dims[i] > kMaxDim)
      throw InvalidArgument("volume dimension " + std::to_string(g.dims[i]) + " outside [1, " +
                            std::to_string(kMaxDim) + "]");
    if (total > kMaxVoxels / g.dims[i])
      throw InvalidArgument("volume has more than 2^36 voxels");
    total *= g.dims[i];
    if (!(std::isfinite(g.spacing[i]) && g.spacing[i] > 0))
      throw InvalidArgument("volume spacing must be positive and finite");
    // Single-precision ray arithmetic needs spacings and positions of sane size (1e38 mm or
    // 1e-38 mm voxels opened and then never rendered).
    if (!(g.spacing[i] >= kMinSpacingMm && g.spacing[i] <= kMaxSpacingMm)) {
      char text[96];
      std::snprintf(text, sizeof text, "volume spacing %g mm outside [1e-6, 1e6] mm", g.spacing[i]);
      throw InvalidArgument(text);
    }
    if (!(std::isfinite(g.origin[i]) && std::fabs(g.origin[i]) <= 1e9))
      throw InvalidArgument("volume origin must be finite and within 1e9 mm");
  }
  const double lo = std::min({g.spacing[0], g.spacing[1], g.spacing[2]}), hi = std::max({g.spacing[0], g.spacing[1], g.spacing[2]});
  if (hi > 1e4 * lo) throw InvalidArgument("volume spacings differ by more than a factor of 10^4");
  const double det = determinant(g.direction);
  if (!(std::isfinite(det) && std::fabs(det) > 1e-6))
    throw InvalidArgument("volume direction matrix is singular");
}

std::unique_ptr<std::byte[]> Volume::allocate(const VolumeGeometry& g, ScalarType type) {
  validate(g);
  return std::unique_ptr<std::byte[]>(new std::byte[std::size_t(g.voxel_count()) * scalar_size(type)]);
}

namespace {

template <class T>
void value_range(const T* p, std::int64_t n, double& lo, double& hi, bool& non_finite) {
  const std::int64_t chunk = std::int64_t(1) << 22;
  const std::int64_t chunks = (n + chunk - 1) / chunk;
  std::vector<double> los(static_cast<std::size_t>(chunks)), his(static_cast<std::size_t>(chunks));
  std::atomic<bool> bad{false};
  ThreadPool::shared().parallel_for(chunks, [&](std::int64_t c) {
    const std::int64_t b = c * chunk, e = std::min(n, b + chunk);
    T l = p[b], h = p[b];
    bool nf = false;
    for (std::int64_t i = b; i < e; ++i) {
      const T v = p[i];
      if constexpr (std::is_floating_point_v<T>) {
        if (!std::isfinite(v)) {
          nf = true;
          continue;
        }
        if (!std::isfinite(l)) l = h = v;
      }
      l = v < l ? v : l;
      h = v > h ? v : h;
    }
    if (nf) bad = true;
    los[std::size_t(c)] = double(l);
    his[std::size_t(c)] = double(h);
  });
  lo = *std::min_element(los.begin(), los.end());
  hi = *std::max_element(his.begin(), his.end());
  non_finite = bad;
}

std::atomic<std::uint64_t> next_volume_id{1};

}  // namespace

std::shared_ptr<const Volume> Volume::create(const VolumeGeometry& geometry, ScalarType type,
                                             std::unique_ptr<std::byte[]> data, std::string name,
                                             std::string units) {
  validate(geometry);
  if (!data) throw InvalidArgument("volume has no data");
  std::shared_ptr<Volume> v(new Volume());
  v->geometry_ = geometry;
  v->type_ = type;
  v->data_ = std::move(data);
  v->name_ = std::move(name);
  v->units_ = std::move(units);
  v->id_ = next_volume_id++;
  bool non_finite = false;
  visit_voxels(*v, [&](const auto* p) {
    value_range(p, geometry.voxel_count(), v->min_, v->max_, non_finite);
  });
  if (non_finite) throw InvalidArgument("volume holds NaN or infinite values");
  return v;
}

double Volume::value(std::int64_t i, std::int64_t j, std::int64_t k) const {
  const std::int64_t idx = i + geometry_.dims[0] * (j + geometry_.dims[1] * k);
  return visit_voxels(*this, [&](const auto* p) { return double(p[idx]); });
}

}  // namespace cutaway
