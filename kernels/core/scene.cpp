// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/core/scene.hpp"

#include <cmath>

#include "kernels/core/error.hpp"

namespace cutaway {

void validate(const Scene& s) {
  if (!s.volume) throw InvalidArgument("scene.volume: no volume");
  if (s.width < 1 || s.width > 16384 || s.height < 1 || s.height > 16384)
    throw InvalidArgument("scene.size: width and height must be in [1, 16384]");
  for (int c = 0; c < 3; ++c)
    if (!(s.background[c] >= 0 && s.background[c] <= 1))
      throw InvalidArgument("scene.background: each channel in [0, 1]");
  validate(s.transfer_function);
  validate(s.camera);
  validate(s.quality);
}

}  // namespace cutaway
