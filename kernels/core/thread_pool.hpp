// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace cutaway {

// A fixed set of worker threads that run one parallel loop at a time. parallel_for blocks until
// every index is done; the calling thread works too. Not re-entrant: a task must not call
// parallel_for on the same pool.
class ThreadPool {
 public:
  // threads == 0: one per hardware thread.
  explicit ThreadPool(unsigned threads = 0);
  ~ThreadPool();
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  unsigned size() const { return unsigned(workers_.size()) + 1; }
  // Calls task(i) for i in [0, count), indices handed out dynamically. Rethrows the first
  // exception a task threw, after all workers stopped.
  void parallel_for(std::int64_t count, const std::function<void(std::int64_t)>& task);

  // A process-wide pool for loaders and preprocessing.
  static ThreadPool& shared();

 private:
  void worker_loop();
  void run_items();

  std::vector<std::thread> workers_;
  std::mutex mutex_;
  std::mutex call_mutex_;
  std::condition_variable wake_, done_;
  const std::function<void(std::int64_t)>* task_ = nullptr;
  std::int64_t count_ = 0;
  std::int64_t next_ = 0;
  unsigned busy_ = 0;
  std::uint64_t generation_ = 0;
  bool stop_ = false;
  std::exception_ptr error_;
};

}  // namespace cutaway
