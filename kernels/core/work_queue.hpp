// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "kernels/core/thread_name.hpp"

namespace cutaway {

// Worker threads that run submitted tasks in arrival order (first come, first started). The
// destructor runs what is queued, then joins. Tasks must not throw (they are noexcept
// boundaries: catch inside).
class WorkQueue {
 public:
  // Threads are named name0, name1, ... where a name is given.
  explicit WorkQueue(unsigned threads, const std::string& name = {}) {
    if (threads == 0) threads = 1;
    for (unsigned i = 0; i < threads; ++i)
      workers_.emplace_back([this, name, i] {
        if (!name.empty()) set_thread_name(name + std::to_string(i));
        loop();
      });
  }
  ~WorkQueue() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      stop_ = true;
    }
    wake_.notify_all();
    for (auto& t : workers_) t.join();
  }
  WorkQueue(const WorkQueue&) = delete;
  WorkQueue& operator=(const WorkQueue&) = delete;

  void submit(std::function<void()> task) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      tasks_.push_back(std::move(task));
    }
    wake_.notify_one();
  }

 private:
  void loop() {
    for (;;) {
      std::function<void()> task;
      {
        std::unique_lock<std::mutex> lock(mutex_);
        wake_.wait(lock, [this] { return stop_ || !tasks_.empty(); });
        if (tasks_.empty()) return;  // stopping, and nothing left
        task = std::move(tasks_.front());
        tasks_.pop_front();
      }
      task();
    }
  }

  std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<std::function<void()>> tasks_;
  bool stop_ = false;
  std::vector<std::thread> workers_;
};

}  // namespace cutaway
