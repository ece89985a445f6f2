// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include <csetjmp>
#include <cstdio>
// jpeglib.h needs FILE and size_t first.
#include <jpeglib.h>

#include <memory>

#include "kernels/core/error.hpp"
#include "server/encode/encode.hpp"

namespace cutaway {

namespace {

struct ErrorMgr {
  jpeg_error_mgr pub;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
};

void on_error(j_common_ptr cinfo) {
  auto* e = reinterpret_cast<ErrorMgr*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, e->message);
  std::longjmp(e->jump, 1);
}

}  // namespace

std::vector<std::uint8_t> encode_jpeg(const Image& img, int quality) {
  if (quality < 1 || quality > 100) throw InvalidArgument("jpeg quality must be in [1, 100]");
  jpeg_compress_struct c{};
  ErrorMgr err{};
  c.err = jpeg_std_error(&err.pub);
  err.pub.error_exit = on_error;
  unsigned char* mem = nullptr;
  unsigned long size = 0;
  std::vector<std::uint8_t> row(std::size_t(img.width) * 3);
  if (setjmp(err.jump)) {
    jpeg_destroy_compress(&c);
    std::free(mem);
    throw Error(std::string("JPEG encode: ") + err.message);
  }
  jpeg_create_compress(&c);
  jpeg_mem_dest(&c, &mem, &size);
  c.image_width = JDIMENSION(img.width);
  c.image_height = JDIMENSION(img.height);
  c.input_components = 3;
  c.in_color_space = JCS_RGB;
  jpeg_set_defaults(&c);
  jpeg_set_quality(&c, quality, TRUE);
  jpeg_start_compress(&c, TRUE);
  while (c.next_scanline < c.image_height) {
    const int y = int(c.next_scanline);
    for (int x = 0; x < img.width; ++x)
      for (int k = 0; k < 3; ++k) row[std::size_t(x) * 3 + k] = img.pixel(x, y)[k];
    JSAMPROW r = row.data();
    jpeg_write_scanlines(&c, &r, 1);
  }
  jpeg_finish_compress(&c);
  std::vector<std::uint8_t> out(mem, mem + size);
  jpeg_destroy_compress(&c);
  std::free(mem);
  return out;
}

Image decode_jpeg(const std::vector<std::uint8_t>& bytes) {
  jpeg_decompress_struct d{};
  ErrorMgr err{};
  d.err = jpeg_std_error(&err.pub);
  err.pub.error_exit = on_error;
  Image img;
  std::vector<std::uint8_t> row;
  if (setjmp(err.jump)) {
    jpeg_destroy_decompress(&d);
    throw Error(std::string("JPEG decode: ") + err.message);
  }
  jpeg_create_decompress(&d);
  jpeg_mem_src(&d, bytes.data(), static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&d, TRUE);
  d.out_color_space = JCS_RGB;
  jpeg_start_decompress(&d);
  if (d.output_width > 65536 || d.output_height > 65536) {
    jpeg_destroy_decompress(&d);
    throw Error("JPEG decode: image too large");
  }
  img = Image(int(d.output_width), int(d.output_height));
  row.resize(std::size_t(d.output_width) * 3);
  while (d.output_scanline < d.output_height) {
    const int y = int(d.output_scanline);
    JSAMPROW r = row.data();
    jpeg_read_scanlines(&d, &r, 1);
    for (int x = 0; x < img.width; ++x) {
      std::uint8_t* o = img.pixel(x, y);
      o[0] = row[std::size_t(x) * 3], o[1] = row[std::size_t(x) * 3 + 1], o[2] = row[std::size_t(x) * 3 + 2], o[3] = 255;
    }
  }
  jpeg_finish_decompress(&d);
  jpeg_destroy_decompress(&d);
  return img;
}

}  // namespace cutaway
