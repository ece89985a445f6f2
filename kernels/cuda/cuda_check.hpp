// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Included by .cu files only.

#include <cuda_runtime.h>

#include <memory>
#include <string>

#include "kernels/core/error.hpp"

namespace cutaway {

// A failed CUDA call: the call, where (the source file's name, not the build's path: the text
// reaches clients) and CUDA's error.
class CudaError : public Error {
 public:
  CudaError(cudaError_t code, const char* expr, const char* file, int line)
      : Error(std::string(base_name(file)) + ":" + std::to_string(line) + ": " + expr + " failed: " +
              cudaGetErrorName(code) + " (" + cudaGetErrorString(code) + ")"),
        code_(code) {}
  cudaError_t code() const { return code_; }

 private:
  static const char* base_name(const char* f) {
    const char* b = f;
    for (const char* p = f; *p; ++p)
      if (*p == '/') b = p + 1;
    return b;
  }
  cudaError_t code_;
};

// A failed runtime call also leaves its error as the thread's last error, which the next
// CUDA_CHECK_LAUNCH on that thread would report as its own: a render thread serves many sessions,
// so one session's failure (out of memory, say) would fail the next session's frame. It is taken
// off here (a sticky error stays: cudaGetLastError does not clear those).
#define CUDA_CHECK(expr)                                                       \
  do {                                                                         \
    const cudaError_t cutaway_err_ = (expr);                                   \
    if (cutaway_err_ != cudaSuccess) {                                         \
      (void)cudaGetLastError();                                                \
      throw ::cutaway::CudaError(cutaway_err_, #expr, __FILE__, __LINE__);     \
    }                                                                          \
  } while (0)

// After every kernel launch.
#define CUDA_CHECK_LAUNCH() CUDA_CHECK(cudaGetLastError())

// One RAII owner per CUDA object. Destructors cannot throw, so they ignore release errors.
struct CudaFree {
  void operator()(void* p) const { cudaFree(p); }
};
struct CudaFreeHost {
  void operator()(void* p) const { cudaFreeHost(p); }
};
struct CudaArrayFree {
  void operator()(cudaArray_t a) const { cudaFreeArray(a); }
};
struct StreamDestroy {
  void operator()(cudaStream_t s) const { cudaStreamDestroy(s); }
};
struct EventDestroy {
  void operator()(cudaEvent_t e) const { cudaEventDestroy(e); }
};

template <class T>
using UniqueDevicePtr = std::unique_ptr<T, CudaFree>;
template <class T>
using UniqueHostPtr = std::unique_ptr<T, CudaFreeHost>;
using UniqueCudaArray = std::unique_ptr<cudaArray, CudaArrayFree>;
using UniqueStream = std::unique_ptr<CUstream_st, StreamDestroy>;
using UniqueEvent = std::unique_ptr<CUevent_st, EventDestroy>;

// Texture objects are integers, not pointers, so they get a small owner of their own.
class UniqueTextureObject {
 public:
  UniqueTextureObject() = default;
  explicit UniqueTextureObject(cudaTextureObject_t t) : tex_(t) {}
  UniqueTextureObject(UniqueTextureObject&& o) noexcept : tex_(o.tex_) { o.tex_ = 0; }
  UniqueTextureObject& operator=(UniqueTextureObject&& o) noexcept {
    if (this != &o) {
      reset();
      tex_ = o.tex_;
      o.tex_ = 0;
    }
    return *this;
  }
  UniqueTextureObject(const UniqueTextureObject&) = delete;
  UniqueTextureObject& operator=(const UniqueTextureObject&) = delete;
  ~UniqueTextureObject() { reset(); }
  cudaTextureObject_t get() const { return tex_; }
  void reset() {
    if (tex_) cudaDestroyTextureObject(tex_);
    tex_ = 0;
  }

 private:
  cudaTextureObject_t tex_ = 0;
};

template <class T>
UniqueDevicePtr<T> device_alloc(std::size_t count) {
  void* p = nullptr;
  CUDA_CHECK(cudaMalloc(&p, count * sizeof(T)));
  return UniqueDevicePtr<T>(static_cast<T*>(p));
}

template <class T>
UniqueHostPtr<T> pinned_alloc(std::size_t count) {
  void* p = nullptr;
  CUDA_CHECK(cudaMallocHost(&p, count * sizeof(T)));
  return UniqueHostPtr<T>(static_cast<T*>(p));
}

inline UniqueStream make_stream() {
  cudaStream_t s = nullptr;
  CUDA_CHECK(cudaStreamCreateWithFlags(&s, cudaStreamNonBlocking));
  return UniqueStream(s);
}

inline UniqueEvent make_event() {
  cudaEvent_t e = nullptr;
  CUDA_CHECK(cudaEventCreate(&e));
  return UniqueEvent(e);
}

}  // namespace cutaway
