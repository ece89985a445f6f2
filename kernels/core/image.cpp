// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/core/image.hpp"

#include <algorithm>
#include <cmath>

#include "kernels/core/error.hpp"

namespace cutaway {

Image resize_bilinear(Image src, int width, int height) {
  if (src.width == width && src.height == height) return src;  // moved, not copied
  Image dst(width, height);
  for (int y = 0; y < height; ++y) {
    int y0, y1;
    double wy;
    bilinear_taps(y, src.height, height, y0, y1, wy);
    for (int x = 0; x < width; ++x) {
      int x0, x1;
      double wx;
      bilinear_taps(x, src.width, width, x0, x1, wx);
      const std::uint8_t *a = src.pixel(x0, y0), *b = src.pixel(x1, y0), *c = src.pixel(x0, y1),
                         *d = src.pixel(x1, y1);
      std::uint8_t* o = dst.pixel(x, y);
      for (int k = 0; k < 4; ++k) {
        const double v = (a[k] * (1 - wx) + b[k] * wx) * (1 - wy) + (c[k] * (1 - wx) + d[k] * wx) * wy;
        o[k] = std::uint8_t(std::lround(v));
      }
    }
  }
  return dst;
}

namespace {
template <class Ref>
ImageError compare_impl(const Image& img, int rw, int rh, Ref ref) {
  if (img.width != rw || img.height != rh) throw InvalidArgument("compare: image sizes differ");
  double se = 0, mx = 0;
  const std::size_t n = std::size_t(rw) * rh;
  for (std::size_t i = 0; i < n; ++i)
    for (int c = 0; c < 3; ++c) {
      const double d = double(img.rgba[i * 4 + c]) - ref(i, c);
      se += d * d;
      mx = std::max(mx, std::fabs(d));
    }
  const double rmse = std::sqrt(se / double(n * 3));
  const double psnr = rmse > 0 ? std::min(99.0, 20 * std::log10(255.0 / rmse)) : 99.0;
  return {psnr, mx, rmse};
}
}  // namespace

ImageError compare(const Image& img, const ImageF& ref) {
  return compare_impl(img, ref.width, ref.height,
                      [&](std::size_t i, int c) { return 255.0 * ref.rgb[i * 3 + c]; });
}

ImageError compare(const Image& img, const Image& ref) {
  return compare_impl(img, ref.width, ref.height,
                      [&](std::size_t i, int c) { return double(ref.rgba[i * 4 + c]); });
}

}  // namespace cutaway
