// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/scheduler/scheduler.hpp"

#include <spdlog/spdlog.h>
#include <algorithm>
#include <chrono>
#include <cinttypes>
#include <cstdlib>

#include "kernels/core/thread_name.hpp"
#include "protocol/messages.hpp"
#include "server/encode/encode.hpp"

namespace cutaway::server {

using H = api::FrameHeader;  // its flag bits

namespace {

// Renders passes [from, to) of `scene`'s progressive still and adds each to `acc`, stopping at
// the first that changes no 8-bit level of the mean; returns whether one did (the still has
// converged). `mean` is then the mean of every pass added. The render thread's one loop over
// passes: a refinement's and an export's.
bool add_passes(Renderer& renderer, const Scene& scene, std::uint32_t from, std::uint32_t to, StillAccumulator& acc,
                Image& mean) {
  Scene pass = scene;
  for (std::uint32_t k = from; k < to; ++k) {
    pass.pass = k;
    if (!acc.add(renderer.render(pass), mean)) return true;
  }
  return false;
}

}  // namespace

std::uint64_t steady_us() {
  return std::uint64_t(std::chrono::duration_cast<std::chrono::microseconds>(
                           std::chrono::steady_clock::now().time_since_epoch())
                           .count());
}

std::vector<std::unique_ptr<Renderer>> RetiredRenderers::take(bool close) {
  std::lock_guard<std::mutex> lock(mutex);
  closed = closed || close;
  std::vector<std::unique_ptr<Renderer>> out;
  out.swap(renderers);
  return out;
}

SessionSlot::~SessionSlot() {
  if (!renderer || !retired) return;
  std::lock_guard<std::mutex> lock(retired->mutex);
  if (!retired->closed) retired->renderers.push_back(std::move(renderer));
}

Renderer& SessionSlot::renderer_for(const std::string& backend) {
  if (!renderer) renderer = make_renderer(backend);
  return *renderer;
}

Scheduler::Scheduler(SchedulerConfig cfg, Metrics& metrics)
    : cfg_(std::move(cfg)), metrics_(metrics) {}

Scheduler::~Scheduler() { stop(); }

void Scheduler::start() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (started_) return;
  started_ = true;
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  encode_threads_ = cfg_.encode_threads > 0 ? cfg_.encode_threads : int(std::min(4u, hw));
  encoders_ = std::make_unique<WorkQueue>(unsigned(encode_threads_), "cw-jpeg");
  const int n = cfg_.render_threads > 0                     ? cfg_.render_threads
                : cfg_.backend != "cpu" && cuda_available() ? 4
                                                            : 1;
  busy_ = std::make_unique<Busy[]>(std::size_t(n));
  busy_count_ = n;
  if (const char* path = std::getenv("CUTAWAY_FRAME_TRACE"); path && *path) {
    trace_.reset(std::fopen(path, "w"));
    if (trace_) spdlog::info("frame trace: one line per frame in {} (CUTAWAY_FRAME_TRACE)", path);
    else spdlog::warn("frame trace: cannot write {} (CUTAWAY_FRAME_TRACE): none kept", path);
  }
  for (int i = 0; i < n; ++i)
    threads_.emplace_back([this, i] {
      set_thread_name("cw-render" + std::to_string(i));
      loop(i);
    });
}

void Scheduler::stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_ && threads_.empty()) return;
    stop_ = true;
    for (auto& s : list_) s->control.cancelled = true;  // CPU frames end at their next tile
  }
  wake_.notify_all();
  for (auto& t : threads_) t.join();
  threads_.clear();
  busy_count_ = 0;
  encoders_.reset();  // finishes the frames queued for encoding
  metrics_.renderers_retired +=
      retired_->take(true).size();  // what the render threads left: destroyed here
}

bool Scheduler::add(const std::shared_ptr<SessionSlot>& slot, bool refuse) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (refuse || stop_ || int(list_.size()) >= cfg_.max_sessions) return false;
    list_.push_back(slot);
    slot->listed = true;
    ++epoch_;
  }
  wake_.notify_one();
  return true;
}

void Scheduler::wake() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++epoch_;
  }
  wake_.notify_one();
}

void Scheduler::remove(const std::shared_ptr<SessionSlot>& slot) {
  std::lock_guard<std::mutex> lock(mutex_);
  if (!slot->listed) return;
  slot->listed = false;
  list_.erase(std::remove(list_.begin(), list_.end(), slot), list_.end());
  if (slot->rendering) slot->control.cancelled = true;  // nobody waits for that frame now
}

