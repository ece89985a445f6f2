// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/parts/labels.hpp"

#include <algorithm>
#include <cmath>
#include <mutex>

#include "kernels/core/error.hpp"
#include "kernels/core/thread_pool.hpp"
#include "kernels/core/derived_cache.hpp"

namespace cutaway {

const LabelInfo* LabelPartition::find(int label) const {
  const auto it = std::lower_bound(labels.begin(), labels.end(), label, [](const LabelInfo& l, int v) { return l.label < v; });
  return it != labels.end() && it->label == label ? &*it : nullptr;
}

namespace {

struct Accumulator {
  std::int64_t voxels = 0;
  std::array<std::int64_t, 3> lo{INT64_MAX, INT64_MAX, INT64_MAX}, hi{-1, -1, -1};
  double sx = 0, sy = 0, sz = 0;
};

template <class T>
std::shared_ptr<LabelPartition> build(const Volume& v, const T* p) {
  const auto& d = v.dims();
  if (v.min_value() < 0 || v.max_value() > 65535)
    throw InvalidArgument("label map '" + v.name() + "' holds values outside [0, 65535]");
  // The value range bounds the labels, so the tables are only as long as needed.
  const int kLabels = int(v.max_value()) + 1;
  // One table per slab of slices, merged afterwards: no locks in the loop.
  const std::int64_t slabs = std::min<std::int64_t>(d[2], 4 * std::int64_t(ThreadPool::shared().size()));
  std::vector<std::vector<Accumulator>> part(static_cast<std::size_t>(slabs));
  std::vector<int> bad(static_cast<std::size_t>(slabs), 0);
  ThreadPool::shared().parallel_for(slabs, [&](std::int64_t s) {
    auto& acc = part[std::size_t(s)];
    acc.assign(kLabels, Accumulator{});
    const std::int64_t z0 = d[2] * s / slabs, z1 = d[2] * (s + 1) / slabs;
    for (std::int64_t k = z0; k < z1; ++k)
      for (std::int64_t j = 0; j < d[1]; ++j)
        for (std::int64_t i = 0; i < d[0]; ++i) {
          const T raw = p[i + d[0] * (j + d[1] * k)];
          const double lv = double(raw);
          if (lv == 0) continue;
          if (!(lv > 0 && lv < kLabels && lv == std::floor(lv))) {
            bad[std::size_t(s)] = 1;
            continue;
          }
          Accumulator& a = acc[std::size_t(lv)];
          ++a.voxels;
          const std::int64_t c[3] = {i, j, k};
          for (int ax = 0; ax < 3; ++ax) a.lo[ax] = std::min(a.lo[ax], c[ax]), a.hi[ax] = std::max(a.hi[ax], c[ax]);
          a.sx += double(i), a.sy += double(j), a.sz += double(k);
        }
  });
  if (std::any_of(bad.begin(), bad.end(), [](int b) { return b; }))
    throw InvalidArgument("label map '" + v.name() + "' holds values that are not labels (integers in [0, 65535])");
  auto out = std::make_shared<LabelPartition>();
  out->label_volume_id = v.id();
  const Affine<double> i2p = v.geometry().index_to_patient();
  for (int l = 1; l < kLabels; ++l) {
    Accumulator m;
    for (const auto& acc : part) {
      const Accumulator& a = acc[std::size_t(l)];
      if (!a.voxels) continue;
      m.voxels += a.voxels;
      for (int ax = 0; ax < 3; ++ax) m.lo[ax] = std::min(m.lo[ax], a.lo[ax]), m.hi[ax] = std::max(m.hi[ax], a.hi[ax]);
      m.sx += a.sx, m.sy += a.sy, m.sz += a.sz;
    }
    if (!m.voxels) continue;
    LabelInfo info;
    info.label = l;
    info.voxels = m.voxels;
    info.index_lo = m.lo;
    info.index_hi = m.hi;
    const double n = double(m.voxels);
    info.centroid = i2p.apply({m.sx / n, m.sy / n, m.sz / n});
    out->labels.push_back(info);
  }
  return out;
}

DerivedCache<LabelPartition>& cache() {
  static DerivedCache<LabelPartition> c;
  return c;
}

}  // namespace

std::shared_ptr<const LabelPartition> label_partition(const Volume& labels) {
  return cache().get(labels.id(), [&] { return visit_voxels(labels, [&](const auto* p) { return build(labels, p); }); });
}

std::shared_ptr<const std::vector<std::uint16_t>> label_voxels(const Volume& labels) {
  static DerivedCache<std::vector<std::uint16_t>> voxels;
  label_partition(labels);  // validates: integers in [0, 65535]
  return voxels.get(labels.id(), [&] {
    return visit_voxels(labels, [&](const auto* p) {
      auto out = std::make_shared<std::vector<std::uint16_t>>(std::size_t(labels.geometry().voxel_count()));
      std::uint16_t* o = out->data();
      ThreadPool::shared().parallel_for(labels.dims()[2], [&](std::int64_t k) {
        const std::int64_t n = labels.dims()[0] * labels.dims()[1];
        for (std::int64_t i = k * n; i < (k + 1) * n; ++i) o[i] = std::uint16_t(double(p[i]));
      });
      return out;
    });
  });
}

void check_aligned(const VolumeGeometry& data, const VolumeGeometry& labels, double tolerance_mm) {
  if (data.dims != labels.dims)
    throw InvalidArgument("label map is " + std::to_string(labels.dims[0]) + "x" + std::to_string(labels.dims[1]) + "x" +
                          std::to_string(labels.dims[2]) + " voxels, the data " + std::to_string(data.dims[0]) + "x" +
                          std::to_string(data.dims[1]) + "x" + std::to_string(data.dims[2]));
  const auto a = data.corners(), b = labels.corners();
  double worst = 0;
  for (int i = 0; i < 8; ++i) worst = std::max(worst, length(a[i] - b[i]));
  if (worst > tolerance_mm)
    throw InvalidArgument("label map and data are not aligned: their boxes differ by up to " + std::to_string(worst) + " mm");
}

}  // namespace cutaway
