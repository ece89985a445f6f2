// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/cuda/cuda_renderer.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <mutex>
#include <type_traits>
#include <vector>

#if CUTAWAY_HAVE_NVJPEG
#include <nvjpeg.h>
#endif

#include "kernels/cuda/cuda_check.hpp"
#include "kernels/core/derived_cache.hpp"
#include "kernels/render/frame_setup.hpp"
#include "kernels/render/raycast.hpp"

namespace cutaway {

namespace {

// The one device copy of a volume: a 3D array and two texture objects over it (hardware linear
// filtering, and point sampling for software trilinear).
struct DeviceVolume {
  UniqueCudaArray array;
  UniqueTextureObject linear, point;
  float scale = 1, offset = 0;  // normalised texture value to data value
  ScalarType type = ScalarType::U8;
  Vec3f index_max;
};

std::atomic<std::uint64_t> g_uploads{0};

// The one device copy of a label map (16-bit labels, the volume's grid).
struct DeviceLabels {
  UniqueDevicePtr<std::uint16_t> voxels;
};

DerivedCache<DeviceLabels>& device_labels() {
  static DerivedCache<DeviceLabels> c;
  return c;
}

DerivedCache<DeviceVolume>& device_volumes() {
  static DerivedCache<DeviceVolume> c;
  return c;
}

template <class T>
cudaChannelFormatDesc channel() {
  return cudaCreateChannelDesc<T>();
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

struct HwSampler {
  cudaTextureObject_t tex;
  float scale;
  __device__ float operator()(Vec3f p) const {
    return tex3D<float>(tex, p.x + 0.5f, p.y + 0.5f, p.z + 0.5f) * scale;
  }
};

// Software trilinear from point fetches, in R arithmetic (the reference uses double). The clamp
// address mode supplies the edge neighbours.
template <class T, class R>
struct SwSampler {
  cudaTextureObject_t tex;
  Vec3<R> index_max;
  __device__ R fetch(R x, R y, R z) const {
    return R(tex3D<T>(tex, float(x) + 0.5f, float(y) + 0.5f, float(z) + 0.5f));
  }
  __device__ R operator()(Vec3<R> p) const {
    const R x = clamp(p.x, R(0), index_max.x), y = clamp(p.y, R(0), index_max.y),
            z = clamp(p.z, R(0), index_max.z);
    const R i = floor(x), j = floor(y), k = floor(z);
    const R fx = x - i, fy = y - j, fz = z - k;
    const R c000 = fetch(i, j, k), c100 = fetch(i + 1, j, k), c010 = fetch(i, j + 1, k),
            c110 = fetch(i + 1, j + 1, k), c001 = fetch(i, j, k + 1), c101 = fetch(i + 1, j, k + 1),
            c011 = fetch(i, j + 1, k + 1), c111 = fetch(i + 1, j + 1, k + 1);
    const R c00 = c000 + (c100 - c000) * fx, c10 = c010 + (c110 - c010) * fx;
    const R c01 = c001 + (c101 - c001) * fx, c11 = c011 + (c111 - c011) * fx;
    const R c0 = c00 + (c10 - c00) * fy, c1 = c01 + (c11 - c01) * fy;
    return c0 + (c1 - c0) * fz;
  }
};

// 8 x 16 pixels per block: each warp is 8 x 4 pixels, squarer than 16 x 2, so its rays are more
// alike in length (8 % faster than 16 x 8 on an H200: docs/PERFORMANCE.md, kernel variants).
#ifndef CUTAWAY_BLOCK_X
#define CUTAWAY_BLOCK_X 8
#define CUTAWAY_BLOCK_Y 16
#endif
constexpr int kBlockX = CUTAWAY_BLOCK_X, kBlockY = CUTAWAY_BLOCK_Y;
// Blocks of 128 threads per SM the float kernels are built for: 6 allows 80 registers (24 warps
// per SM), which the batch of 8 fetches needs without spilling.
#ifndef CUTAWAY_MIN_BLOCKS
#define CUTAWAY_MIN_BLOCKS 6
#endif
constexpr int kMinBlocks = CUTAWAY_MIN_BLOCKS;

// The software samplers need more registers than the hardware path's cap leaves and would spill:
// 4 blocks (at most 128 registers) keeps them resident without spilling.
template <class S>
constexpr int kMinBlocksFor = 4;
template <>
constexpr int kMinBlocksFor<HwSampler> = kMinBlocks;

template <class R>
__device__ void store_pixel(const FrameParams<R>& fp, uchar4* out, float* fout, int x, int y, const RayResult<R>& r) {
  const Vec3<R> c = over_background(r, fp.background);
  const std::size_t i = std::size_t(y) * fp.width + x;
  out[i] = make_uchar4((unsigned char)(c.x * R(255) + R(0.5)), (unsigned char)(c.y * R(255) + R(0.5)),
                       (unsigned char)(c.z * R(255) + R(0.5)), 255);
  if (fout) {
    fout[i * 3] = float(c.x);
    fout[i * 3 + 1] = float(c.y);
    fout[i * 3 + 2] = float(c.z);
  }
}

__device__ void add_samples(unsigned long long* samples, unsigned long long n) {
  for (int o = 16; o > 0; o >>= 1) n += __shfl_down_sync(0xffffffffu, n, o);
  // The first lane of each warp (warps are formed from the linear thread index).
  if (((threadIdx.y * blockDim.x + threadIdx.x) & 31) == 0 && n) atomicAdd(samples, n);
}

// One thread per pixel. The transfer-function table is read through the read-only data cache
// (load_lut): copying it into shared memory per block cost more than it saved.
// Float kernels are compiled once per classification (kClass: kPostOnly or kPreOnly), so that
// pre-integration's registers do not make the post-classified loop spill; the double-precision
// (reference) ones pick at run time.
template <int kCap, bool kLabels, int kClass, class R, class S>
__global__ void __launch_bounds__(kBlockX * kBlockY, sizeof(R) == 4 ? kMinBlocksFor<S> : 1) raycast_kernel(FrameParams<R> fp, S sampler, uchar4* out,
                                                                    float* fout, unsigned long long* samples) {
  const int x = blockIdx.x * blockDim.x + threadIdx.x, y = blockIdx.y * blockDim.y + threadIdx.y;
  unsigned long long n = 0;
  if (x < fp.width && y < fp.height) {
    const RayResult<R> r = cast_ray<kCap, kLabels, kClass>(fp, sampler, x, y);
    n = r.samples;
    store_pixel(fp, out, fout, x, y, r);
  }
  add_samples(samples, n);
}

// Persistent threads for composite rays: each lane advances its ray a slice at a time and, once
// the ray is done, takes the next pixel from a global counter, so lanes whose rays end early
// (air, early termination) do not idle while their warp's longest ray finishes. Pixels are
// handed out in 8 x 4 tiles, a warp's worth, to keep neighbouring rays together.
constexpr int kSlice = 8;

template <class S>
__global__ void __launch_bounds__(128, kMinBlocksFor<S> > 4 ? kMinBlocksFor<S> - 2 : kMinBlocksFor<S>) raycast_persistent_kernel(FrameParams<float> fp, S sampler, uchar4* out,
                                                                 unsigned long long* samples, unsigned int* next_pixel,
                                                                 int tiles_x, unsigned int total) {
  const unsigned lane = threadIdx.x & 31;
  RayState<float> st;
  bool live = false, exhausted = false;
  int px = 0, py = 0;
  unsigned long long n = 0;
  for (;;) {
    const bool need = !live && !exhausted;
    const unsigned want = __ballot_sync(0xffffffffu, need);
    if (want) {
      const int leader = __ffs(want) - 1;
      unsigned first = 0;
      if (int(lane) == leader) first = atomicAdd(next_pixel, unsigned(__popc(want)));
      first = __shfl_sync(0xffffffffu, first, leader);
      if (need) {
        const unsigned idx = first + unsigned(__popc(want & ((1u << lane) - 1u)));
        if (idx >= total) {
          exhausted = true;
        } else {
          const unsigned tile = idx >> 5, w = idx & 31u;
          px = int(tile % unsigned(tiles_x)) * 8 + int(w & 7u);
          py = int(tile / unsigned(tiles_x)) * 4 + int(w >> 3);
          if (px < fp.width && py < fp.height) {
            if (init_ray(fp, px, py, st)) live = true;
            else store_pixel(fp, out, static_cast<float*>(nullptr), px, py, finish_ray(st));
          }
        }
      }
    }
    if (__all_sync(0xffffffffu, exhausted && !live)) break;
    if (live && advance_ray<false>(fp, sampler, st, kSlice)) {
      n += st.samples;
      store_pixel(fp, out, static_cast<float*>(nullptr), px, py, finish_ray(st));
      live = false;
    }
  }
  add_samples(samples, n);
}

enum class KernelKind { PerPixel, Persistent };

KernelKind kernel_kind() {
  static const KernelKind k = [] {
    const char* e = std::getenv("CUTAWAY_KERNEL");
    return e && std::string(e) == "persistent" ? KernelKind::Persistent : KernelKind::PerPixel;
  }();
  return k;
}

template <class R, class S>
void launch(const FrameParams<R>& fp, const S& s, uchar4* out, float* fout, unsigned long long* samples,
            unsigned int* counter, cudaStream_t stream) {
  if constexpr (sizeof(R) == 4) {
    if (kernel_kind() == KernelKind::Persistent && fp.mode == kModeComposite && !fout && fp.group_count == 1 &&
        fp.label_count == 0) {
      // Enough blocks to fill every SM once; they stay resident until the image is done.
      static const int blocks = [] {
        int dev = 0, sms = 0, per_sm = 0;
        CUDA_CHECK(cudaGetDevice(&dev));
        CUDA_CHECK(cudaDeviceGetAttribute(&sms, cudaDevAttrMultiProcessorCount, dev));
        CUDA_CHECK(cudaOccupancyMaxActiveBlocksPerMultiprocessor(&per_sm, raycast_persistent_kernel<S>, 128, 0));
        return sms * std::max(1, per_sm);
      }();
      const int tiles_x = (fp.width + 7) / 8, tiles_y = (fp.height + 3) / 4;
      CUDA_CHECK(cudaMemsetAsync(counter, 0, sizeof(unsigned int), stream));
      raycast_persistent_kernel<S><<<blocks, 128, 0, stream>>>(fp, s, out, samples, counter, tiles_x,
                                                               unsigned(tiles_x) * unsigned(tiles_y) * 32u);
      CUDA_CHECK_LAUNCH();
      return;
    }
  }
  const dim3 grid((fp.width + kBlockX - 1) / kBlockX, (fp.height + kBlockY - 1) / kBlockY);
  auto run = [&](auto cap, auto cls) {
    constexpr int kCap = decltype(cap)::value, kClass = decltype(cls)::value;
    if (fp.label_count > 0)
      raycast_kernel<kCap, true, kClass, R, S><<<grid, dim3(kBlockX, kBlockY), 0, stream>>>(fp, s, out, fout, samples);
    else
      raycast_kernel<kCap, false, kClass, R, S><<<grid, dim3(kBlockX, kBlockY), 0, stream>>>(fp, s, out, fout, samples);
  };
  with_group_capacity(fp.group_count, [&](auto cap) {
    if constexpr (sizeof(R) == 4) {
      if (fp.pre_offset) run(cap, std::integral_constant<int, kPreOnly>{});
      else run(cap, std::integral_constant<int, kPostOnly>{});
    } else {
      run(cap, std::integral_constant<int, kEitherClass>{});
    }
  });
  CUDA_CHECK_LAUNCH();
}

template <class R>
void launch_sw(const FrameParams<R>& fp, const DeviceVolume& dv, uchar4* out, float* fout,
               unsigned long long* samples, unsigned int* counter, cudaStream_t stream) {
  const Vec3<R> m(dv.index_max);
  switch (dv.type) {
    case ScalarType::U8: launch(fp, SwSampler<unsigned char, R>{dv.point.get(), m}, out, fout, samples, counter, stream); break;
    case ScalarType::I16: launch(fp, SwSampler<short, R>{dv.point.get(), m}, out, fout, samples, counter, stream); break;
    case ScalarType::U16: launch(fp, SwSampler<unsigned short, R>{dv.point.get(), m}, out, fout, samples, counter, stream); break;
    case ScalarType::F32: launch(fp, SwSampler<float, R>{dv.point.get(), m}, out, fout, samples, counter, stream); break;
  }
}

// RGBA at the internal resolution to interleaved RGB at the frame's size, bilinear (the same
// filter as resize_bilinear on the host), for the device JPEG encoder.
__global__ void to_rgb_kernel(const uchar4* src, int sw, int sh, unsigned char* dst, int dw, int dh) {
  const int x = blockIdx.x * blockDim.x + threadIdx.x, y = blockIdx.y * blockDim.y + threadIdx.y;
  if (x >= dw || y >= dh) return;
  float4 v;
  if (sw == dw && sh == dh) {
    const uchar4 p = src[std::size_t(y) * sw + x];
    v = make_float4(p.x, p.y, p.z, 0);
  } else {
    int x0, x1, y0, y1;
    float wx, wy;
    bilinear_taps(x, sw, dw, x0, x1, wx);
    bilinear_taps(y, sh, dh, y0, y1, wy);
    const uchar4 a = src[std::size_t(y0) * sw + x0], b = src[std::size_t(y0) * sw + x1],
                 c = src[std::size_t(y1) * sw + x0], d = src[std::size_t(y1) * sw + x1];
    auto mix = [&](float pa, float pb, float pc, float pd) {
      return (pa * (1 - wx) + pb * wx) * (1 - wy) + (pc * (1 - wx) + pd * wx) * wy;
    };
    v = make_float4(mix(a.x, b.x, c.x, d.x), mix(a.y, b.y, c.y, d.y), mix(a.z, b.z, c.z, d.z), 0);
  }
  unsigned char* o = dst + (std::size_t(y) * dw + x) * 3;
  o[0] = (unsigned char)__float2int_rn(v.x);
  o[1] = (unsigned char)__float2int_rn(v.y);
  o[2] = (unsigned char)__float2int_rn(v.z);
}

#if CUTAWAY_HAVE_NVJPEG
#define NVJPEG_CHECK(expr)                                                                          \
  do {                                                                                              \
    const nvjpegStatus_t cutaway_st_ = (expr);                                                      \
    if (cutaway_st_ != NVJPEG_STATUS_SUCCESS)                                                       \
      throw ::cutaway::Error(std::string(#expr) + " failed: nvJPEG status " + std::to_string(int(cutaway_st_))); \
  } while (0)

// nvJPEG's library handle, one per process and shared by every encoder (the library allows
// that; encoder states are per thread). Its memory comes stream-ordered where the library takes
// such allocators: device memory from CUDA's pool (cudaMallocAsync / cudaFreeAsync on the
// encoder's stream), since the default allocator's cudaFree waits for the whole device, and one
// session's encode would stall every other's frame. Else the default allocators.
class JpegLibrary {
 public:
  // The process's library, made on first use; null where nvJPEG cannot start.
  static std::shared_ptr<JpegLibrary> get() {
    std::lock_guard<std::mutex> lock(mutex());
    if (auto p = current().lock()) return p;
    auto p = std::shared_ptr<JpegLibrary>(new JpegLibrary());
    if (!p->handle_) return nullptr;
    current() = p;
    return p;
  }
  ~JpegLibrary() {
    if (handle_) nvjpegDestroy(handle_);
  }
  JpegLibrary(const JpegLibrary&) = delete;
  JpegLibrary& operator=(const JpegLibrary&) = delete;
  nvjpegHandle_t handle() const { return handle_; }
  // How the last library was made (or why it was not).
  static std::string how() {
    std::lock_guard<std::mutex> lock(mutex());
    return how_text();
  }

 private:
  JpegLibrary() {
    nvjpegDevAllocatorV2_t dev{};
    dev.dev_malloc = [](void*, void** ptr, std::size_t size, cudaStream_t s) {
      return cudaMallocAsync(ptr, size, s) == cudaSuccess ? 0 : 1;
    };
    dev.dev_free = [](void*, void* ptr, std::size_t, cudaStream_t s) { return cudaFreeAsync(ptr, s) == cudaSuccess ? 0 : 1; };
    nvjpegPinnedAllocatorV2_t pinned{};
    pinned.pinned_malloc = [](void*, void** ptr, std::size_t size, cudaStream_t) {
      return cudaHostAlloc(ptr, size, cudaHostAllocDefault) == cudaSuccess ? 0 : 1;
    };
    pinned.pinned_free = [](void*, void* ptr, std::size_t, cudaStream_t) { return cudaFreeHost(ptr) == cudaSuccess ? 0 : 1; };
    nvjpegHandle_t h = nullptr;
    const nvjpegStatus_t v2 = nvjpegCreateExV2(NVJPEG_BACKEND_DEFAULT, &dev, &pinned, 0, &h);
    if (v2 == NVJPEG_STATUS_SUCCESS) {
      handle_ = h;
      how_text() = "nvJPEG, stream-ordered device memory";
      return;
    }
    const nvjpegStatus_t simple = nvjpegCreateSimple(&h);
    if (simple == NVJPEG_STATUS_SUCCESS) {
      handle_ = h;
      how_text() = "nvJPEG, default allocators (stream-ordered ones refused: status ";
      how_text() += std::to_string(int(v2));
    } else {
      how_text() = "none: nvJPEG did not start (status ";
      how_text() += std::to_string(int(simple));
    }
    how_text() += ")";
  }
  static std::mutex& mutex() {
    static std::mutex m;
    return m;
  }
  static std::weak_ptr<JpegLibrary>& current() {
    static std::weak_ptr<JpegLibrary> c;
    return c;
  }
  static std::string& how_text() {
    static std::string t = "not started";
    return t;
  }
  nvjpegHandle_t handle_ = nullptr;
};

// Baseline JPEG on the device (nvJPEG), one encoder state per renderer (its stream) over the
// shared library. Creation fails softly: where nvJPEG cannot start, ok() is false and frames are
// encoded on the CPU.
class DeviceJpeg {
 public:
  explicit DeviceJpeg(cudaStream_t s) : library_(JpegLibrary::get()) {
    if (!library_) return;
    nvjpegHandle_t h = library_->handle();
    nvjpegEncoderState_t st = nullptr;
    if (nvjpegEncoderStateCreate(h, &st, s) != NVJPEG_STATUS_SUCCESS) return;
    state_.reset(st);
    nvjpegEncoderParams_t p = nullptr;
    if (nvjpegEncoderParamsCreate(h, &p, s) != NVJPEG_STATUS_SUCCESS) return;
    params_.reset(p);
    // 4:2:0, as libjpeg-turbo's defaults, so the two encoders give comparable frames.
    if (nvjpegEncoderParamsSetSamplingFactors(p, NVJPEG_CSS_420, s) != NVJPEG_STATUS_SUCCESS) return;
    ok_ = true;
  }
  bool ok() const { return ok_; }
  // Queues the encode of interleaved RGB (device memory) on the stream.
  void encode(const unsigned char* rgb, int w, int h, int quality, cudaStream_t s) {
    if (quality != quality_) {
      NVJPEG_CHECK(nvjpegEncoderParamsSetQuality(params_.get(), quality, s));
      quality_ = quality;
    }
    nvjpegImage_t img{};
    img.channel[0] = const_cast<unsigned char*>(rgb);
    img.pitch[0] = std::size_t(w) * 3;
    NVJPEG_CHECK(nvjpegEncodeImage(library_->handle(), state_.get(), params_.get(), &img, NVJPEG_INPUT_RGBI, w, h, s));
  }
  // Waits for the encode and copies the bitstream out.
  void retrieve(std::vector<std::uint8_t>* out, cudaStream_t s) {
    std::size_t n = 0;
    NVJPEG_CHECK(nvjpegEncodeRetrieveBitstream(library_->handle(), state_.get(), nullptr, &n, s));
    out->resize(n);
    NVJPEG_CHECK(nvjpegEncodeRetrieveBitstream(library_->handle(), state_.get(), out->data(), &n, s));
    CUDA_CHECK(cudaStreamSynchronize(s));
    out->resize(n);
  }

 private:
  struct StateDestroy {
    void operator()(std::remove_pointer_t<nvjpegEncoderState_t>* p) const { nvjpegEncoderStateDestroy(p); }
  };
  struct ParamsDestroy {
    void operator()(std::remove_pointer_t<nvjpegEncoderParams_t>* p) const { nvjpegEncoderParamsDestroy(p); }
  };
  // Declared first so that the library outlives the state and parameters made from it.
  std::shared_ptr<JpegLibrary> library_;
  std::unique_ptr<std::remove_pointer_t<nvjpegEncoderState_t>, StateDestroy> state_;
  std::unique_ptr<std::remove_pointer_t<nvjpegEncoderParams_t>, ParamsDestroy> params_;
  int quality_ = -1;
  bool ok_ = false;
};
#else
class DeviceJpeg {
 public:
  explicit DeviceJpeg(cudaStream_t) {}
  bool ok() const { return false; }
  void encode(const unsigned char*, int, int, int, cudaStream_t) {}
  void retrieve(std::vector<std::uint8_t>*, cudaStream_t) {}
};
#endif

template <class T>
struct DeviceBuffer {
  UniqueDevicePtr<T> ptr;
  std::size_t capacity = 0;
  T* ensure(std::size_t n) {
    if (n > capacity) {
      ptr.reset();
      ptr = device_alloc<T>(n);
      capacity = n;
    }
    return ptr.get();
  }
};

class CudaRenderer final : public Renderer {
 public:
  explicit CudaRenderer(bool reference)
      : reference_(reference), stream_(make_stream()), start_(make_event()), stop_(make_event()), encoded_(make_event()) {
    samples_.ensure(1);
    counter_.ensure(1);
  }
  ~CudaRenderer() override {
    if (stream_) cudaStreamSynchronize(stream_.get());
  }

  std::string name() const override { return reference_ ? "cuda-reference" : "cuda"; }
  RenderCounters counters() const override { return counters_; }

  Image render(const Scene& s, FrameStats* stats) override {
    if (control_ && control_->cancelled) throw FrameCancelled();  // a kernel, once launched, runs to its end
    Image img;
    render_impl(s, stats, &img, nullptr, nullptr);
    return img;
  }

  void prepare(const Volume* v) override {
    make_encoder();
    if (v) bind_volume(*v);
  }

  bool render_jpeg(const Scene& s, int quality, std::vector<std::uint8_t>* jpeg, FrameStats* stats) override {
    if (quality < 1 || quality > 100) throw InvalidArgument("jpeg quality must be in [1, 100]");
    make_encoder();
    if (!jpeg_) return false;
    if (control_ && control_->cancelled) throw FrameCancelled();
    render_impl(s, stats, nullptr, nullptr, jpeg, quality);
    return true;
  }

  ImageF render_float(const Scene& s) {
    ImageF f;
    render_impl(s, nullptr, nullptr, &f, nullptr);
    return f;
  }

 private:
  void make_encoder() {
    if (jpeg_tried_) return;
    jpeg_tried_ = true;
    auto j = std::make_unique<DeviceJpeg>(stream_.get());
    if (j->ok()) jpeg_ = std::move(j);
  }

  void bind_volume(const Volume& v) {
    if (volume_ && volume_id_ == v.id()) return;
    const std::uint64_t before = device_volumes().builds();
    volume_ = device_volumes().get(v.id(), [&] {
      ++g_uploads;
      return upload(v);
    });
    if (device_volumes().builds() != before) ++counters_.volume_uploads;
    volume_id_ = v.id();
  }

  template <class R>
  void prepare_tf(const Scene& s, std::uint64_t key) {
    if (tf_valid_ && tf_key_ == key) return;
    Lut<R>& lut = host_lut<R>();
    bake_scene_tables<R>(s, lut);
    ++counters_.lut_builds;
    const std::size_t lut_bytes = lut.entries.size() * sizeof(LutEntry<R>);
    CUDA_CHECK(cudaMemcpyAsync(lut_.ensure(lut_bytes), lut.entries.data(), lut_bytes, cudaMemcpyHostToDevice, stream_.get()));
    occupancy_valid_ = false;
    if constexpr (sizeof(R) == 4) {
      grid_ = brick_grid_for(*s.volume);
      occupancy_host_ = classify_bricks(*grid_, lut);
      const std::vector<std::uint8_t>& occ = occupancy_host_.bricks;
      ++counters_.occupancy_builds;
      CUDA_CHECK(cudaMemcpyAsync(occupancy_.ensure(occ.size()), occ.data(), occ.size(), cudaMemcpyHostToDevice, stream_.get()));
      // The host table is rebaked in place at the next change: wait for the copies.
      CUDA_CHECK(cudaStreamSynchronize(stream_.get()));
      occupancy_valid_ = true;
    } else {
      CUDA_CHECK(cudaStreamSynchronize(stream_.get()));
    }
    tf_key_ = key;
    tf_valid_ = true;
  }

  // The scene's parts on the device: one buffer holding every array, uploaded when it changes;
  // the label map's device copy is shared by every renderer (one per label volume).
  template <class R>
  void prepare_parts(const Scene& s, FrameParams<R>& fp) {
    const CompiledParts<R> c = compile_parts<R>(s);
    if (c.labels_id && (!labels_ || labels_id_ != c.labels_id)) {
      labels_ = device_labels().get(c.labels_id, [&] {
        auto d = std::make_shared<DeviceLabels>();
        d->voxels = device_alloc<std::uint16_t>(c.label_voxels->size());
        CUDA_CHECK(cudaMemcpy(d->voxels.get(), c.label_voxels->data(), c.label_voxels->size() * 2, cudaMemcpyHostToDevice));
        return d;
      });
      labels_id_ = c.labels_id;
    }
    auto align = [](std::size_t n) { return (n + 15) & ~std::size_t(15); };
    const std::size_t og = 0, op = og + align(c.groups.size() * sizeof(RenderGroup<R>)),
                      orp = op + align(c.planes.size() * sizeof(RenderPlane<R>)),
                      ols = orp + align(c.parts.size() * sizeof(RenderPart<R>)),
                      osp = ols + align(c.label_slot.size() * 2), total = osp + align(c.label_part.size() * sizeof(int));
    unsigned char* d = parts_.ensure(std::max<std::size_t>(total, 16));
    if (!parts_valid_ || parts_key_ != c.key) {
      std::vector<unsigned char> host(total, 0);
      auto put = [&](std::size_t off, const auto& v) {
        if (!v.empty()) std::memcpy(host.data() + off, v.data(), v.size() * sizeof(v[0]));
      };
      put(og, c.groups);
      put(op, c.planes);
      put(orp, c.parts);
      put(ols, c.label_slot);
      put(osp, c.label_part);
      CUDA_CHECK(cudaMemcpy(d, host.data(), total, cudaMemcpyHostToDevice));
      ++counters_.parts_uploads;
      parts_key_ = c.key;
      parts_valid_ = true;
    }
    set_parts(fp, c, reinterpret_cast<const RenderGroup<R>*>(d + og), reinterpret_cast<const RenderPlane<R>*>(d + op),
              reinterpret_cast<const RenderPart<R>*>(d + orp), c.labels_id ? labels_->voxels.get() : nullptr,
              reinterpret_cast<const std::uint16_t*>(d + ols), reinterpret_cast<const int*>(d + osp));
  }

  template <class R>
  FrameParams<R> params(const Scene& s, int w, int h) {
    FrameParams<R> fp = make_frame_params<R>(s, w, h);
    prepare_parts(s, fp);
    set_tables(fp, host_lut<R>(), reinterpret_cast<const LutEntry<R>*>(lut_.ptr.get()));
    if (occupancy_valid_ && s.quality.empty_space_skipping)
      set_skipping(fp, grid_.get(), &occupancy_host_, occupancy_.ptr.get());
    return fp;
  }

  // Renders into the device image, then either reads it back (img, fimg) or encodes it on the
  // device and reads back the JPEG only (jpeg).
  void render_impl(const Scene& in, FrameStats* stats, Image* img, ImageF* fimg, std::vector<std::uint8_t>* jpeg,
                   int jpeg_quality = 0) {
    // Only the reference renderer changes the scene; the others render it as given, uncopied.
    Scene ref;
    if (reference_) ref = reference_scene(in);
    const Scene& s = reference_ ? ref : in;
    validate(s);
    bind_volume(*s.volume);
    int w, h;
    internal_size(s, w, h);
    const std::size_t npix = std::size_t(w) * h;
    uchar4* d_img = image_.ensure(npix);
    float* d_f = fimg ? fimage_.ensure(npix * 3) : nullptr;
    const bool dbl = s.quality.double_precision;
    const std::uint64_t key = table_key(s);
    CUDA_CHECK(cudaMemsetAsync(samples_.ptr.get(), 0, sizeof(unsigned long long), stream_.get()));
    double setup_ms = 0;
    int groups = 0;
    if (dbl) {
      prepare_tf<double>(s, key);
      const auto c0 = std::chrono::steady_clock::now();
      const FrameParams<double> fp = params<double>(s, w, h);
      setup_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0).count();
      groups = fp.group_count;
      CUDA_CHECK(cudaEventRecord(start_.get(), stream_.get()));
      launch_sw(fp, *volume_, d_img, d_f, samples_.ptr.get(), counter_.ptr.get(), stream_.get());
    } else {
      prepare_tf<float>(s, key);
      const auto c0 = std::chrono::steady_clock::now();
      const FrameParams<float> fp = params<float>(s, w, h);
      setup_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0).count();
      groups = fp.group_count;
      CUDA_CHECK(cudaEventRecord(start_.get(), stream_.get()));
      if (s.quality.interpolation == Interpolation::Hardware)
        launch(fp, HwSampler{volume_->linear.get(), volume_->scale}, d_img, d_f, samples_.ptr.get(), counter_.ptr.get(),
               stream_.get());
      else
        launch_sw(fp, *volume_, d_img, d_f, samples_.ptr.get(), counter_.ptr.get(), stream_.get());
    }
    CUDA_CHECK(cudaEventRecord(stop_.get(), stream_.get()));
    unsigned long long samples = 0;
    if (jpeg) {
      const std::size_t out_pix = std::size_t(s.width) * s.height;
      unsigned char* d_rgb = rgb_.ensure(out_pix * 3);
      const dim3 block(32, 8), grid((s.width + 31) / 32, (s.height + 7) / 8);
      to_rgb_kernel<<<grid, block, 0, stream_.get()>>>(d_img, w, h, d_rgb, s.width, s.height);
      CUDA_CHECK_LAUNCH();
      jpeg_->encode(d_rgb, s.width, s.height, jpeg_quality, stream_.get());
      CUDA_CHECK(cudaEventRecord(encoded_.get(), stream_.get()));
      CUDA_CHECK(cudaMemcpyAsync(&samples, samples_.ptr.get(), sizeof samples, cudaMemcpyDeviceToHost, stream_.get()));
      jpeg_->retrieve(jpeg, stream_.get());  // synchronises the stream
      finish_stats(stats, samples, setup_ms, groups, w, h);
      if (stats) {
        float ems = 0;
        CUDA_CHECK(cudaEventElapsedTime(&ems, stop_.get(), encoded_.get()));
        stats->encode_ms = ems;
      }
      return;
    }
    if (host_capacity_ < npix) {
      host_.reset();
      host_ = pinned_alloc<uchar4>(npix);
      host_capacity_ = npix;
    }
    CUDA_CHECK(cudaMemcpyAsync(host_.get(), d_img, npix * sizeof(uchar4), cudaMemcpyDeviceToHost, stream_.get()));
    CUDA_CHECK(cudaMemcpyAsync(&samples, samples_.ptr.get(), sizeof samples, cudaMemcpyDeviceToHost, stream_.get()));
    if (fimg) {
      fimg->width = w;
      fimg->height = h;
      fimg->rgb.resize(npix * 3);
      CUDA_CHECK(cudaMemcpyAsync(fimg->rgb.data(), d_f, npix * 3 * sizeof(float), cudaMemcpyDeviceToHost, stream_.get()));
    }
    CUDA_CHECK(cudaStreamSynchronize(stream_.get()));
    finish_stats(stats, samples, setup_ms, groups, w, h);
    if (img) {
      Image small(w, h);
      std::memcpy(small.rgba.data(), host_.get(), npix * 4);
      *img = resize_bilinear(std::move(small), s.width, s.height);
    }
  }

  // After the stream has synchronised.
  void finish_stats(FrameStats* stats, unsigned long long samples, double setup_ms, int groups, int w, int h) {
    float ms = 0;
    CUDA_CHECK(cudaEventElapsedTime(&ms, start_.get(), stop_.get()));
    ++counters_.frames;
    if (!stats) return;
    stats->render_ms = ms;
    stats->setup_ms = setup_ms;
    stats->groups = groups;
    stats->samples = samples;
    stats->internal_width = w;
    stats->internal_height = h;
    stats->encode_ms = 0;
  }

  bool reference_;
  UniqueStream stream_;
  UniqueEvent start_, stop_, encoded_;
  std::unique_ptr<DeviceJpeg> jpeg_;
  bool jpeg_tried_ = false;
  DeviceBuffer<unsigned char> rgb_;
  std::shared_ptr<DeviceVolume> volume_;
  std::uint64_t volume_id_ = 0;
  std::shared_ptr<const BrickGrid> grid_;
  Occupancy occupancy_host_;
  DeviceBuffer<unsigned char> lut_, occupancy_, parts_;
  std::uint64_t parts_key_ = 0;
  bool parts_valid_ = false;
  std::shared_ptr<DeviceLabels> labels_;
  std::uint64_t labels_id_ = 0;
  DeviceBuffer<uchar4> image_;
  DeviceBuffer<float> fimage_;
  DeviceBuffer<unsigned long long> samples_;
  DeviceBuffer<unsigned int> counter_;  // the persistent kernel's next pixel
  UniqueHostPtr<uchar4> host_;
  std::size_t host_capacity_ = 0;
  // The tables as last baked (their shape for the frame parameters; rebaked into the same storage).
  Lut<float> host_lut_f_;
  Lut<double> host_lut_d_;
  template <class R>
  Lut<R>& host_lut() {
    if constexpr (sizeof(R) == 4) return host_lut_f_;
    else return host_lut_d_;
  }
  std::uint64_t tf_key_ = 0;
  bool tf_valid_ = false, occupancy_valid_ = false;
  RenderCounters counters_;
};

__global__ void texture_rate_kernel(cudaTextureObject_t tex, int nx, int ny, int nz, int steps, float* sink) {
  const int x = blockIdx.x * blockDim.x + threadIdx.x, y = blockIdx.y * blockDim.y + threadIdx.y;
  // Rays along z, slightly tilted, as a ray caster's neighbouring rays are.
  float px = (x + 0.5f) * nx / 1024.f, py = (y + 0.5f) * ny / 1024.f, pz = 0.25f;
  const float dx = 0.05f, dy = 0.03f, dz = float(nz) / float(steps);
  float sum = 0;
  for (int i = 0; i < steps; ++i) {
    sum += tex3D<float>(tex, px, py, pz);
    px += dx;
    py += dy;
    pz += dz;
  }
  if (sum == -1.f) sink[0] = sum;
}

}  // namespace

bool cuda_device_present(std::string* why) {
  int n = 0;
  const cudaError_t e = cudaGetDeviceCount(&n);
  if (e != cudaSuccess || n == 0) {
    if (why) *why = e != cudaSuccess ? std::string("no CUDA device: ") + cudaGetErrorString(e) : "no CUDA device";
    cudaGetLastError();
    return false;
  }
  cudaDeviceProp p{};
  if (cudaGetDeviceProperties(&p, 0) != cudaSuccess || p.major < 7) {
    if (why) *why = "CUDA device 0 is older than compute capability 7.0";
    return false;
  }
  return true;
}

std::unique_ptr<Renderer> make_cuda_renderer(bool reference) { return std::make_unique<CudaRenderer>(reference); }

ImageF cuda_render_reference(const Scene& scene) {
  CudaRenderer r(true);
  return r.render_float(scene);
}

std::uint64_t cuda_volume_uploads() { return g_uploads; }

std::string cuda_jpeg_encoder() {
#if CUTAWAY_HAVE_NVJPEG
  return JpegLibrary::how();
#else
  return "none: built without nvJPEG";
#endif
}

bool cuda_memory_info(std::uint64_t* used, std::uint64_t* total) {
  std::size_t free_b = 0, total_b = 0;
  if (cudaMemGetInfo(&free_b, &total_b) != cudaSuccess) {
    cudaGetLastError();
    return false;
  }
  if (used) *used = total_b - free_b;
  if (total) *total = total_b;
  return true;
}

TextureRate measure_texture_rate(int nx, int ny, int nz) {
  VolumeGeometry g;
  g.dims = {nx, ny, nz};
  auto data = Volume::allocate(g, ScalarType::U8);
  for (std::int64_t i = 0; i < g.voxel_count(); ++i) data[std::size_t(i)] = std::byte((i * 2654435761u) >> 24);
  auto vol = Volume::create(g, ScalarType::U8, std::move(data), "texture-rate");
  auto dv = upload(*vol);
  UniqueStream stream = make_stream();
  UniqueEvent a = make_event(), b = make_event();
  auto sink = device_alloc<float>(1);
  const int steps = 2 * nz;
  const dim3 block(16, 8), grid(1024 / 16, 1024 / 8);
  std::vector<float> times;
  for (int rep = 0; rep < 12; ++rep) {
    CUDA_CHECK(cudaEventRecord(a.get(), stream.get()));
    texture_rate_kernel<<<grid, block, 0, stream.get()>>>(dv->linear.get(), nx, ny, nz, steps, sink.get());
    CUDA_CHECK_LAUNCH();
    CUDA_CHECK(cudaEventRecord(b.get(), stream.get()));
    CUDA_CHECK(cudaEventSynchronize(b.get()));
    float ms = 0;
    CUDA_CHECK(cudaEventElapsedTime(&ms, a.get(), b.get()));
    if (rep >= 2) times.push_back(ms);
  }
  std::sort(times.begin(), times.end());
  TextureRate r;
  r.ms = times[times.size() / 2];
  r.samples = std::uint64_t(1024) * 1024 * steps;
  r.samples_per_s = double(r.samples) / (r.ms * 1e-3);
  cudaDeviceProp p{};
  CUDA_CHECK(cudaGetDeviceProperties(&p, 0));
  r.device = p.name;
  return r;
}

}  // namespace cutaway
