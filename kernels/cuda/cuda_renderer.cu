// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/cuda/cuda_renderer.hpp"

// The CUDA renderer: device resources, per-frame tables and parts, the launch, read-back or
// device encoding. The kernels are in raycast_kernels.cuh, compiled per instance; the device
// volumes in device_volume.cu; nvJPEG in device_jpeg.cuh; the texture-rate benchmark in
// texture_rate.cu.

#include <algorithm>
#include <chrono>
#include <cstring>
#include <memory>
#include <vector>

#include "kernels/cuda/cuda_check.hpp"
#include "kernels/cuda/device_jpeg.cuh"
#include "kernels/cuda/device_volume.cuh"
#include "kernels/cuda/raycast_launch.cuh"
#include "kernels/render/frame_setup.hpp"
#include "kernels/render/raycast.hpp"

namespace cutaway {

namespace {

using gpu::DeviceJpeg;
using gpu::DeviceLabels;
using gpu::DeviceVolume;
using gpu::HwSampler;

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
    volume_built_.refresh(v.id(), [&] {
      bool uploaded = false;
      volume_ = gpu::shared_device_volume(v, &uploaded);
      if (uploaded) ++counters_.volume_uploads;
    });
  }

  // The frame's tables (FrameTables, built as the CPU's are) and their device copy, which holds
  // one arithmetic's at a time: table_key tells float from double.
  template <class R>
  void prepare_tables(const Scene& s) {
    FrameTables<R>& t = tables<R>();
    const std::uint64_t key = table_key(s);
    t.update(s, key, counters_);
    device_tables_built_.refresh(key, [&] {
      const std::size_t lut_bytes = t.lut.entries.size() * sizeof(LutEntry<R>);
      CUDA_CHECK(cudaMemcpyAsync(lut_.ensure(lut_bytes), t.lut.entries.data(), lut_bytes, cudaMemcpyHostToDevice, stream_.get()));
      const std::vector<std::uint8_t>& occ = t.occupancy.bricks;
      if (!occ.empty())
        CUDA_CHECK(cudaMemcpyAsync(occupancy_.ensure(occ.size()), occ.data(), occ.size(), cudaMemcpyHostToDevice, stream_.get()));
      // The host tables are rebaked in place at their next change: wait for the copies.
      CUDA_CHECK(cudaStreamSynchronize(stream_.get()));
    });
  }

  // The process's device copy of the parts' label map (made here, on this renderer's stream, when
  // no renderer has one).
  template <class R>
  std::shared_ptr<DeviceLabels> shared_labels(const CompiledParts<R>& c) {
    return gpu::device_labels().get(c.labels_id, [&] {
      auto d = std::make_shared<DeviceLabels>();
      d->voxels = device_alloc<std::uint16_t>(c.label_voxels->size());
      CUDA_CHECK(cudaMemcpyAsync(d->voxels.get(), c.label_voxels->data(), c.label_voxels->size() * 2,
                                 cudaMemcpyHostToDevice, stream_.get()));
      CUDA_CHECK(cudaStreamSynchronize(stream_.get()));  // before another renderer uses it
      return d;
    });
  }

  // The scene's parts on the device: one buffer holding every array, uploaded when it changes;
  // the label map's device copy is shared by every renderer (one per label volume).
  template <class R>
  void prepare_parts(const Scene& s, FrameParams<R>& fp) {
    const CompiledParts<R> c = compile_parts<R>(s);
    if (c.labels_id) labels_built_.refresh(c.labels_id, [&] { labels_ = shared_labels(c); });
    auto align = [](std::size_t n) { return (n + 15) & ~std::size_t(15); };
    // Where each array starts in the one buffer (16-byte aligned).
    const std::size_t at_groups = 0;
    const std::size_t at_planes = at_groups + align(c.groups.size() * sizeof(RenderGroup<R>));
    const std::size_t at_parts = at_planes + align(c.planes.size() * sizeof(RenderPlane<R>));
    const std::size_t at_label_slots = at_parts + align(c.parts.size() * sizeof(RenderPart<R>));
    const std::size_t at_label_parts = at_label_slots + align(c.label_slot.size() * 2);
    const std::size_t total = at_label_parts + align(c.label_part.size() * sizeof(int));
    unsigned char* d = parts_.ensure(std::max<std::size_t>(total, 16));
    parts_built_.refresh(c.key, [&] {
      std::vector<unsigned char> host(total, 0);
      auto put = [&](std::size_t off, const auto& v) {
        if (!v.empty()) std::memcpy(host.data() + off, v.data(), v.size() * sizeof(v[0]));
      };
      put(at_groups, c.groups);
      put(at_planes, c.planes);
      put(at_parts, c.parts);
      put(at_label_slots, c.label_slot);
      put(at_label_parts, c.label_part);
      CUDA_CHECK(cudaMemcpyAsync(d, host.data(), total, cudaMemcpyHostToDevice, stream_.get()));
      CUDA_CHECK(cudaStreamSynchronize(stream_.get()));  // `host` goes out of scope
      ++counters_.parts_uploads;
    });
    set_parts(fp, c, reinterpret_cast<const RenderGroup<R>*>(d + at_groups),
              reinterpret_cast<const RenderPlane<R>*>(d + at_planes),
              reinterpret_cast<const RenderPart<R>*>(d + at_parts), c.labels_id ? labels_->voxels.get() : nullptr,
              reinterpret_cast<const std::uint16_t*>(d + at_label_slots),
              reinterpret_cast<const int*>(d + at_label_parts));
  }

