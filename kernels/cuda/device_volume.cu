// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/cuda/device_volume.cuh"

#include <atomic>

namespace cutaway::gpu {

namespace {

std::atomic<std::uint64_t> g_uploads{0};

DerivedCache<DeviceVolume>& device_volumes() {
  static DerivedCache<DeviceVolume> c;
  return c;
}

template <class T>
cudaChannelFormatDesc channel() {
  return cudaCreateChannelDesc<T>();
}

}  // namespace

DerivedCache<DeviceLabels>& device_labels() {
  static DerivedCache<DeviceLabels> c;
  return c;
}

std::uint64_t volume_uploads() { return g_uploads; }

std::shared_ptr<DeviceVolume> shared_device_volume(const Volume& v, bool* uploaded) {
  bool made = false;
  auto dv = device_volumes().get(v.id(), [&] {
    made = true;
    ++g_uploads;
    return upload(v);
  });
  if (uploaded) *uploaded = made;
  return dv;
}

std::shared_ptr<DeviceVolume> upload(const Volume& v) {
  auto dv = std::make_shared<DeviceVolume>();
  const auto& d = v.dims();
  const cudaExtent ext = make_cudaExtent(std::size_t(d[0]), std::size_t(d[1]), std::size_t(d[2]));
  cudaChannelFormatDesc desc{};
  switch (v.type()) {
    case ScalarType::U8: desc = channel<unsigned char>(); dv->scale = 255.f; break;
    case ScalarType::I16: desc = channel<short>(); dv->scale = 32767.f; break;
    case ScalarType::U16: desc = channel<unsigned short>(); dv->scale = 65535.f; break;
    case ScalarType::F32: desc = channel<float>(); dv->scale = 1.f; break;
  }
  dv->type = v.type();
  dv->index_max = Vec3f(float(d[0] - 1), float(d[1] - 1), float(d[2] - 1));
  cudaArray_t arr = nullptr;
  CUDA_CHECK(cudaMalloc3DArray(&arr, &desc, ext));
  dv->array.reset(arr);
  cudaMemcpy3DParms p{};
  p.srcPtr = make_cudaPitchedPtr(const_cast<std::byte*>(v.data()), std::size_t(d[0]) * scalar_size(v.type()),
                                 std::size_t(d[0]), std::size_t(d[1]));
  p.dstArray = arr;
  p.extent = ext;
  p.kind = cudaMemcpyHostToDevice;
  CUDA_CHECK(cudaMemcpy3D(&p));

  cudaResourceDesc res{};
  res.resType = cudaResourceTypeArray;
  res.res.array.array = arr;
  cudaTextureDesc td{};
  for (int i = 0; i < 3; ++i) td.addressMode[i] = cudaAddressModeClamp;
  td.normalizedCoords = 0;
  td.filterMode = cudaFilterModeLinear;
  td.readMode = v.type() == ScalarType::F32 ? cudaReadModeElementType : cudaReadModeNormalizedFloat;
  cudaTextureObject_t tex = 0;
  CUDA_CHECK(cudaCreateTextureObject(&tex, &res, &td, nullptr));
  dv->linear = UniqueTextureObject(tex);
  td.filterMode = cudaFilterModePoint;
  td.readMode = cudaReadModeElementType;
  CUDA_CHECK(cudaCreateTextureObject(&tex, &res, &td, nullptr));
  dv->point = UniqueTextureObject(tex);
  return dv;
}

}  // namespace cutaway::gpu
