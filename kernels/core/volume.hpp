// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "kernels/core/math.hpp"

namespace cutaway {

enum class ScalarType : std::uint8_t { U8, I16, U16, F32 };

std::size_t scalar_size(ScalarType t);
const char* to_string(ScalarType t);

// Where the samples sit in patient space (LPS: +x left, +y posterior, +z superior, in mm).
// Voxel i's sample is at origin + direction * (spacing ⊙ i); direction's columns are unit vectors.
struct VolumeGeometry {
  std::array<std::int64_t, 3> dims{1, 1, 1};
  Vec3d spacing{1, 1, 1};
  Vec3d origin{0, 0, 0};
  Mat3d direction = Mat3d::identity();

  std::int64_t voxel_count() const { return dims[0] * dims[1] * dims[2]; }
  // Index space (continuous voxel coordinates) to patient space.
  Affine<double> index_to_patient() const;
  Affine<double> patient_to_index() const;
  // The box of cells around the samples, [-0.5, N-0.5] per axis in index space; its centre in LPS.
  Vec3d center() const;
  // The eight corners of that box in patient space.
  std::array<Vec3d, 8> corners() const;
};

// Largest dimension and voxel count we accept anywhere (the 2048³ fits with room).
inline constexpr std::int64_t kMaxDim = 1 << 16;
inline constexpr std::int64_t kMaxVoxels = std::int64_t(1) << 36;
// Voxel spacings we accept, in mm (and at most 10^4 between a volume's smallest and largest).
inline constexpr double kMinSpacingMm = 1e-6, kMaxSpacingMm = 1e6;

// Throws InvalidArgument if the geometry is degenerate (dims out of range, spacing not positive
// and finite, direction singular).
void validate(const VolumeGeometry& g);

// An immutable scalar volume. One instance is shared (shared_ptr<const Volume>) by every scene,
// session and part that shows it; nothing copies its voxels.
class Volume {
 public:
  // Takes ownership of `data` (voxel_count * scalar_size bytes, x fastest). Computes the value
  // range; for F32 rejects NaN and infinities with InvalidArgument.
  static std::shared_ptr<const Volume> create(const VolumeGeometry& geometry, ScalarType type,
                                              std::unique_ptr<std::byte[]> data, std::string name,
                                              std::string units = "");
  // Allocates an uninitialised buffer of the right size for create().
  static std::unique_ptr<std::byte[]> allocate(const VolumeGeometry& geometry, ScalarType type);

  const VolumeGeometry& geometry() const { return geometry_; }
  const std::array<std::int64_t, 3>& dims() const { return geometry_.dims; }
  ScalarType type() const { return type_; }
  const std::byte* data() const { return data_.get(); }
  std::size_t bytes() const { return std::size_t(geometry_.voxel_count()) * scalar_size(type_); }
  double min_value() const { return min_; }
  double max_value() const { return max_; }
  const std::string& name() const { return name_; }
  const std::string& units() const { return units_; }
  // Unique for the process's lifetime; caches key on it.
  std::uint64_t id() const { return id_; }

  template <class T>
  const T* as() const {
    return reinterpret_cast<const T*>(data_.get());
  }
  // Value of voxel (i, j, k) as a double; no bounds check.
  double value(std::int64_t i, std::int64_t j, std::int64_t k) const;

 private:
  Volume() = default;
  VolumeGeometry geometry_;
  ScalarType type_ = ScalarType::U8;
  std::unique_ptr<std::byte[]> data_;
  double min_ = 0, max_ = 0;
  std::string name_, units_;
  std::uint64_t id_ = 0;
};

using VolumePtr = std::shared_ptr<const Volume>;

// Calls f(const T* voxels) with the volume's voxels typed.
template <class F>
decltype(auto) visit_voxels(const Volume& v, F&& f) {
  switch (v.type()) {
    case ScalarType::U8: return f(v.as<std::uint8_t>());
    case ScalarType::I16: return f(v.as<std::int16_t>());
    case ScalarType::U16: return f(v.as<std::uint16_t>());
    case ScalarType::F32: break;
  }
  return f(v.as<float>());
}

}  // namespace cutaway
