// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cstdlib>
#include <cstring>
#include <string>

#include "kernels/core/scene.hpp"
#include "kernels/core/volume.hpp"

namespace cutaway::test {

inline const char* kMricron = "/usr/share/mricron/templates/";
inline const char* kItk = "/usr/share/doc/insighttoolkit5-examples/examples/Data/";
inline const char* kNibabel = "/usr/lib/python3/dist-packages/nibabel/tests/data/";

inline bool file_exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

// python3-pydicom's DICOM test series.
inline constexpr const char* kPydicomData = "/usr/lib/python3/dist-packages/pydicom/data/test_files/dicomdirtests";

// Real data comes from Debian packages. The test command installs them and sets
// CUTAWAY_REQUIRE_DATA=1, so a missing file fails there; elsewhere the test skips, saying which
// package brings the file.
#define CUTAWAY_REQUIRE_FILE(path, package)                                                     \
  do {                                                                                          \
    if (!::cutaway::test::file_exists(path)) {                                                  \
      const char* req = std::getenv("CUTAWAY_REQUIRE_DATA");                                    \
      if (req && std::strcmp(req, "1") == 0) FAIL() << (path) << " missing: install " package; \
      GTEST_SKIP() << (path) << " missing: apt-get install " package;                           \
    }                                                                                           \
  } while (0)

// A volume with every voxel equal to `value`.
template <class T>
VolumePtr uniform_volume(std::array<std::int64_t, 3> dims, T value, Vec3d spacing = {1, 1, 1},
                         ScalarType type = ScalarType::U8) {
  VolumeGeometry g;
  g.dims = dims;
  g.spacing = spacing;
  auto data = Volume::allocate(g, type);
  T* p = reinterpret_cast<T*>(data.get());
  for (std::int64_t i = 0; i < g.voxel_count(); ++i) p[i] = value;
  return Volume::create(g, type, std::move(data), "uniform");
}

// A transfer function with constant opacity `alpha` and white colour everywhere.
inline TransferFunction constant_tf(double alpha, double unit = 1.0) {
  TransferFunction tf;
  tf.name = "constant";
  tf.opacity = {{-1e6, alpha}, {1e6, alpha}};
  tf.color = {{-1e6, {1, 1, 1}}, {1e6, {1, 1, 1}}};
  tf.unit_distance_mm = unit;
  return tf;
}

}  // namespace cutaway::test
