// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The server's memory figures and the release of the allocator's free pages
// (server/http/process_memory.hpp), measured against the kernel's own count of resident pages.
#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <vector>

#include "server/http/process_memory.hpp"

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define CUTAWAY_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define CUTAWAY_SANITIZED 1
#endif
#endif

namespace cutaway::server {
namespace {

// 64 MiB in 4 KiB blocks, all freed but every 256th: the free space lies between live blocks,
// so the heap's top cannot shrink and the allocator keeps the pages. The release gives them back:
// the resident memory the kernel counts falls by most of the 64 MiB, and the heap's own figures
// say which is in use and which is free.
TEST(ProcessMemory, TheAllocatorsFreePagesGoBackToTheSystem) {
#if !defined(__GLIBC__) || defined(CUTAWAY_SANITIZED)
  GTEST_SKIP() << "needs glibc's allocator (a sanitizer replaces it)";
#else
  constexpr std::size_t kBlock = 4096, kBlocks = 16384, kMiB = 1u << 20;
  const ProcessMemory start = process_memory();
  ASSERT_GT(start.resident, 0u);
  ASSERT_TRUE(start.has_heap);
  std::vector<char*> blocks(kBlocks);
  for (char*& b : blocks) {
    b = static_cast<char*>(std::malloc(kBlock));
    ASSERT_NE(b, nullptr);
    std::memset(b, 1, kBlock);  // resident
  }
  const ProcessMemory full = process_memory();
  EXPECT_GE(full.heap_in_use, start.heap_in_use + 60 * kMiB);
  for (std::size_t i = 0; i < kBlocks; ++i)
    if (i % 256 != 255) std::free(blocks[i]), blocks[i] = nullptr;
  const ProcessMemory freed = process_memory();
  EXPECT_LE(freed.heap_in_use + 60 * kMiB, full.heap_in_use);
  EXPECT_GE(freed.heap_free, 60 * kMiB);
  EXPECT_GE(freed.resident + 8 * kMiB, full.resident) << "the allocator kept the freed pages";
  const double seconds = release_free_heap();
  const ProcessMemory trimmed = process_memory();
  EXPECT_LE(trimmed.resident + 48 * kMiB, freed.resident)
      << "resident " << freed.resident / kMiB << " MiB before the release, " << trimmed.resident / kMiB << " after";
  EXPECT_LT(seconds, 1.0);
  for (char* b : blocks) std::free(b);
#endif
}

}  // namespace
}  // namespace cutaway::server
