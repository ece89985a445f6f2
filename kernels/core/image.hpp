// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <cstdint>
#include <vector>

#include "kernels/core/hd.hpp"

namespace cutaway {

// One axis of bilinear resampling of n samples onto m (pixel centres aligned, clamped at the
// edges): destination index i reads source indices i0 and i1 with weight w on i1. Shared by
// resize_bilinear and the device's upscaling before JPEG encoding.
template <class R>
CUTAWAY_HD void bilinear_taps(int i, int n, int m, int& i0, int& i1, R& w) {
  R f = (R(i) + R(0.5)) * (R(n) / R(m)) - R(0.5);
  f = f < R(0) ? R(0) : (f > R(n - 1) ? R(n - 1) : f);
  i0 = int(f);
  i1 = i0 + 1 < n ? i0 + 1 : n - 1;
  w = f - R(i0);
}

// An 8-bit RGBA image, rows top to bottom.
struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgba;
  Image() = default;
  Image(int w, int h) : width(w), height(h), rgba(std::size_t(w) * h * 4, 0) {}
  std::uint8_t* pixel(int x, int y) { return &rgba[(std::size_t(y) * width + x) * 4]; }
  const std::uint8_t* pixel(int x, int y) const { return &rgba[(std::size_t(y) * width + x) * 4]; }
};

// A float RGB image in [0, 1] (the reference renderer's output before quantisation).
struct ImageF {
  int width = 0, height = 0;
  std::vector<float> rgb;
};

// Bilinear resize (pixel centres aligned), used to bring a reduced-resolution frame to size.
// Takes the source by value: at the same size it is handed back without a copy.
Image resize_bilinear(Image src, int width, int height);

// Error of an 8-bit image against a float reference of the same size, over RGB.
struct ImageError {
  double psnr_db;      // 20 log10(255 / rmse); capped at 99 for identical images
  double max_abs_err;  // in 8-bit levels
  double rmse;         // in 8-bit levels
};
ImageError compare(const Image& img, const ImageF& ref);
ImageError compare(const Image& img, const Image& ref);

}  // namespace cutaway
