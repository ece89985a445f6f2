// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The render side of cutaway-server, apart from any socket: the open sessions, the render
// threads that visit them round-robin, the JPEG encode threads, and the delivery of finished
// frames to each session's FrameSink (its WebSocket, or a test's recorder). No Beast here.

#include <atomic>
#include <cstdio>
#include <condition_variable>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "kernels/core/work_queue.hpp"
#include "kernels/render/progressive.hpp"
#include "kernels/render/renderer.hpp"
#include "server/scheduler/metrics.hpp"
#include "server/session/session.hpp"

namespace cutaway::server {

// Where a session's messages go.
class FrameSink {
 public:
  virtual ~FrameSink() = default;
  // Queues one message (a frame when binary, else a JSON text). Thread-safe; never blocks.
  virtual void send(std::shared_ptr<const std::string> message, bool binary) = 0;
};

// Renderers of closed sessions, destroyed on a render thread. A CUDA renderer's teardown frees
// device memory, and cudaFree waits for the whole device: on a network thread (where a session's
// last reference often drops) it would hold every connection of that thread for as long as the
// GPU's longest frame runs. Shared with the slots, which can outlive the scheduler: once its
// threads have stopped (`closed`), a renderer is destroyed where its slot is.
struct RetiredRenderers {
  std::mutex mutex;
  std::vector<std::unique_ptr<Renderer>> renderers;
  bool closed = false;
  // Those waiting, for the caller to destroy outside the lock; `close`: none may wait after.
  std::vector<std::unique_ptr<Renderer>> take(bool close = false);
};

// The state one session's connection and the render threads share.
struct SessionSlot {
  std::mutex mutex;  // guards session
  Session session;
  // Made and prepared by the session's volume loads (off the render threads) or else by its first
  // frame; renderer_mutex is held by whoever uses it (a render thread, or a loader preparing it).
  std::mutex renderer_mutex;
  std::unique_ptr<Renderer> renderer;
  // A progressive still's passes so far (guarded by renderer_mutex): still `accumulated_still`'s.
  StillAccumulator accumulator;
  std::uint64_t accumulated_still = 0;
  std::weak_ptr<FrameSink> sink;
  std::mutex send_mutex;  // orders frames: one finished after a newer one was sent is dropped
  std::uint64_t last_sent_frame = 0;
  bool rendering = false;  // a render thread has it (guarded by the scheduler's mutex)
  bool listed = false;     // in the scheduler's list (guarded by the scheduler's mutex)
  FrameControl control;    // the frame rendering now: its progress, and whether to give it up
  std::atomic<bool> rendering_still{false};   // that frame is a still (new input makes it stale)
  std::uint64_t rendering_version = 0;        // the session's version when it was taken (guarded by mutex)
  std::shared_ptr<RetiredRenderers> retired;  // where the renderer goes when the slot dies
  SessionSlot(std::shared_ptr<Catalog> c, SessionLimits l, std::shared_ptr<RetiredRenderers> r)
      : session(std::move(c), l), retired(std::move(r)) {}
  ~SessionSlot();
  SessionSlot(const SessionSlot&) = delete;
  SessionSlot& operator=(const SessionSlot&) = delete;
  // With renderer_mutex held.
  Renderer& renderer_for(const std::string& backend);
};

struct SchedulerConfig {
  std::string backend = "auto";  // cpu | cuda | auto
  std::string jpeg = "auto";     // auto | cpu | gpu (as auto)
  int render_threads = 0;        // 0: 4 with a GPU backend, 1 with the CPU one
  int encode_threads = 0;        // 0: min(4, cores)
  int max_sessions = 16;
  double render_timeout_s =
      120;  // a frame that took longer is logged as a warning when it ends (0: never)
};

class Scheduler {
 public:
  Scheduler(SchedulerConfig cfg, Metrics& metrics);
  ~Scheduler();  // stop()
  Scheduler(const Scheduler&) = delete;
  Scheduler& operator=(const Scheduler&) = delete;

  // Starts the render and encode threads.
  void start();
  // Cancels the frames in flight, joins the render threads, lets queued encodes finish and
  // destroys retired renderers. Idempotent.
  void stop();