void Scheduler::changed(const std::shared_ptr<SessionSlot>& slot) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    ++epoch_;
    if (slot->rendering && slot->rendering_still) {
      // Only a still taken before the change is stale. One taken since already shows it: the
      // change's reply can follow the render thread's take (a volume's load is applied, then
      // answered), and cancelling that still left the session without one (it is not owed
      // again while nothing changes).
      std::lock_guard<std::mutex> sl(slot->mutex);
      if (slot->session.version() != slot->rendering_version) slot->control.cancelled = true;
    }
  }
  wake_.notify_one();
}

std::size_t Scheduler::count() {
  std::lock_guard<std::mutex> lock(mutex_);
  return list_.size();
}

std::vector<std::shared_ptr<SessionSlot>> Scheduler::sessions() {
  std::lock_guard<std::mutex> lock(mutex_);
  return list_;
}

std::pair<std::uint64_t, double> Scheduler::stalled() const {
  const std::uint64_t now = steady_us();
  std::uint64_t start = 0;
  for (int i = 0; i < busy_count_.load(); ++i) {
    std::uint64_t t = busy_[i].since.load();
    if (!t) continue;
    if (FrameControl* c = busy_[i].control.load()) t = std::max(t, c->progress_us.load());
    if (!start || t < start) start = t;
  }
  return {start, start && now > start ? double(now - start) * 1e-6 : 0.0};
}

void Scheduler::loop(int index) {
  std::size_t next = 0;
  bool polled = false;  // the last wait ended by its timeout
  std::unique_lock<std::mutex> lock(mutex_);
  while (!stop_) {
    // Every thread body catches: a frame's failure is that session's error, never the process's.
    try {
      std::vector<std::unique_ptr<Renderer>> dead = retired_->take();
      if (!dead.empty()) {  // destroyed outside every lock
        lock.unlock();
        metrics_.renderers_retired += dead.size();
        dead.clear();
        lock.lock();
        continue;
      }
      // Round-robin: the next session with a frame due that no other thread renders.
      std::shared_ptr<SessionSlot> slot;
      const std::uint64_t t = steady_us();
      const std::uint64_t seen = epoch_;  // a change after this look moves it (under mutex_)
      for (std::size_t k = 0; k < list_.size() && !slot; ++k) {
        auto& s = list_[(next + k) % list_.size()];
        if (s->rendering) continue;
        std::lock_guard<std::mutex> sl(s->mutex);
        if (s->session.frame_due(t)) {
          slot = s;
          next = (next + k + 1) % list_.size();
        }
      }
      if (!slot) {
        // Wake on a request, or soon for idle stills and animations.
        polled = !wake_.wait_for(lock, std::chrono::milliseconds(5), [&] { return stop_ || epoch_ != seen; });
        continue;
      }
      if (polled) ++metrics_.render_polled_picks;
      polled = false;
      slot->rendering = true;
      slot->control.cancelled = false;  // under the lock: remove() and stop() cancel after this
      slot->control.progress_us = t;
      lock.unlock();
      busy_[index].control = &slot->control;
      busy_[index].since = std::max<std::uint64_t>(t, 1);
      render_one(slot, t, index);
      busy_[index].since = 0;
      busy_[index].control = nullptr;
      const std::uint64_t took = steady_us() - t;
      metrics_.render_busy_us += took;
      if (const double took_s = double(took) * 1e-6;
          cfg_.render_timeout_s > 0 && took_s > cfg_.render_timeout_s)
        spdlog::warn("a frame took {:.1f} s, past --render-timeout-s {:g} s", took_s,
                     cfg_.render_timeout_s);
      lock.lock();
      slot->rendering = false;
    } catch (const std::exception& e) {
      spdlog::error("render thread {}: {}", index, e.what());
      if (!lock.owns_lock()) lock.lock();
    } catch (...) {
      spdlog::error("render thread {}: an unknown exception", index);
      if (!lock.owns_lock()) lock.lock();
    }
  }
}

