// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Frames encoded on the device: the resize-to-RGB kernel and nvJPEG's library and encoder (a
// stub that is never ok() where the toolkit has no nvJPEG). Included by cuda_renderer.cu only.

#include <atomic>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <string>
#include <type_traits>
#include <vector>

#if CUTAWAY_HAVE_NVJPEG
#include <nvjpeg.h>
#endif

#include "kernels/core/image.hpp"
#include "kernels/cuda/cuda_check.hpp"

namespace cutaway::gpu {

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

// Pinned host memory for nvJPEG, kept once allocated. cudaFreeHost waits for the whole device
// (every other renderer's render and encode) and cudaHostAlloc pins pages anew, so a library that
// allocates per frame would serialise the renderers' streams. A block nvJPEG frees goes back to
// the pool after the work queued before the free on its stream (a host function on that stream:
// the V2 allocators are stream-ordered), and is handed out again for a request it fits without
// wasting more than half of it. At most kMaxCachedBytes wait in the pool; beyond that a freed
// block is released. CUTAWAY_NVJPEG_PINNED=direct turns the pool off (each call straight to
// CUDA, as before), for comparison.
class PinnedPool {
 public:
  static constexpr std::size_t kMaxCachedBytes = std::size_t(256) << 20;
  static PinnedPool& get() {
    static PinnedPool p;
    return p;
  }
  PinnedPool(const PinnedPool&) = delete;
  PinnedPool& operator=(const PinnedPool&) = delete;
  ~PinnedPool() {
    for (const auto& [n, p] : free_) cudaFreeHost(p);  // at exit: errors ignored (the context may be gone)
  }
  int take(void** ptr, std::size_t n) {
    ++takes_;
    if (direct_) return pin(ptr, n);
    std::vector<void*> drop;  // blocks the pool had no room for, freed here (a host function cannot)
    bool found = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      drop.swap(overflow_);
      const auto it = free_.lower_bound(n);
      if (it != free_.end() && it->first / 2 <= n) {
        *ptr = it->second;
        cached_ -= it->first;
        free_.erase(it);
        found = true;
      }
    }
    for (void* p : drop) release(p);
    return found ? 0 : pin(ptr, n);
  }
  int give(void* ptr, cudaStream_t s) {
    ++gives_;
    if (direct_) return release(ptr);
    struct Back {
      PinnedPool* pool;
      void* ptr;
    };
    auto* b = new Back{this, ptr};
    const cudaError_t e = cudaLaunchHostFunc(
        s,
        [](void* a) {
          const std::unique_ptr<Back> back(static_cast<Back*>(a));
          back->pool->keep(back->ptr);  // no CUDA call here (a host function may make none)
        },
        b);
    if (e == cudaSuccess) return 0;
    cudaGetLastError();
    delete b;
    return release(ptr);  // the stream is gone: nothing queued on it can use the block
  }
  bool pooled() const { return !direct_; }
  // Calls nvJPEG made and calls that reached CUDA, for the stats line.
  std::string stats() const {
    char t[200];
    std::snprintf(t, sizeof t, "pinned: %llu takes, %llu gives, %llu cudaHostAlloc, %llu cudaFreeHost, pool %s",
                  (unsigned long long)takes_, (unsigned long long)gives_, (unsigned long long)pins_,
                  (unsigned long long)releases_, direct_ ? "off" : "on");
    return t;
  }

 private:
  PinnedPool() {
    const char* v = std::getenv("CUTAWAY_NVJPEG_PINNED");
    direct_ = v && std::string(v) == "direct";
  }
  int pin(void** ptr, std::size_t n) {
    ++pins_;
    if (cudaHostAlloc(ptr, n, cudaHostAllocDefault) != cudaSuccess) return 1;
    std::lock_guard<std::mutex> lock(mutex_);
    size_of_[*ptr] = n;
    return 0;
  }
  int release(void* ptr) {
    ++releases_;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      size_of_.erase(ptr);
    }
    return cudaFreeHost(ptr) == cudaSuccess ? 0 : 1;
  }
  void keep(void* ptr) {
    std::lock_guard<std::mutex> lock(mutex_);
    const auto it = size_of_.find(ptr);
    if (it == size_of_.end()) return;  // not ours: cannot happen, and nothing is lost by dropping it
    if (cached_ + it->second > kMaxCachedBytes) {
      overflow_.push_back(ptr);  // released by the next allocation on a thread that may call CUDA
      return;
    }
    free_.emplace(it->second, ptr);
    cached_ += it->second;
  }
  std::mutex mutex_;
  std::multimap<std::size_t, void*> free_;
  std::unordered_map<void*, std::size_t> size_of_;
  std::vector<void*> overflow_;
  std::size_t cached_ = 0;
  bool direct_ = false;
  std::atomic<std::uint64_t> takes_{0}, gives_{0}, pins_{0}, releases_{0};
};

