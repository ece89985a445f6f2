// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/http/process_memory.hpp"

#include <unistd.h>

#include <chrono>
#include <fstream>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

namespace cutaway::server {

ProcessMemory process_memory() {
  ProcessMemory m;
  std::ifstream statm("/proc/self/statm");
  std::uint64_t size = 0, resident = 0;
  if (statm >> size >> resident) m.resident = resident * std::uint64_t(sysconf(_SC_PAGESIZE));
#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 33))
  const struct mallinfo2 mi = mallinfo2();
  m.has_heap = true;
  m.heap_in_use = mi.uordblks + mi.hblkhd;
  m.heap_free = mi.fordblks;
#endif
  return m;
}

double release_free_heap() {
  const auto t0 = std::chrono::steady_clock::now();
#if defined(__GLIBC__)
  malloc_trim(0);
#endif
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace cutaway::server
