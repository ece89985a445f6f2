// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include <cmath>
#include <algorithm>
#include <cstdio>
#include <vector>

#include <filesystem>

#include "kernels/core/thread_pool.hpp"
#include "kernels/io/dicom.hpp"
#include "kernels/io/io_util.hpp"

namespace cutaway {

namespace {

struct Ellipsoid {
  double cx, cy, cz, rx, ry, rz;
  bool inside(double x, double y, double z) const {
    const double a = (x - cx) / rx, b = (y - cy) / ry, c = (z - cz) / rz;
    return a * a + b * b + c * c <= 1;
  }
};

// HU at normalised coordinates u (patient left +), v (posterior +), w (superior +), each in [-1, 1].
double phantom_hu(double u, double v, double w) {
  const double body = (u / 0.85) * (u / 0.85) + (v / 0.6) * (v / 0.6);
  if (body > 1 || std::fabs(w) > 0.92) return -1000;  // air
  double hu = 40;                                       // soft tissue
  const double inner = (u / 0.79) * (u / 0.79) + (v / 0.55) * (v / 0.55);
  if (inner > 1) hu = -100;  // subcutaneous fat
  // Ribs: thin elliptic hoops every 0.14 in w over the chest, open at the front.
  const double ring = std::sqrt(inner);
  if (w > -0.25 && w < 0.75 && ring > 0.9 && ring < 0.97 && v > -0.4 && std::fmod(w + 1.0, 0.14) < 0.035) hu = 900;
  if (Ellipsoid{-0.4, -0.02, 0.38, 0.27, 0.34, 0.42}.inside(u, v, w)) hu = -850;  // right lung
  if (Ellipsoid{0.42, -0.02, 0.38, 0.25, 0.34, 0.42}.inside(u, v, w)) hu = -850;  // left lung
  if (Ellipsoid{0.08, -0.2, 0.22, 0.22, 0.19, 0.2}.inside(u, v, w)) {
    hu = 45;  // myocardium
    if (Ellipsoid{0.08, -0.2, 0.22, 0.13, 0.11, 0.12}.inside(u, v, w)) hu = 320;  // contrast in the chambers
  }
  if (Ellipsoid{-0.32, 0.0, -0.3, 0.36, 0.4, 0.24}.inside(u, v, w)) hu = 60;   // liver
  if (Ellipsoid{0.38, 0.05, -0.25, 0.16, 0.2, 0.14}.inside(u, v, w)) hu = 50;   // spleen
  if (Ellipsoid{-0.3, 0.3, -0.5, 0.09, 0.07, 0.15}.inside(u, v, w)) hu = 160;   // kidneys (enhancing)
  if (Ellipsoid{0.3, 0.3, -0.5, 0.09, 0.07, 0.15}.inside(u, v, w)) hu = 160;
  const double ax = u - 0.06, ay = v - 0.2;  // descending aorta, contrast-filled
  if (w > -0.75 && w < 0.3 && ax * ax + ay * ay < 0.055 * 0.055) hu = 300;
  const double sx = u, sy = v - 0.4;  // spine: vertebral bodies with discs between them
  const double r2 = sx * sx + sy * sy;
  if (r2 < 0.1 * 0.1 && std::fabs(w) < 0.9) {
    const bool disc = std::fmod(w + 1.0, 0.16) < 0.03;
    hu = disc ? 80 : (r2 > 0.075 * 0.075 ? 750 : 250);  // cortical shell, trabecular core
  }
  return hu;
}

}  // namespace

VolumePtr make_phantom(int nx, int ny, int nz) {
  VolumeGeometry g;
  g.dims = {nx, ny, nz};
  const double fov = 400;
  for (int i = 0; i < 3; ++i) {
    g.spacing[i] = fov / double(g.dims[std::size_t(i)]);
    g.origin[i] = -0.5 * double(g.dims[std::size_t(i)] - 1) * g.spacing[i];
  }
  const std::int64_t n = g.voxel_count(), sx = 1, sy = nx, sz = std::int64_t(nx) * ny;
  std::vector<float> a(static_cast<std::size_t>(n)), b(static_cast<std::size_t>(n));
  ThreadPool::shared().parallel_for(nz, [&](std::int64_t k) {
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i) {
        const double u = 2 * (i + 0.5) / nx - 1, v = 2 * (j + 0.5) / ny - 1, w = 2 * (k + 0.5) / nz - 1;
        a[std::size_t(i + sy * j + sz * k)] = float(phantom_hu(u, v, w));
      }
  });
  // A scanner's point-spread function: a separable [1 2 1] / 4 blur gives every edge one voxel of
  // partial volume, as real CT has, instead of aliased binary steps.
  auto blur = [&](const std::vector<float>& in, std::vector<float>& out, std::int64_t stride, std::int64_t len,
                  auto coord) {
    ThreadPool::shared().parallel_for(nz, [&](std::int64_t k) {
      for (std::int64_t j = 0; j < ny; ++j)
        for (std::int64_t i = 0; i < nx; ++i) {
          const std::int64_t idx = i + sy * j + sz * k, c = coord(i, j, k);
          const float l = in[std::size_t(c > 0 ? idx - stride : idx)], r = in[std::size_t(c + 1 < len ? idx + stride : idx)];
          out[std::size_t(idx)] = 0.25f * l + 0.5f * in[std::size_t(idx)] + 0.25f * r;
        }
    });
  };
  blur(a, b, sx, nx, [](std::int64_t i, std::int64_t, std::int64_t) { return i; });
  blur(b, a, sy, ny, [](std::int64_t, std::int64_t j, std::int64_t) { return j; });
  blur(a, b, sz, nz, [](std::int64_t, std::int64_t, std::int64_t k) { return k; });
  auto data = Volume::allocate(g, ScalarType::I16);
  auto* p = reinterpret_cast<std::int16_t*>(data.get());
  ThreadPool::shared().parallel_for(nz, [&](std::int64_t k) {
    for (std::int64_t j = 0; j < ny; ++j)
      for (std::int64_t i = 0; i < nx; ++i) {
        const std::int64_t idx = i + sy * j + sz * k;
        double hu = b[std::size_t(idx)];
        // Deterministic noise of a few HU, as a scanner has (none in the air around the body).
        std::uint32_t h = std::uint32_t(i * 73856093u) ^ std::uint32_t(j * 19349663u) ^ std::uint32_t(k * 83492791u);
        h = (h ^ (h >> 13)) * 0x5bd1e995u;
        h ^= h >> 15;
        if (hu > -995) hu += (double(h & 0xffff) / 65535.0 - 0.5) * 12;
        p[idx] = std::int16_t(std::lround(std::clamp(hu, -1024.0, 3071.0)));
      }
  });
  return Volume::create(g, ScalarType::I16, std::move(data), "phantom-" + std::to_string(nx) + "x" + std::to_string(ny) + "x" + std::to_string(nz), "HU");
}

