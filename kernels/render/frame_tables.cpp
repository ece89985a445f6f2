// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// A frame's tables and empty-space skipping (kernels/render/frame_setup.hpp): the brick grids
// (one per volume, shared), the baked transfer-function tables with their integrals, the bricks'
// occupancy per table, FrameTables (built once per table_key for every backend) and the key.
// frame_setup.cpp makes the rest of a frame's parameters and compiles its parts.
#include "kernels/render/frame_setup.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "kernels/core/thread_pool.hpp"
#include "kernels/core/derived_cache.hpp"
#include "kernels/core/error.hpp"
#include "kernels/render/ray_basics.hpp"
#include "kernels/render/renderer.hpp"

namespace cutaway {

namespace {

template <class T>
std::shared_ptr<BrickGrid> build_brick_grid(const Volume& v, const T* p) {
  auto g = std::make_shared<BrickGrid>();
  const auto& d = v.dims();
  const int B = 1 << g->shift;
  g->nx = int((d[0] + B - 1) / B);
  g->ny = int((d[1] + B - 1) / B);
  g->nz = int((d[2] + B - 1) / B);
  g->dims = d;
  const std::size_t n = std::size_t(g->nx) * g->ny * g->nz;
  g->lo.assign(n, 0.f);
  g->hi.assign(n, 0.f);
  ThreadPool::shared().parallel_for(g->nz, [&](std::int64_t bz) {
    for (int by = 0; by < g->ny; ++by)
      for (int bx = 0; bx < g->nx; ++bx) {
        // A sample in the brick interpolates voxels [b B, (b + 1) B] (one voxel of apron).
        const std::int64_t x0 = std::int64_t(bx) * B, x1 = std::min<std::int64_t>(d[0] - 1, x0 + B);
        const std::int64_t y0 = std::int64_t(by) * B, y1 = std::min<std::int64_t>(d[1] - 1, y0 + B);
        const std::int64_t z0 = bz * B, z1 = std::min<std::int64_t>(d[2] - 1, z0 + B);
        T lo = p[x0 + d[0] * (y0 + d[1] * z0)], hi = lo;
        for (std::int64_t z = z0; z <= z1; ++z)
          for (std::int64_t y = y0; y <= y1; ++y) {
            const T* row = p + d[0] * (y + d[1] * z);
            for (std::int64_t x = x0; x <= x1; ++x) {
              lo = row[x] < lo ? row[x] : lo;
              hi = row[x] > hi ? row[x] : hi;
            }
          }
        const std::size_t i = std::size_t(bx) + std::size_t(g->nx) * (std::size_t(by) + std::size_t(g->ny) * std::size_t(bz));
        g->lo[i] = float(lo);
        g->hi[i] = float(hi);
      }
  });
  return g;
}

DerivedCache<BrickGrid>& brick_cache() {
  static DerivedCache<BrickGrid> c;
  return c;
}

}  // namespace

std::shared_ptr<const BrickGrid> brick_grid_for(const Volume& v) {
  return brick_cache().get(v.id(), [&] {
    return visit_voxels(v, [&](const auto* p) { return build_brick_grid(v, p); });
  });
}

template <class R>
Lut<R> bake_lut(const TransferFunction& tf, double lo, double hi, int size) {
  if (!(hi > lo)) hi = lo + 1;
  size = std::max(2, size);
  Lut<R> lut;
  lut.size = size;
  lut.tables = 1;
  lut.lo = lo;
  lut.scale = double(size - 1) / (hi - lo);
  lut.entries.resize(std::size_t(size));
  for (int i = 0; i < size; ++i) {
    const double v = lo + (hi - lo) * double(i) / double(size - 1);
    const Vec3d c = tf.color_at(v);
    lut.entries[std::size_t(i)] = {R(c.x), R(c.y), R(c.z),
                                   R(extinction_from_alpha(tf.alpha_at(v), tf.unit_distance_mm))};
  }
  // The zero-extinction ends (Lut::zero_to, zero_from).
  int first = 0, last = size - 1;
  while (first < size && !(lut.entries[std::size_t(first)].sigma > R(0))) ++first;
  while (last >= 0 && !(lut.entries[std::size_t(last)].sigma > R(0))) --last;
  lut.zero_to = first - 1;
  lut.zero_from = last + 1;
  return lut;
}

template Lut<float> bake_lut<float>(const TransferFunction&, double, double, int);
template Lut<double> bake_lut<double>(const TransferFunction&, double, double, int);

namespace {

// Appends each table's integral table (the integral-function form of pre-integration),
// interleaved with the table itself: pair i is the table's entry i, then (K_i, S_i), where S_i
// is the integral of extinction over the table's index from entry 0 to entry i and K_i that of
// colour times extinction, both linear between entries as classify() reads them. Exact per bin
// (the product of two linear functions integrates to (2 a b + a b' + a' b + 2 a' b') / 6) and
// summed in double, so the only rounding is the final one to R. Interleaved, one lookup reads
// both from one or two cache lines.
template <class R>
void append_integrals(Lut<R>& lut) {
  const std::size_t n = std::size_t(lut.size), tables = std::size_t(lut.tables);
  lut.pre_offset = int(n * tables);
  lut.entries.resize(3 * n * tables);
  for (std::size_t t = 0; t < tables; ++t) {
    const LutEntry<R>* e = lut.entries.data() + t * n;
    LutEntry<R>* out = lut.entries.data() + lut.pre_offset + 2 * t * n;
    double S = 0, K[3] = {0, 0, 0};
    out[0] = e[0];
    out[1] = {R(0), R(0), R(0), R(0)};
    for (std::size_t i = 1; i < n; ++i) {
      const double s0 = double(e[i - 1].sigma), s1 = double(e[i].sigma);
      const double c0[3] = {double(e[i - 1].r), double(e[i - 1].g), double(e[i - 1].b)};
      const double c1[3] = {double(e[i].r), double(e[i].g), double(e[i].b)};
      S += 0.5 * (s0 + s1);
      for (int k = 0; k < 3; ++k) K[k] += (2 * c0[k] * s0 + c0[k] * s1 + c1[k] * s0 + 2 * c1[k] * s1) / 6;
      out[2 * i] = e[i];
      out[2 * i + 1] = {R(K[0]), R(K[1]), R(K[2]), R(S)};
    }
  }
}

// bake_tables into `out`, keeping its storage's capacity: a renderer rebakes into the same buffer.
template <class R>
void bake_tables_into(const std::vector<const TransferFunction*>& tables, double lo, double hi, int size, Lut<R>& out) {
  out.entries.clear();
  out.tables = 0;
  out.pre_offset = 0;
  out.zero_to = -1;
  out.zero_from = 0x7fffffff;
  for (const TransferFunction* tf : tables) {
    Lut<R> one = bake_lut<R>(*tf, lo, hi, size);
    out.lo = one.lo;
    out.scale = one.scale;
    out.size = one.size;
    // Zero in every table: the narrowest of the tables' zero ends.
    out.zero_to = out.tables == 0 ? one.zero_to : std::min(out.zero_to, one.zero_to);
    out.zero_from = out.tables == 0 ? one.zero_from : std::max(out.zero_from, one.zero_from);
    ++out.tables;
    out.entries.insert(out.entries.end(), one.entries.begin(), one.entries.end());
  }
}

}  // namespace

template <class R>
Lut<R> bake_tables(const std::vector<const TransferFunction*>& tables, double lo, double hi, int size) {
  Lut<R> out;
  bake_tables_into(tables, lo, hi, size, out);
  return out;
}

template Lut<float> bake_tables<float>(const std::vector<const TransferFunction*>&, double, double, int);
template Lut<double> bake_tables<double>(const std::vector<const TransferFunction*>&, double, double, int);

double minip_body_floor(const Volume& v) {
  if (v.units() == "HU") return kMinipBodyFloorHu;
  return v.min_value() + 0.1 * (v.max_value() - v.min_value());
}

bool has_thin_features(const TransferFunction& tf, double lo, double hi) {
  if (!(hi > lo)) return false;
  // Opacity over 1024 points of the range, compared 1 % of the range apart.
  constexpr int kPoints = 1024, kApart = 10;
  std::vector<double> a(kPoints);
  for (int i = 0; i < kPoints; ++i) a[std::size_t(i)] = tf.alpha_at(lo + (hi - lo) * i / (kPoints - 1));
  for (int i = 0; i + kApart < kPoints; ++i)
    if (std::abs(a[std::size_t(i + kApart)] - a[std::size_t(i)]) > kThinFeatureRise) return true;
  return false;
}

bool uses_preintegration(const Scene& s) {
  if (s.transfer_function.mode != RenderMode::Composite) return false;
  switch (s.quality.classification) {
    case Classification::Post: return false;
    case Classification::PreIntegrated: return true;
    case Classification::Auto: break;
  }
  for (const TransferFunction* tf : scene_tables(s))
    if (has_thin_features(*tf, s.volume->min_value(), s.volume->max_value())) return true;
  return false;
}

template <class R>
void bake_scene_tables(const Scene& s, Lut<R>& out) {
  bake_tables_into<R>(scene_tables(s), s.volume->min_value(), s.volume->max_value(), s.quality.lut_size, out);
  if (uses_preintegration(s) && out.tables > 0) append_integrals(out);
}

template <class R>
Lut<R> bake_scene_tables(const Scene& s) {
  Lut<R> out;
  bake_scene_tables(s, out);
  return out;
}

template void bake_scene_tables<float>(const Scene&, Lut<float>&);
template void bake_scene_tables<double>(const Scene&, Lut<double>&);
template Lut<float> bake_scene_tables<float>(const Scene&);
template Lut<double> bake_scene_tables<double>(const Scene&);

template <class R>
void set_tables(FrameParams<R>& fp, const Lut<R>& lut, const LutEntry<R>* entries) {
  fp.lut = entries;
  fp.lut_size = lut.size;
  fp.lut_lo = R(lut.lo);
  fp.lut_scale = R(lut.scale);
  fp.pre_offset = lut.pre_offset;
  // Half an entry inside the zero ends: the float index of a value at the bound stays within them.
  // Without a zero end, -big and big: no value.
  const bool below = lut.zero_to >= 0 && lut.zero_to < lut.size, above = lut.zero_from >= 0 && lut.zero_from < lut.size;
  fp.empty_below = below ? R(lut.lo + (double(lut.zero_to) - 0.5) / lut.scale) : -big<R>();
  fp.empty_above = above ? R(lut.lo + (double(lut.zero_from) + 0.5) / lut.scale) : big<R>();
}

template void set_tables<float>(FrameParams<float>&, const Lut<float>&, const LutEntry<float>*);
template void set_tables<double>(FrameParams<double>&, const Lut<double>&, const LutEntry<double>*);

Occupancy classify_bricks(const BrickGrid& g, const Lut<float>& lut) {
  const auto& dims = g.dims;
  const int tables = std::max(1, lut.tables);
  const int n = lut.size;
  // prefix[t][i] = number of entries < i of table t with non-zero extinction.
  std::vector<std::vector<int>> prefix(std::size_t(tables), std::vector<int>(std::size_t(n) + 1, 0));
  for (int t = 0; t < tables; ++t)
    for (int i = 0; i < n; ++i)
      prefix[std::size_t(t)][std::size_t(i) + 1] =
          prefix[std::size_t(t)][std::size_t(i)] + (lut.entries[std::size_t(t * n + i)].sigma > 0);
  Occupancy occ;
  occ.bricks.resize(g.lo.size());
  int lo[3] = {g.nx, g.ny, g.nz}, hi[3] = {-1, -1, -1};
  for (int bz = 0; bz < g.nz; ++bz)
    for (int by = 0; by < g.ny; ++by)
      for (int bx = 0; bx < g.nx; ++bx) {
        const std::size_t b = std::size_t(bx) + std::size_t(g.nx) * (std::size_t(by) + std::size_t(g.ny) * std::size_t(bz));
        // Entries a sample in [lo, hi] interpolates between, widened by one for rounding in the
        // hardware filter.
        const double ua = (g.lo[b] - lut.lo) * lut.scale, ub = (g.hi[b] - lut.lo) * lut.scale;
        const int ia = std::clamp(int(std::floor(ua)) - 1, 0, n - 1);
        const int ib = std::clamp(int(std::floor(ub)) + 2, 0, n - 1);
        std::uint8_t bits = 0;
        for (int t = 0; t < tables; ++t)
          if (prefix[std::size_t(t)][std::size_t(ib) + 1] - prefix[std::size_t(t)][std::size_t(ia)] > 0)
            bits = std::uint8_t(bits | (1u << t));
        occ.bricks[b] = bits;
        if (bits) {
          const int c[3] = {bx, by, bz};
          for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], c[a]), hi[a] = std::max(hi[a], c[a]);
        }
      }
  if (hi[0] >= 0) {
    const int count[3] = {g.nx, g.ny, g.nz};
    const int B = 1 << g.shift;
    for (int a = 0; a < 3; ++a) {
      // A brick covers clamped index coordinates [b B, (b + 1) B); the first and last reach the
      // volume's faces, where samples beyond the grid clamp into them.
      occ.lo[a] = lo[a] == 0 ? -0.5 : double(lo[a]) * B;
      occ.hi[a] = hi[a] == count[a] - 1 ? double(dims[std::size_t(a)]) - 0.5 : double(hi[a] + 1) * B;
    }
  }
  return occ;
}

