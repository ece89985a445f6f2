// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "kernels/core/image.hpp"

namespace cutaway {

// Lossless PNG (RGB, 8 bits) of an image.
std::vector<std::uint8_t> encode_png(const Image& img);
// Baseline JPEG (RGB) with libjpeg-turbo; quality in [1, 100].
std::vector<std::uint8_t> encode_jpeg(const Image& img, int quality);
// Decodes a JPEG into RGBA (tests and tools); throws Error on corrupt data.
Image decode_jpeg(const std::vector<std::uint8_t>& bytes);
// Decodes a PNG written by encode_png (8-bit RGB or RGBA, no interlace); throws Error otherwise.
Image decode_png(const std::vector<std::uint8_t>& bytes);

// Writes PNG or JPEG by the file's extension (.png, .jpg, .jpeg); throws Error on I/O failure.
void write_image(const std::string& path, const Image& img, int jpeg_quality = 90);
Image read_png_file(const std::string& path);

}  // namespace cutaway