namespace {
VolumePtr read_by_extension(const std::string& path, const ReadOptions& opts) {
  const std::string l = io::lower(path);
  if (io::ends_with(l, ".nii") || io::ends_with(l, ".nii.gz") || io::ends_with(l, ".hdr") || io::ends_with(l, ".hdr.gz"))
    return read_nifti(path, opts);
  if (io::ends_with(l, ".nrrd") || io::ends_with(l, ".nhdr")) return read_nrrd(path, opts);
  if (io::ends_with(l, ".mha") || io::ends_with(l, ".mhd")) return read_metaimage(path, opts);
  if (io::ends_with(l, ".dat")) return read_dat(path, opts);
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec) || io::ends_with(l, ".dcm") || io::base_name(l) == "dicomdir")
    return read_dicom(path, opts);
  io::file_size(path);
  io::fail(VolumeError::Kind::Unsupported, path,
           "unknown volume format (known: .nii, .nii.gz, .hdr, .nrrd, .nhdr, .mha, .mhd, .dat, DICOM folders and .dcm)");
}
}  // namespace

VolumePtr read_volume(const std::string& path, const ReadOptions& opts) {
  try {
    return read_by_extension(path, opts);
  } catch (const VolumeError& e) {
    // A problem in a header's data file is reported against the header the caller named.
    if (e.path() == path) throw;
    throw VolumeError(e.kind(), path, e.what());
  }
}

}  // namespace cutaway

namespace cutaway {

VolumePtr open_volume(const std::string& spec, const ReadOptions& opts) {
  if (spec.rfind("phantom", 0) == 0) {
    int n[3] = {256, 256, 256};
    if (spec.size() > 7) {
      if (spec[7] != ':') throw InvalidArgument("volume '" + spec + "': write phantom:N or phantom:NXxNYxNZ");
      const std::string s = spec.substr(8);
      int used = 0;
      int got = std::sscanf(s.c_str(), "%d%n", &n[0], &used);
      if (got == 1 && std::size_t(used) == s.size()) {
        n[1] = n[2] = n[0];
      } else {
        used = 0;
        got = std::sscanf(s.c_str(), "%dx%dx%d%n", &n[0], &n[1], &n[2], &used);
        if (got != 3 || std::size_t(used) != s.size())  // nothing after the numbers ("phantom:12y" is refused)
          throw InvalidArgument("volume '" + spec + "': write phantom:N or phantom:NXxNYxNZ");
      }
    }
    for (int v : n)
      if (v < 1 || v > 2048) throw InvalidArgument("volume '" + spec + "': phantom sizes must be in [1, 2048]");
    const std::uint64_t bytes = std::uint64_t(n[0]) * std::uint64_t(n[1]) * std::uint64_t(n[2]) * 2;
    if (bytes > opts.max_bytes)
      throw VolumeError(VolumeError::Kind::TooLarge, spec, io::too_large_text(bytes, opts.max_bytes));
    // make_phantom holds two float fields (4 bytes a voxel each) beside the 16-bit result.
    if (opts.reserve) opts.reserve(5 * bytes);
    return make_phantom(n[0], n[1], n[2]);
  }
  if (const std::size_t q = spec.find("?series="); q != std::string::npos) {
    ReadOptions o = opts;
    o.dicom_series = spec.substr(q + 8);
    return read_volume(spec.substr(0, q), o);
  }
  return read_volume(spec, opts);
}

}  // namespace cutaway