  template <class R>
  FrameParams<R> params(const Scene& s, int w, int h) {
    FrameParams<R> fp = make_frame_params<R>(s, w, h);
    prepare_parts(s, fp);
    tables<R>().apply(fp, s, reinterpret_cast<const LutEntry<R>*>(lut_.ptr.get()), occupancy_.ptr.get());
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
    CUDA_CHECK(cudaMemsetAsync(samples_.ptr.get(), 0, sizeof(unsigned long long), stream_.get()));
    double setup_ms = 0;
    int groups = 0;
    if (dbl) {
      prepare_tables<double>(s);
      const auto c0 = std::chrono::steady_clock::now();
      const FrameParams<double> fp = params<double>(s, w, h);
      setup_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0).count();
      groups = fp.group_count;
      CUDA_CHECK(cudaEventRecord(start_.get(), stream_.get()));
      gpu::launch_sw(fp, *volume_, d_img, d_f, samples_.ptr.get(), counter_.ptr.get(), stream_.get());
    } else {
      prepare_tables<float>(s);
      const auto c0 = std::chrono::steady_clock::now();
      const FrameParams<float> fp = params<float>(s, w, h);
      setup_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - c0).count();
      groups = fp.group_count;
      CUDA_CHECK(cudaEventRecord(start_.get(), stream_.get()));
      if (s.quality.interpolation == Interpolation::Hardware)
        gpu::launch(fp, HwSampler{volume_->linear.get(), volume_->scale}, d_img, d_f, samples_.ptr.get(), counter_.ptr.get(),
               stream_.get());
      else
        gpu::launch_sw(fp, *volume_, d_img, d_f, samples_.ptr.get(), counter_.ptr.get(), stream_.get());
    }
    CUDA_CHECK(cudaEventRecord(stop_.get(), stream_.get()));
    unsigned long long samples = 0;
    if (jpeg) {
      const std::size_t out_pix = std::size_t(s.width) * s.height;
      unsigned char* d_rgb = rgb_.ensure(out_pix * 3);
      const dim3 block(32, 8), grid((s.width + 31) / 32, (s.height + 7) / 8);
      gpu::to_rgb_kernel<<<grid, block, 0, stream_.get()>>>(d_img, w, h, d_rgb, s.width, s.height);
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
  KeyedSlot volume_built_;  // keyed by volume id
  DeviceBuffer<unsigned char> lut_, occupancy_, parts_;
  KeyedSlot device_tables_built_, parts_built_;  // by table_key, by CompiledParts::key
  std::shared_ptr<DeviceLabels> labels_;
  KeyedSlot labels_built_;  // by label volume id
  DeviceBuffer<uchar4> image_;
  DeviceBuffer<float> fimage_;
  DeviceBuffer<unsigned long long> samples_;
  DeviceBuffer<unsigned int> counter_;  // the persistent kernel's next pixel
  UniqueHostPtr<uchar4> host_;
  std::size_t host_capacity_ = 0;
  // The tables as last built, for each arithmetic (rebuilt into the same storage).
  FrameTables<float> tables_f_;
  FrameTables<double> tables_d_;
  template <class R>
  FrameTables<R>& tables() {
    if constexpr (sizeof(R) == 4) return tables_f_;
    else return tables_d_;
  }
  RenderCounters counters_;
};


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

std::uint64_t cuda_volume_uploads() { return gpu::volume_uploads(); }

std::string cuda_jpeg_encoder() {
#if CUTAWAY_HAVE_NVJPEG
  return gpu::JpegLibrary::how();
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

}  // namespace cutaway
