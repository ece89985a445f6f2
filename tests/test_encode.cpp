// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include <gtest/gtest.h>

#include "kernels/core/error.hpp"
#include "server/encode/encode.hpp"

namespace cutaway {

Image gradient(int w, int h) {
  Image img(w, h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      std::uint8_t* p = img.pixel(x, y);
      p[0] = std::uint8_t(x * 255 / std::max(1, w - 1));
      p[1] = std::uint8_t(y * 255 / std::max(1, h - 1));
      p[2] = std::uint8_t((x + y) & 255);
      p[3] = 255;
    }
  return img;
}

TEST(Png, RoundTripIsExact) {
  const Image img = gradient(37, 19);
  const Image back = decode_png(encode_png(img));
  ASSERT_EQ(back.width, 37);
  ASSERT_EQ(back.height, 19);
  EXPECT_EQ(back.rgba, img.rgba);
  EXPECT_THROW(decode_png({1, 2, 3}), Error);
}

TEST(Jpeg, RoundTripIsClose) {
  const Image img = gradient(64, 48);
  const std::vector<std::uint8_t> j = encode_jpeg(img, 90);
  EXPECT_EQ(j[0], 0xFF);
  EXPECT_EQ(j[1], 0xD8);
  const Image back = decode_jpeg(j);
  EXPECT_GT(compare(back, img).psnr_db, 30);
  EXPECT_THROW(encode_jpeg(img, 0), InvalidArgument);
  std::vector<std::uint8_t> broken(j.begin(), j.begin() + 20);
  EXPECT_THROW(decode_jpeg(broken), Error);
}

}  // namespace cutaway