void Scheduler::render_one(const std::shared_ptr<SessionSlot>& slot, std::uint64_t t, int thread) {
  FrameJob job;  // frame 0 until taken: a failure before that fails no frame
  try {
    {
      std::lock_guard<std::mutex> sl(slot->mutex);
      job = slot->session.take_frame(t);
      slot->rendering_version = slot->session.version();
    }
    // New input makes a still (or its preview) stale: it is cancelled. Never an export: that was
    // asked for.
    const bool exporting = (job.header.flags & H::kExport) != 0;
    slot->rendering_still = (job.header.flags & (H::kStill | H::kPreview)) != 0 && !exporting;
    std::lock_guard<std::mutex> rl(slot->renderer_mutex);
    Renderer& renderer = slot->renderer_for(cfg_.backend);
    renderer.set_control(&slot->control);
    struct Unset {
      Renderer& r;
      ~Unset() { r.set_control(nullptr); }
    } unset{renderer};
    job.header.render_start_us = steady_us();
    // An interactive frame (not a still, which waits its idle time by design, nor an export).
    if (job.header.received_us && job.header.received_us <= t && !(job.header.flags & (H::kStill | H::kPreview | H::kExport))) {
      metrics_.pick.add(double(t - job.header.received_us) * 1e-3);
      metrics_.take.add(double(job.header.render_start_us - t) * 1e-3);
    }
    FrameStats st;
    std::vector<std::uint8_t> jpeg;
    // A progressive still's passes are averaged here, on the host, whatever the backend: the
    // still's first pass (refine_later()) and its refinements (flag bit 5) come back as images.
    const bool refinement = (job.header.flags & H::kRefined) != 0;
    if (cfg_.jpeg != "cpu" && !(job.header.flags & H::kPng) && !refinement && !job.refine_later() &&
        renderer.render_jpeg(job.scene, job.header.jpeg_quality, &jpeg, &st)) {
      // Rendered and encoded on the device: only the JPEG came back.
      job.header.encode_end_us = steady_us();
      job.header.render_end_us =
          std::max(job.header.render_start_us,
                   job.header.encode_end_us - std::uint64_t(st.encode_ms * 1000));
      ++metrics_.gpu_encodes;
      deliver(slot, job.header, jpeg);
      if (trace_) {
        // Steady-clock microseconds: the command's receipt, the pick, render start, render end,
        // encode end, and the hand-off done; the session as its slot's address (no name of it).
        const std::uint64_t done = steady_us();
        std::lock_guard<std::mutex> tl(trace_mutex_);
        std::fprintf(trace_.get(), "%d %" PRIxPTR " %" PRIu64 " %u %" PRIu64 " %" PRIu64 " %" PRIu64 " %" PRIu64 " %" PRIu64 " %" PRIu64 "\n",
                     thread, reinterpret_cast<std::uintptr_t>(slot.get()), job.header.frame, unsigned(job.header.flags),
                     job.header.received_us, t, job.header.render_start_us, job.header.render_end_us, job.header.encode_end_us, done);
      }
    } else {
      auto img = std::make_shared<Image>(renderer.render(job.scene, &st));
      job.header.render_end_us = steady_us();
      if (exporting && job.scene.quality.passes > 1) {
        // An export is the converged still: its passes averaged here, in one job.
        StillAccumulator passes;
        passes.start(*img);
        Image mean;
        add_passes(renderer, job.scene, 1, std::uint32_t(job.scene.quality.passes), passes, mean);
        *img = std::move(mean);
        job.header.render_end_us = steady_us();
      } else if (job.refine_later()) {
        slot->accumulator.start(*img);
        slot->accumulated_still = job.still_frame;
      } else if (refinement) {
        // Passes scene.pass (rendered above) to header.pass - 1, their mean sent at header.pass
        // passes, or at the pass that changed no 8-bit level, which ends them.
        const std::uint32_t from = job.scene.pass, to = job.header.pass;
        const bool follows = slot->accumulated_still == job.still_frame && slot->accumulator.passes() == int(from);
        Image mean;
        bool changed = false, converged = true;  // a refinement that does not follow ends them too
        if (follows) {
          changed = slot->accumulator.add(*img, mean);
          converged = !changed || add_passes(renderer, job.scene, from + 1, to, slot->accumulator, mean);
        }
        if (converged) {
          std::lock_guard<std::mutex> sl(slot->mutex);
          slot->session.still_converged(job.still_frame);
        }
        if (follows && converged) ++metrics_.still_passes_converged;
        if (!changed) {
          failed(slot, job.header.frame, {}, nullptr);  // nothing new to send
          slot->rendering_still = false;
          return;
        }
        job.header.pass = std::uint8_t(slot->accumulator.passes());
        job.header.render_end_us = steady_us();
        *img = std::move(mean);
      }
      // An export is encoded here, not on the encode threads: it goes out before this session's
      // next frame is taken, so frame numbers stay in order and it is never dropped as stale.
      if (exporting)
        encode_and_deliver(slot, job.header, *img);
      else
        encoders_->submit([this, slot, header = job.header, img] { encode_and_deliver(slot, header, *img); });
    }
    // The frame time that target_fps holds: the render's (with the device's encode, where it
    // encodes; the CPU's encode overlaps the next render).
    const double took_s = double(std::max(job.header.render_end_us, job.header.encode_end_us) -
                                 job.header.render_start_us) * 1e-6;
    std::lock_guard<std::mutex> sl(slot->mutex);
    slot->session.frame_rendered(job, took_s);
  } catch (const FrameCancelled&) {
    ++metrics_.frames_cancelled;
    failed(slot, job.header.frame, {}, nullptr);
  } catch (const std::exception& e) {
    failed(slot, job.header.frame, e.what(), "render");
  }
  slot->rendering_still = false;
}

