// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// A small PNG writer and reader over zlib: output files and golden images need nothing more.

#include <zlib.h>

#include <cstring>
#include <fstream>

#include "kernels/core/error.hpp"
#include "server/encode/encode.hpp"

namespace cutaway {

namespace {

void put32(std::vector<std::uint8_t>& o, std::uint32_t v) {
  for (int s = 24; s >= 0; s -= 8) o.push_back(std::uint8_t(v >> s));
}

void chunk(std::vector<std::uint8_t>& o, const char* type, const std::uint8_t* data, std::size_t n) {
  put32(o, std::uint32_t(n));
  const std::size_t start = o.size();
  o.insert(o.end(), type, type + 4);
  if (n) o.insert(o.end(), data, data + n);
  put32(o, std::uint32_t(crc32(0, o.data() + start, uInt(n + 4))));
}

std::uint32_t get32(const std::uint8_t* p) {
  return (std::uint32_t(p[0]) << 24) | (std::uint32_t(p[1]) << 16) | (std::uint32_t(p[2]) << 8) | p[3];
}

int paeth(int a, int b, int c) {
  const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
  return pa <= pb && pa <= pc ? a : (pb <= pc ? b : c);
}

}  // namespace

std::vector<std::uint8_t> encode_png(const Image& img) {
  std::vector<std::uint8_t> raw;
  raw.reserve(std::size_t(img.width * 3 + 1) * img.height);
  for (int y = 0; y < img.height; ++y) {
    raw.push_back(1);  // "Sub" filter: smaller files for smooth renderings
    for (int x = 0; x < img.width; ++x)
      for (int c = 0; c < 3; ++c) {
        const int left = x ? img.pixel(x - 1, y)[c] : 0;
        raw.push_back(std::uint8_t(img.pixel(x, y)[c] - left));
      }
  }
  uLongf zn = compressBound(uLong(raw.size()));
  std::vector<std::uint8_t> z(zn);
  if (compress2(z.data(), &zn, raw.data(), uLong(raw.size()), 6) != Z_OK) throw Error("PNG: compression failed");
  std::vector<std::uint8_t> out = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::uint8_t ihdr[13];
  for (int i = 0; i < 4; ++i) ihdr[i] = std::uint8_t(std::uint32_t(img.width) >> (24 - 8 * i));
  for (int i = 0; i < 4; ++i) ihdr[4 + i] = std::uint8_t(std::uint32_t(img.height) >> (24 - 8 * i));
  ihdr[8] = 8, ihdr[9] = 2, ihdr[10] = 0, ihdr[11] = 0, ihdr[12] = 0;
  chunk(out, "IHDR", ihdr, 13);
  chunk(out, "IDAT", z.data(), zn);
  chunk(out, "IEND", nullptr, 0);
  return out;
}

Image decode_png(const std::vector<std::uint8_t>& b) {
  static const std::uint8_t sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (b.size() < 8 || std::memcmp(b.data(), sig, 8) != 0) throw Error("PNG: bad signature");
  std::size_t p = 8;
  int w = 0, h = 0, ct = 0;
  std::vector<std::uint8_t> idat;
  while (p + 12 <= b.size()) {
    const std::uint32_t n = get32(&b[p]);
    if (n > b.size() - p - 12) throw Error("PNG: truncated chunk");
    const char* type = reinterpret_cast<const char*>(&b[p + 4]);
    const std::uint8_t* d = &b[p + 8];
    if (!std::memcmp(type, "IHDR", 4)) {
      if (n < 13) throw Error("PNG: short IHDR");
      w = int(get32(d));
      h = int(get32(d + 4));
      ct = d[9];
      if (d[8] != 8 || (ct != 2 && ct != 6) || d[12] != 0) throw Error("PNG: only 8-bit RGB/RGBA, not interlaced");
      if (w <= 0 || h <= 0 || w > 65536 || h > 65536) throw Error("PNG: bad size");
    } else if (!std::memcmp(type, "IDAT", 4)) {
      idat.insert(idat.end(), d, d + n);
    } else if (!std::memcmp(type, "IEND", 4)) {
      break;
    }
    p += n + 12;
  }
  if (!w) throw Error("PNG: no IHDR");
  const int bpp = ct == 6 ? 4 : 3;
  const std::size_t stride = std::size_t(w) * bpp;
  std::vector<std::uint8_t> raw((stride + 1) * h);
  uLongf rn = uLongf(raw.size());
  if (uncompress(raw.data(), &rn, idat.data(), uLong(idat.size())) != Z_OK || rn != raw.size())
    throw Error("PNG: bad image data");
  Image img(w, h);
  std::vector<std::uint8_t> prev(stride, 0), cur(stride);
  for (int y = 0; y < h; ++y) {
    const std::uint8_t f = raw[y * (stride + 1)];
    const std::uint8_t* s = &raw[y * (stride + 1) + 1];
    for (std::size_t i = 0; i < stride; ++i) {
      const int a = i >= std::size_t(bpp) ? cur[i - bpp] : 0, up = prev[i], c = i >= std::size_t(bpp) ? prev[i - bpp] : 0;
      int v = s[i];
      switch (f) {
        case 0: break;
        case 1: v += a; break;
        case 2: v += up; break;
        case 3: v += (a + up) / 2; break;
        case 4: v += paeth(a, up, c); break;
        default: throw Error("PNG: bad filter");
      }
      cur[i] = std::uint8_t(v);
    }
    for (int x = 0; x < w; ++x) {
      std::uint8_t* o = img.pixel(x, y);
      o[0] = cur[x * bpp], o[1] = cur[x * bpp + 1], o[2] = cur[x * bpp + 2];
      o[3] = bpp == 4 ? cur[x * bpp + 3] : 255;
    }
    std::swap(prev, cur);
  }
  return img;
}

Image read_png_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(path + ": cannot open");
  std::vector<std::uint8_t> b((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  return decode_png(b);
}

void write_image(const std::string& path, const Image& img, int jpeg_quality) {
  auto ends = [&](const char* s) {
    const std::size_t n = std::strlen(s);
    return path.size() >= n && path.compare(path.size() - n, n, s) == 0;
  };
  const std::vector<std::uint8_t> bytes =
      (ends(".jpg") || ends(".jpeg") || ends(".JPG")) ? encode_jpeg(img, jpeg_quality) : encode_png(img);
  std::ofstream f(path, std::ios::binary);
  if (!f) throw Error(path + ": cannot write");
  f.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
  if (!f) throw Error(path + ": write failed");
}

}  // namespace cutaway