// nvJPEG's library handle, one per process and shared by every encoder (the library allows
// that; encoder states are per thread). Its memory comes stream-ordered where the library takes
// such allocators: device memory from CUDA's pool (cudaMallocAsync / cudaFreeAsync on the
// encoder's stream), since the default allocator's cudaFree waits for the whole device, and one
// session's encode would stall every other's frame; pinned memory from PinnedPool, for the same
// reason. Else the default allocators.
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
    // CUTAWAY_NVJPEG_STATS=1: what the allocators were asked for, on stderr (a diagnostic).
    if (std::getenv("CUTAWAY_NVJPEG_STATS"))
      std::fprintf(stderr, "nvJPEG library closed: %s; device: %llu mallocs\n", PinnedPool::get().stats().c_str(),
                   (unsigned long long)device_mallocs());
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
  static std::atomic<std::uint64_t>& device_mallocs_counter() {
    static std::atomic<std::uint64_t> n{0};
    return n;
  }
  static std::uint64_t device_mallocs() { return device_mallocs_counter(); }
  JpegLibrary() {
    nvjpegDevAllocatorV2_t dev{};
    dev.dev_malloc = [](void*, void** ptr, std::size_t size, cudaStream_t s) {
      ++device_mallocs_counter();
      return cudaMallocAsync(ptr, size, s) == cudaSuccess ? 0 : 1;
    };
    dev.dev_free = [](void*, void* ptr, std::size_t, cudaStream_t s) { return cudaFreeAsync(ptr, s) == cudaSuccess ? 0 : 1; };
    nvjpegPinnedAllocatorV2_t pinned{};
    pinned.pinned_malloc = [](void*, void** ptr, std::size_t size, cudaStream_t) { return PinnedPool::get().take(ptr, size); };
    pinned.pinned_free = [](void*, void* ptr, std::size_t, cudaStream_t s) { return PinnedPool::get().give(ptr, s); };
    nvjpegHandle_t h = nullptr;
    const nvjpegStatus_t v2 = nvjpegCreateExV2(NVJPEG_BACKEND_DEFAULT, &dev, &pinned, 0, &h);
    if (v2 == NVJPEG_STATUS_SUCCESS) {
      handle_ = h;
      how_text() = std::string("nvJPEG, stream-ordered device memory") +
                   (PinnedPool::get().pooled() ? ", pooled pinned memory" : ", pinned memory straight from CUDA");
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
    try {
      keep_device_pool();
    } catch (const std::exception&) {
      // The pool keeps CUDA's default: encodes map memory again, slower but not wrong.
    }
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
  // The device's default memory pool (where nvJPEG's stream-ordered allocations come from) keeps
  // up to kKeptDeviceBytes it got back instead of returning them to the driver at every
  // synchronisation (its default threshold is 0): an encode then maps no memory, which would wait
  // on other streams. CUTAWAY_NVJPEG_DEVICE_POOL=release keeps CUDA's default, for comparison.
  static constexpr std::uint64_t kKeptDeviceBytes = std::uint64_t(256) << 20;
  static void keep_device_pool() {
    const char* v = std::getenv("CUTAWAY_NVJPEG_DEVICE_POOL");
    if (v && std::string(v) == "release") return;
    int device = 0;
    cudaMemPool_t pool = nullptr;
    CUDA_CHECK(cudaGetDevice(&device));
    CUDA_CHECK(cudaDeviceGetDefaultMemPool(&pool, device));
    std::uint64_t keep = kKeptDeviceBytes;
    CUDA_CHECK(cudaMemPoolSetAttribute(pool, cudaMemPoolAttrReleaseThreshold, &keep));
  }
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

}  // namespace cutaway::gpu