template <class R>
void set_skipping(FrameParams<R>& fp, const BrickGrid* g, const Occupancy* occ, const std::uint8_t* bricks) {
  if (!g || !occ || !bricks) {
    fp.occupancy = nullptr;
    fp.occupied_lo = Vec3<R>(R(-0.5), R(-0.5), R(-0.5));
    fp.occupied_hi = fp.box_hi;
    return;
  }
  fp.occupancy = bricks;
  fp.brick_shift = g->shift;
  fp.bricks_x = g->nx;
  fp.bricks_y = g->ny;
  fp.bricks_z = g->nz;
  fp.occupied_lo = Vec3<R>(occ->lo);
  fp.occupied_hi = Vec3<R>(occ->hi);
}

template void set_skipping<float>(FrameParams<float>&, const BrickGrid*, const Occupancy*, const std::uint8_t*);
template void set_skipping<double>(FrameParams<double>&, const BrickGrid*, const Occupancy*, const std::uint8_t*);

template <class R>
bool FrameTables<R>::update(const Scene& s, std::uint64_t key, RenderCounters& ctr) {
  return built.refresh(key, [&] {
    bake_scene_tables<R>(s, lut);
    ++ctr.lut_builds;
    occupancy = {};
    if constexpr (sizeof(R) == 4) {
      grid = brick_grid_for(*s.volume);
      occupancy = classify_bricks(*grid, lut);
      ++ctr.occupancy_builds;
    }
  });
}

template <class R>
void FrameTables<R>::apply(FrameParams<R>& fp, const Scene& s, const LutEntry<R>* entries, const std::uint8_t* bricks) const {
  set_tables(fp, lut, entries);
  if (s.quality.empty_space_skipping && !occupancy.bricks.empty()) set_skipping(fp, grid.get(), &occupancy, bricks);
}

template struct FrameTables<float>;
template struct FrameTables<double>;

std::uint64_t table_key(const Scene& s) {
  std::uint64_t h = 1469598103934665603ull;
  for (const TransferFunction* tf : scene_tables(s)) h = (h ^ tf->digest()) * 1099511628211ull;
  h = (h ^ s.volume->id()) * 1099511628211ull;
  h = (h ^ std::uint64_t(s.quality.lut_size)) * 1099511628211ull;
  h = (h ^ std::uint64_t(s.quality.double_precision)) * 1099511628211ull;
  // With the transfer functions and the volume above, this decides uses_preintegration().
  h = (h ^ (std::uint64_t(s.quality.classification) * 2 + (s.transfer_function.mode == RenderMode::Composite))) *
      1099511628211ull;
  return h;
}

}  // namespace cutaway
