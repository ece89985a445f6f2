// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/render/frame_setup.hpp"

#include <algorithm>
#include <cmath>

#include "kernels/core/thread_pool.hpp"
#include "kernels/core/derived_cache.hpp"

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
  lut.lo = lo;
  lut.scale = double(size - 1) / (hi - lo);
  lut.entries.resize(std::size_t(size));
  for (int i = 0; i < size; ++i) {
    const double v = lo + (hi - lo) * double(i) / double(size - 1);
    const Vec3d c = tf.color_at(v);
    lut.entries[std::size_t(i)] = {R(c.x), R(c.y), R(c.z),
                                   R(extinction_from_alpha(tf.alpha_at(v), tf.unit_distance_mm))};
  }
  return lut;
}

template Lut<float> bake_lut<float>(const TransferFunction&, double, double, int);
template Lut<double> bake_lut<double>(const TransferFunction&, double, double, int);

Occupancy classify_bricks(const BrickGrid& g, const Lut<float>& lut) {
  const auto& dims = g.dims;
  const int n = int(lut.entries.size());
  // prefix[i] = number of entries < i with non-zero extinction.
  std::vector<int> prefix(std::size_t(n) + 1, 0);
  for (int i = 0; i < n; ++i) prefix[std::size_t(i) + 1] = prefix[std::size_t(i)] + (lut.entries[std::size_t(i)].sigma > 0);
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
        const bool o = prefix[std::size_t(ib) + 1] - prefix[std::size_t(ia)] > 0;
        occ.bricks[b] = o;
        if (o) {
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

std::uint64_t table_key(const Scene& s) {
  std::uint64_t h = s.transfer_function.digest();
  h = (h ^ s.volume->id()) * 1099511628211ull;
  h = (h ^ std::uint64_t(s.quality.lut_size)) * 1099511628211ull;
  h = (h ^ std::uint64_t(s.quality.double_precision)) * 1099511628211ull;
  return h;
}

Scene reference_scene(const Scene& s) {
  Scene r = s;
  r.quality = quality_preset("reference");
  r.quality.shading = s.quality.shading;
  return r;
}

void internal_size(const Scene& s, int& w, int& h) {
  w = std::max(1, int(std::lround(s.width * s.quality.resolution_scale)));
  h = std::max(1, int(std::lround(s.height * s.quality.resolution_scale)));
}

template <class R>
FrameParams<R> make_frame_params(const Scene& s, int w, int h) {
  FrameParams<R> fp{};
  fp.width = w;
  fp.height = h;
  const Camera& c = s.camera;
  const Vec3d f = normalize(c.focal_point - c.position);
  const Vec3d r = normalize(cross(f, c.view_up));
  const Vec3d u = cross(r, f);
  const double aspect = double(w) / double(h);
  fp.camera.eye = Vec3<R>(c.position);
  fp.camera.forward = Vec3<R>(f);
  fp.camera.right = Vec3<R>(r);
  fp.camera.up = Vec3<R>(u);
  const double ty = std::tan(0.5 * c.fov_y_deg * 3.14159265358979323846 / 180);
  fp.camera.tan_y = R(ty);
  fp.camera.tan_x = R(ty * aspect);
  fp.camera.half_h = R(c.parallel_scale);
  fp.camera.half_w = R(c.parallel_scale * aspect);
  fp.camera.near_clip = R(c.near_clip);
  fp.camera.orthographic = c.projection == Projection::Orthographic;

  const VolumeGeometry& g = s.volume->geometry();
  const Affine<double> p2i = g.patient_to_index();
  fp.patient_to_index = p2i.cast<R>();
  fp.gradient_to_patient = transpose(p2i.linear).template cast<R>();
  fp.box_hi = Vec3<R>(R(g.dims[0] - 0.5), R(g.dims[1] - 0.5), R(g.dims[2] - 0.5));
  fp.index_max = Vec3<R>(R(g.dims[0] - 1), R(g.dims[1] - 1), R(g.dims[2] - 1));
  const double min_spacing = std::min({g.spacing.x, g.spacing.y, g.spacing.z});
  fp.step_mm = R(s.quality.step_voxels * min_spacing);
  fp.unit_mm = R(s.transfer_function.unit_distance_mm);
  fp.jitter = s.quality.jitter;
  fp.seed = s.frame_index;
  fp.stop_transmittance = R(1.0 - s.quality.termination_opacity);
  fp.mode = int(s.transfer_function.mode);
  fp.shading = s.quality.shading;
  const Material& m = s.transfer_function.material;
  fp.ambient = R(m.ambient);
  fp.diffuse = R(m.diffuse);
  fp.specular = R(m.specular);
  fp.shininess = R(m.shininess);
  fp.background = Vec3<R>(s.background);
  set_skipping<R>(fp, nullptr, nullptr, nullptr);
  return fp;
}

template FrameParams<float> make_frame_params<float>(const Scene&, int, int);
template FrameParams<double> make_frame_params<double>(const Scene&, int, int);

}  // namespace cutaway
