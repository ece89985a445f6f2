// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The process's memory as an operator sees it (resident pages, what a container's limit counts)
// and as the allocator holds it (in use by live objects; free but kept), and the release of the
// allocator's free pages to the system. Frames, sessions and volumes come and go on many threads;
// glibc's per-thread arenas keep what they freed, so resident memory steps up with the peaks and
// stays there although nothing leaks (the one-hour soak, docs/RELIABILITY.md). Linux and glibc;
// elsewhere the heap figures are absent and the release does nothing.

#include <cstdint>

namespace cutaway::server {

struct ProcessMemory {
  std::uint64_t resident = 0;     // bytes, /proc/self/statm (0 where it cannot be read)
  bool has_heap = false;          // the allocator reports itself (glibc 2.33 and later)
  std::uint64_t heap_in_use = 0;  // bytes of live allocations (small chunks and mapped blocks)
  std::uint64_t heap_free = 0;    // bytes the allocator holds free (its arenas' free chunks)
};

ProcessMemory process_memory();

// Returns the allocator's free pages to the system (glibc's malloc_trim over every arena); the
// seconds it took. Cheap (milliseconds for a heap of hundreds of MiB) but it holds each arena's
// lock in turn: the server calls it from a timer, every few seconds at most.
double release_free_heap();

}  // namespace cutaway::server
