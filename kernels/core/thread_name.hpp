// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <string>

#if defined(__linux__)
#include <pthread.h>
#endif

namespace cutaway {

// Names the calling thread (Linux keeps 15 characters) so that ps, top and the server's
// per-thread CPU metric tell its threads apart. Elsewhere it does nothing.
inline void set_thread_name(const std::string& name) {
#if defined(__linux__)
  pthread_setname_np(pthread_self(), name.substr(0, 15).c_str());
#else
  (void)name;
#endif
}

}  // namespace cutaway
