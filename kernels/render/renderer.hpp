// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "kernels/core/error.hpp"
#include "kernels/core/image.hpp"
#include "kernels/core/scene.hpp"

namespace cutaway {

struct FrameStats {
  double render_ms = 0;       // ray casting only (device time on the GPU), excluding upscaling
  std::uint64_t samples = 0;  // volume samples taken (skipped space not counted)
  int internal_width = 0, internal_height = 0;
  double setup_ms = 0;        // host preparation of the frame: parts compiled (and uploaded)
  int groups = 0;             // part groups the rays were tested against
  double encode_ms = 0;       // JPEG encoding on the device (render_jpeg), device time; else 0
};

// How often each cached stage ran; tests use these to prove that a stage runs only when its
// inputs changed.
struct RenderCounters {
  std::uint64_t frames = 0;
  std::uint64_t lut_builds = 0;        // transfer-function tables baked
  std::uint64_t occupancy_builds = 0;  // skip structures classified against a transfer function
  std::uint64_t volume_uploads = 0;    // device copies made by this renderer (CUDA only)
  std::uint64_t parts_uploads = 0;     // part tables sent to the device (CUDA only)
};

// A frame's line to whoever waits for it. Renderers that work in pieces (the CPU's tiles) stamp
// `progress_us` (steady clock, microseconds) as they go and stop once `cancelled` is set,
// throwing FrameCancelled; the CUDA backend checks before it launches. A server cancels the
// frame of a session that left, a still that new input made stale, and every frame on stop.
struct FrameControl {
  std::atomic<bool> cancelled{false};
  std::atomic<std::uint64_t> progress_us{0};
};

// A frame given up because its FrameControl was cancelled (no image; nothing is wrong).
class FrameCancelled : public Error {
 public:
  FrameCancelled() : Error("frame cancelled") {}
};

class Renderer {
 public:
  virtual ~Renderer() = default;
  // The control the next frames obey (null: none); the caller keeps it alive meanwhile.
  void set_control(FrameControl* control) { control_ = control; }
  virtual std::string name() const = 0;
  // Renders the scene at scene.width x scene.height. Validates the scene (InvalidArgument).
  virtual Image render(const Scene& scene, FrameStats* stats = nullptr) = 0;
  virtual RenderCounters counters() const = 0;
  // Renders and encodes the frame as a baseline JPEG (4:2:0) on the device, reading back only the
  // JPEG, where this backend can (the CUDA backend built with nvJPEG). Returns false, having done
  // nothing, where it cannot: the caller then encodes render()'s image itself.
  virtual bool render_jpeg(const Scene&, int /*quality*/, std::vector<std::uint8_t>* /*jpeg*/,
                           FrameStats* /*stats*/ = nullptr) {
    return false;
  }
  // Makes now what a first frame would otherwise make (on CUDA: the JPEG encoder, and the
  // volume's device copy where one is given), so that work happens on the caller's thread, not
  // in a frame. Optional: rendering makes whatever is missing.
  virtual void prepare(const Volume* /*volume*/) {}

 protected:
  FrameControl* control_ = nullptr;
};

// Device memory of GPU 0 in bytes (used by every process, and total); false without a device.
bool gpu_memory(std::uint64_t* used, std::uint64_t* total);

// "cpu", "cuda", "reference" (double precision on the CPU), "cuda-reference" (the same on the
// GPU) or "auto" (cuda when a device is present, else cpu). Throws InvalidArgument for an unknown
// name and Error when cuda is asked for but unavailable (with the reason).
std::unique_ptr<Renderer> make_renderer(const std::string& backend);

// True when this build has the CUDA backend and a usable device is present; `why` says why not.
bool cuda_available(std::string* why = nullptr);

// The reference image as floats, rendered with the reference quality (the scene's shading kept,
// jitter off). Uses the GPU when `use_gpu` and one is available, else every CPU core.
ImageF render_reference(const Scene& scene, bool use_gpu = false);

}  // namespace cutaway
