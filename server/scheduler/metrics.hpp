// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The server's counters for /metrics: the scheduler's (frames, render and encode times) and the
// network side's (sessions, requests, connections). Lock-free.

#include <atomic>
#include <cstdint>
#include <string>

namespace cutaway::server {

// A Prometheus histogram of milliseconds with fixed buckets.
struct Histogram {
  static constexpr double kBounds[] = {0.25, 0.5, 1,   2,   4,   8,    16,
                                       32,   64,  128, 256, 512, 1024, 4096};
  static constexpr std::size_t kN = sizeof(kBounds) / sizeof(kBounds[0]);
  std::atomic<std::uint64_t> buckets[kN + 1] = {};
  std::atomic<std::uint64_t> count{0}, sum_us{0};
  void add(double ms) {
    std::size_t i = 0;
    while (i < kN && ms > kBounds[i]) ++i;
    ++buckets[i];
    ++count;
    sum_us += std::uint64_t(ms * 1000);
  }
  std::string text(const std::string& name, const std::string& help) const {
    std::string m = "# HELP " + name + " " + help + "\n# TYPE " + name + " histogram\n";
    std::uint64_t cum = 0;
    for (std::size_t i = 0; i <= kN; ++i) {
      cum += buckets[i];
      m += name + "_bucket{le=\"" +
           (i < kN ? std::to_string(kBounds[i] / 1000) : std::string("+Inf")) + "\"} " +
           std::to_string(cum) + "\n";
    }
    m += name + "_sum " + std::to_string(double(sum_us) * 1e-6) + "\n" + name + "_count " +
         std::to_string(count) + "\n";
    return m;
  }
};

struct Metrics {
  Histogram render, encode, latency;  // per frame: render, JPEG, last command's receipt to send
  // Per interactive frame: its last command's receipt to a render thread's taking the frame
  // (pick), and the taking to the render's start (take: the frame's scene, the renderer).
  Histogram pick, take;
  // Frames a render thread found after its wait had timed out (the 5 ms poll), not after a
  // wake-up: an idle still or an animation's next frame fall due so; a command's frame should not.
  std::atomic<std::uint64_t> render_polled_picks{0};
  std::atomic<std::uint64_t> sessions_opened{0}, sessions_refused{0}, frames{0}, requests{0},
      request_errors{0};
  // Frames encoded after a newer one of the same session had gone out (never sent: latest wins).
  std::atomic<std::uint64_t> frames_stale{0};
  std::atomic<std::uint64_t> frames_cancelled{
      0};  // a session left, a still went stale, or the server stopped
  // Progressive stills' passes that changed no 8-bit level (not sent: the still's passes end).
  std::atomic<std::uint64_t> still_passes_converged{0};
  // Frames that failed to render or encode (each cause is told to its client once).
  std::atomic<std::uint64_t> frames_failed{0};
  std::atomic<std::uint64_t> gpu_encodes{0}, cpu_encodes{0};
  std::atomic<std::uint64_t> render_busy_us{0};  // wall time the render threads spent on frames
  std::atomic<std::uint64_t> connections_refused{0};  // over max_connections or the per-address cap
  std::atomic<std::uint64_t> renderers_retired{
      0};  // closed sessions' renderers, destroyed on a render thread
  std::atomic<std::uint64_t> slow_consumers{0};  // connections closed for not reading their replies
};

}  // namespace cutaway::server
