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
  const double sx = double(src.width) / width, sy = double(src.height) / height;
  for (int y = 0; y < height; ++y) {
    const double fy = std::clamp((y + 0.5) * sy - 0.5, 0.0, double(src.height - 1));
    const int y0 = int(fy), y1 = std::min(y0 + 1, src.height - 1);
    const double wy = fy - y0;
    for (int x = 0; x < width; ++x) {
      const double fx = std::clamp((x + 0.5) * sx - 0.5, 0.0, double(src.width - 1));
      const int x0 = int(fx), x1 = std::min(x0 + 1, src.width - 1);
      const double wx = fx - x0;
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
