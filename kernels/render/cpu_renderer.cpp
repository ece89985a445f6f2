// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include <atomic>
#include <chrono>
#include <cmath>

#include "kernels/core/error.hpp"
#include "kernels/core/thread_pool.hpp"
#include "kernels/render/cpu_sampler.hpp"
#include "kernels/render/frame_setup.hpp"
#include "kernels/render/raycast.hpp"
#include "kernels/render/renderer.hpp"

#if defined(CUTAWAY_HAVE_CUDA)
#include "kernels/cuda/cuda_renderer.hpp"
#endif

namespace cutaway {

namespace {

constexpr int kTile = 16;

// Renders the internal image into `out` (and the unquantised colour into `fout` if given).
template <int kCap, bool kLabels, class R>
void cast_all(const Scene& s, const FrameParams<R>& fp, ThreadPool& pool, Image& out, ImageF* fout,
              std::uint64_t& samples, FrameControl* control) {
  const int tx = (fp.width + kTile - 1) / kTile, ty = (fp.height + kTile - 1) / kTile;
  std::atomic<std::uint64_t> total{0};
  const auto& d = s.volume->dims();
  visit_voxels(*s.volume, [&](const auto* voxels) {
    using T = std::remove_cv_t<std::remove_pointer_t<decltype(voxels)>>;
    const CpuSampler<T, R> sampler{voxels, d[0], d[0] * d[1], R(d[0] - 1), R(d[1] - 1), R(d[2] - 1)};
    pool.parallel_for(std::int64_t(tx) * ty, [&](std::int64_t t) {
      if (control) {  // a cancelled frame's remaining tiles cost a load each
        if (control->cancelled.load(std::memory_order_relaxed)) return;
        control->progress_us.store(std::uint64_t(std::chrono::duration_cast<std::chrono::microseconds>(
                                                      std::chrono::steady_clock::now().time_since_epoch())
                                                      .count()),
                                   std::memory_order_relaxed);
      }
      const int x0 = int(t % tx) * kTile, y0 = int(t / tx) * kTile;
      std::uint64_t n = 0;
      for (int y = y0; y < std::min(fp.height, y0 + kTile); ++y)
        for (int x = x0; x < std::min(fp.width, x0 + kTile); ++x) {
          const RayResult<R> r = cast_ray<kCap, kLabels>(fp, sampler, x, y);
          n += r.samples;
          const Vec3<R> c = over_background(r, fp.background);
          std::uint8_t* p = out.pixel(x, y);
          p[0] = std::uint8_t(c.x * R(255) + R(0.5));
          p[1] = std::uint8_t(c.y * R(255) + R(0.5));
          p[2] = std::uint8_t(c.z * R(255) + R(0.5));
          p[3] = 255;
          if (fout) {
            float* f = &fout->rgb[(std::size_t(y) * fp.width + x) * 3];
            f[0] = float(c.x), f[1] = float(c.y), f[2] = float(c.z);
          }
        }
      total += n;
    });
  });
  samples = total;
  if (control && control->cancelled) throw FrameCancelled();
}

template <class R>
Image render_on_cpu(const Scene& s, ThreadPool& pool, FrameTables<R>& tables, RenderCounters& ctr,
                    FrameStats* stats, ImageF* fout, FrameControl* control = nullptr) {
  validate(s);
  tables.update(s, table_key(s), ctr);
  int w, h;
  internal_size(s, w, h);
  FrameParams<R> fp = make_frame_params<R>(s, w, h);
  const auto c0 = std::chrono::steady_clock::now();
  const CompiledParts<R> parts = compile_parts<R>(s);
  const double setup_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0).count();
  set_parts(fp, parts, parts.groups.data(), parts.planes.data(), parts.parts.data(),
            parts.label_voxels ? parts.label_voxels->data() : nullptr, parts.label_slot.data(), parts.label_part.data());
  tables.apply(fp, s, tables.lut.entries.data(), tables.occupancy.bricks.data());
  Image img(w, h);
  if (fout) {
    fout->width = w;
    fout->height = h;
    fout->rgb.assign(std::size_t(w) * h * 3, 0.f);
  }
  std::uint64_t samples = 0;
  const auto t0 = std::chrono::steady_clock::now();
  with_group_capacity(fp.group_count, [&](auto cap) {
    if (fp.label_count > 0) cast_all<decltype(cap)::value, true>(s, fp, pool, img, fout, samples, control);
    else cast_all<decltype(cap)::value, false>(s, fp, pool, img, fout, samples, control);
  });
  const auto t1 = std::chrono::steady_clock::now();
  ++ctr.frames;
  if (stats) {
    stats->render_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
    stats->setup_ms = setup_ms;
    stats->groups = fp.group_count;
    stats->samples = samples;
    stats->internal_width = w;
    stats->internal_height = h;
  }
  return resize_bilinear(std::move(img), s.width, s.height);
}

class CpuRenderer final : public Renderer {
 public:
  std::string name() const override { return "cpu"; }
  // Always float arithmetic: double precision is the reference renderer's.
  Image render(const Scene& s, FrameStats* stats) override {
    return render_on_cpu<float>(s, pool_, tables_, counters_, stats, nullptr, control_);
  }
  RenderCounters counters() const override { return counters_; }

 private:
  ThreadPool pool_;
  FrameTables<float> tables_;
  RenderCounters counters_;
};

class ReferenceRenderer final : public Renderer {
 public:
  std::string name() const override { return "reference"; }
  Image render(const Scene& s, FrameStats* stats) override {
    return render_on_cpu<double>(reference_scene(s), ThreadPool::shared(), tables_, counters_, stats, nullptr, control_);
  }
  ImageF render_float(const Scene& s) {
    ImageF f;
    render_on_cpu<double>(reference_scene(s), ThreadPool::shared(), tables_, counters_, nullptr, &f);
    return f;
  }
  RenderCounters counters() const override { return counters_; }

 private:
  FrameTables<double> tables_;
  RenderCounters counters_;
};

}  // namespace

bool cuda_available(std::string* why) {
#if defined(CUTAWAY_HAVE_CUDA)
  return cuda_device_present(why);
#else
  if (why) *why = "this build has no CUDA backend (configured without a CUDA toolkit)";
  return false;
#endif
}

bool gpu_memory(std::uint64_t* used, std::uint64_t* total) {
#if defined(CUTAWAY_HAVE_CUDA)
  if (!cuda_available()) return false;
  return cuda_memory_info(used, total);
#else
  (void)used, (void)total;
  return false;
#endif
}

std::unique_ptr<Renderer> make_renderer(const std::string& backend) {
  if (backend == "cpu") return std::make_unique<CpuRenderer>();
  if (backend == "reference") return std::make_unique<ReferenceRenderer>();
  if (backend == "cuda" || backend == "cuda-reference" || backend == "auto") {
    std::string why;
    if (cuda_available(&why)) {
#if defined(CUTAWAY_HAVE_CUDA)
      return make_cuda_renderer(backend == "cuda-reference");
#endif
    }
    if (backend == "auto") return std::make_unique<CpuRenderer>();
    throw Error("backend '" + backend + "' unavailable: " + why);
  }
  throw InvalidArgument("unknown backend '" + backend + "' (known: cpu, cuda, reference, cuda-reference, auto)");
}

ImageF render_reference(const Scene& scene, bool use_gpu) {
#if defined(CUTAWAY_HAVE_CUDA)
  if (use_gpu && cuda_available()) return cuda_render_reference(reference_scene(scene));
#else
  (void)use_gpu;
#endif
  ReferenceRenderer r;
  return r.render_float(scene);
}

}  // namespace cutaway
