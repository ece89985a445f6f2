// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>

namespace cutaway {

// One renderer's record of what a thing it keeps was built for (its tables, its device copy of
// the parts, of a volume): refresh() runs the build only when the key differs from the last
// successful build's. A build that throws leaves the slot unbuilt, so the next call builds again.
class KeyedSlot {
 public:
  template <class Build>
  bool refresh(std::uint64_t key, Build&& build) {
    if (key_ && *key_ == key) return false;
    key_.reset();
    build();
    key_ = key;
    return true;
  }
  bool built() const { return key_.has_value(); }

 private:
  std::optional<std::uint64_t> key_;
};

// Process-wide cache of state derived from a volume (its brick grid, its device copy): built once
// for a key and shared by every holder while any holder lives. Holders own; the cache does not.
template <class T>
class DerivedCache {
 public:
  std::shared_ptr<T> get(std::uint64_t key, const std::function<std::shared_ptr<T>()>& build) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = entries_.find(key);
    if (it != entries_.end())
      if (auto p = it->second.lock()) return p;
    // Building under the lock keeps two sessions from making two copies of one volume.
    auto p = build();
    entries_[key] = p;
    ++builds_;
    for (auto e = entries_.begin(); e != entries_.end();) e = e->second.expired() ? entries_.erase(e) : std::next(e);
    return p;
  }
  std::uint64_t builds() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return builds_;
  }

 private:
  mutable std::mutex mutex_;
  std::map<std::uint64_t, std::weak_ptr<T>> entries_;
  std::uint64_t builds_ = 0;
};

}  // namespace cutaway