void Scheduler::encode_and_deliver(const std::shared_ptr<SessionSlot>& slot, api::FrameHeader h, const Image& img) {
  try {
    const std::vector<std::uint8_t> bytes = (h.flags & H::kPng) ? encode_png(img) : encode_jpeg(img, h.jpeg_quality);
    h.encode_end_us = steady_us();
    ++metrics_.cpu_encodes;
    deliver(slot, h, bytes);
  } catch (const std::exception& e) {
    failed(slot, h.frame, e.what(), "encode");
  } catch (...) {
    failed(slot, h.frame, "an unknown exception", "encode");
  }
}

// The frame never reaches the client: it stops counting against the flow-control window, and
// the client hears why (nothing for a cancelled frame).
void Scheduler::failed(const std::shared_ptr<SessionSlot>& slot, std::uint64_t frame,
                       const std::string& what, const char* code) {
  bool tell = false;
  {
    std::lock_guard<std::mutex> sl(slot->mutex);
    tell = slot->session.frame_failed(frame, code ? what : std::string());
  }
  if (code) ++metrics_.frames_failed;
  if (!tell) return;  // the client heard of this cause already (or the frame was cancelled)
  if (auto sink = slot->sink.lock())
    sink->send(std::make_shared<std::string>(api::dump(api::error_reply(-1, "frame", what, code))),
               false);
}

// Sends a finished frame unless a newer frame of the session went out first. A dropped frame
// needs no acknowledgement: acknowledgements are cumulative, and the newer frame's covers it.
void Scheduler::deliver(const std::shared_ptr<SessionSlot>& slot, api::FrameHeader h,
                        const std::vector<std::uint8_t>& jpeg) {
  std::lock_guard<std::mutex> order(slot->send_mutex);  // then the session's lock, never the other way
  const bool stale = h.frame <= slot->last_sent_frame;
  std::optional<nlohmann::json> scene;  // a still that goes out: the settled scene's event, after it
  {
    std::lock_guard<std::mutex> sl(slot->mutex);
    slot->session.frame_delivered();
    // (A refinement too: the still before it may have been dropped as stale; once the scene is
    // told, the next call has nothing to tell.)
    if (!stale && (h.flags & (H::kStill | H::kExport)) == H::kStill) scene = slot->session.scene_event(steady_us(), true);
  }
  if (stale) {
    ++metrics_.frames_stale;
    return;
  }
  slot->last_sent_frame = h.frame;
  h.send_us = steady_us();
  const auto head = api::encode(h);
  auto msg = std::make_shared<std::string>(reinterpret_cast<const char*>(head.data()), head.size());
  msg->append(reinterpret_cast<const char*>(jpeg.data()), jpeg.size());
  metrics_.render.add(double(h.render_end_us - h.render_start_us) * 1e-3);
  metrics_.encode.add(double(h.encode_end_us - h.render_end_us) * 1e-3);
  if (h.received_us) metrics_.latency.add(double(h.send_us - h.received_us) * 1e-3);
  ++metrics_.frames;
  if (auto sink = slot->sink.lock()) {
    sink->send(msg, true);
    if (scene) sink->send(std::make_shared<std::string>(api::dump(*scene)), false);
  }
}

}  // namespace cutaway::server