  // Lists a session for rendering; false (nothing listed) when max_sessions are open or
  // `refuse` (the server drains).
  bool add(const std::shared_ptr<SessionSlot>& slot, bool refuse = false);
  // Takes a session off the list and cancels the frame it renders now (it left).
  void remove(const std::shared_ptr<SessionSlot>& slot);
  // The session's state changed: render threads look again; a still it renders now is stale and
  // is given up (the next frame shows the change).
  void changed(const std::shared_ptr<SessionSlot>& slot);
  // A request that changes no frame arrived (an acknowledgement may open the session's window):
  // a render thread looks again.
  void wake();
  std::size_t count();
  std::vector<std::shared_ptr<SessionSlot>> sessions();  // a snapshot

  int render_threads() const { return busy_count_.load(); }
  int encode_threads() const { return encode_threads_; }
  // The frame that has gone longest without progress (a CPU frame reports each tile, a GPU one
  // only its start): its start of silence (steady clock, us; 0: none) and its age in seconds.
  std::pair<std::uint64_t, double> stalled() const;
  // Renderers of closed sessions waiting to be destroyed on a render thread (for the slots).
  const std::shared_ptr<RetiredRenderers>& retired() const { return retired_; }
  const SchedulerConfig& config() const { return cfg_; }

 private:
  void loop(int index);
  void render_one(const std::shared_ptr<SessionSlot>& slot, std::uint64_t t, int thread);
  void failed(const std::shared_ptr<SessionSlot>& slot, std::uint64_t frame,
              const std::string& what, const char* code);
  void deliver(const std::shared_ptr<SessionSlot>& slot, api::FrameHeader h,
               const std::vector<std::uint8_t>& jpeg);
  // Encodes a rendered frame on the CPU (JPEG, or PNG for a PNG export) and delivers it; an
  // encoder's failure fails the frame with code "encode".
  void encode_and_deliver(const std::shared_ptr<SessionSlot>& slot, api::FrameHeader h, const Image& img);

  SchedulerConfig cfg_;
  Metrics& metrics_;
  std::mutex mutex_;  // the list, `stop_`, and each slot's `rendering` and `listed`
  std::condition_variable wake_;
  // Bumped under mutex_ by every call that may make a frame due (add, changed, wake): a render
  // thread that found nothing waits until it moves, so that a wake-up given while it was looking
  // is not lost (notify alone, between its look and its wait, reached nobody and left the frame
  // to the 5 ms poll).
  std::uint64_t epoch_ = 0;
  std::vector<std::shared_ptr<SessionSlot>> list_;
  bool stop_ = false, started_ = false;
  std::vector<std::thread> threads_;
  // When each render thread's frame last made progress (its start, or a tile), 0 while idle;
  // the slot's control is read for the tiles.
  struct Busy {
    std::atomic<std::uint64_t> since{0};
    std::atomic<FrameControl*> control{nullptr};
  };
  std::unique_ptr<Busy[]> busy_;  // made once, in start(), before any reader
  std::atomic<int> busy_count_{0};  // its entries in use (0 once stopped)
  std::shared_ptr<RetiredRenderers> retired_ = std::make_shared<RetiredRenderers>();
  std::unique_ptr<WorkQueue> encoders_;  // CPU JPEG: frame N encodes while N+1 renders
  // A diagnostic: with CUTAWAY_FRAME_TRACE=FILE in the environment, one line per frame rendered
  // and encoded on the device (render thread, session slot, frame, flags, then the steady-clock
  // microseconds of the command's receipt, the pick, render start and end, encode end and the
  // hand-off; scripts/frame-trace.py reads them). Off otherwise.
  struct TraceFile {
    void operator()(std::FILE* f) const { std::fclose(f); }
  };
  std::unique_ptr<std::FILE, TraceFile> trace_;
  std::mutex trace_mutex_;
  int encode_threads_ = 0;
};

// Microseconds of the steady clock (the frame headers' clock).
std::uint64_t steady_us();

}  // namespace cutaway::server
