// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Helpers the readers share: bounded file access, decompression, raw decoding, text fields.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <sys/stat.h>

#include "kernels/core/error.hpp"
#include "kernels/core/volume.hpp"
#include "kernels/io/volume_io.hpp"

namespace cutaway::io {

enum class RawType { I8, U8, I16, U16, I32, U32, I64, U64, F32, F64 };
std::size_t raw_size(RawType t);

[[noreturn]] void fail(VolumeError::Kind k, const std::string& path, const std::string& what);

std::uint64_t file_size(const std::string& path);  // NotFound if missing
// The stamp of an open file (fstat's), for ReadSources.
FileStamp stamp_of(const std::string& path, const struct stat& st);
// Reads [offset, offset + n) of a file; Truncated if the file is shorter, or shrinks while it is
// read. Report::Voxels: the read is of the volume's data and goes to ReadProgress (a header's read
// must not, or its few bytes would report the whole read done).
enum class Report { No, Voxels };
std::vector<std::byte> read_range(const std::string& path, std::uint64_t offset, std::uint64_t n,
                                  Report report = Report::No);
// Inflates a zlib or gzip stream into exactly `expected` bytes; Truncated or BadData otherwise.
std::vector<std::byte> inflate_exact(const std::string& path, const std::byte* src, std::size_t n,
                                     std::uint64_t expected);

// Dimensions from a header field holding `nd` (1 to 3) whole numbers in [1, kMaxDim]; missing
// trailing axes are 1. BadHeader naming the field otherwise.
std::array<std::int64_t, 3> parse_dims(const std::string& path, const std::string& field, const std::string& text, int nd);

// The refusal of a volume of `bytes` over the limit `max_bytes` (the server's memory budget), in
// MiB as every budget refusal is worded.
std::string too_large_text(std::uint64_t bytes, std::uint64_t max_bytes);

// dims product times element size, checked against overflow and opts.max_bytes.
std::uint64_t checked_bytes(const std::string& path, const std::array<std::int64_t, 3>& dims,
                            std::size_t elem, const ReadOptions& opts);

// Decodes raw voxels (x fastest) into a volume, applying value = slope * raw + inter. Integer data
// stays integer where the scaled range fits i16/u16 exactly; otherwise it becomes f32.
VolumePtr decode_raw(const std::string& path, const std::byte* src, std::size_t n, RawType type,
                     bool big_endian, const VolumeGeometry& g, double slope, double inter,
                     const std::string& name, const std::string& units);

std::string trim(const std::string& s);
std::string lower(std::string s);
std::vector<double> parse_numbers(const std::string& path, const std::string& field, const std::string& s);
std::string directory_of(const std::string& path);
std::string base_name(const std::string& path);
bool ends_with(const std::string& s, const std::string& suffix);

}  // namespace cutaway::io

namespace cutaway::io {

enum class Encoding { Raw, Gzip, Ascii };

// Loads `expected` bytes of voxels of `type` stored at `offset` in `path` (or, with from_end, the
// last bytes of the file), decoding gzip/zlib or ASCII numbers. ASCII output is little-endian.
std::vector<std::byte> read_payload(const std::string& path, std::uint64_t offset, bool from_end,
                                    Encoding enc, std::uint64_t expected, RawType type);

// The first up to `limit` bytes of a file as text (headers).
std::string read_head(const std::string& path, std::size_t limit = 1 << 20);

// The relative path `rel` under the folder `dir`, with ".", ".." and links resolved, or nothing
// where it is absolute or lands outside `dir` (`dir` itself counts as inside). The one
// containment check of data directories, data files and the web client's folder.
std::optional<std::string> path_within(const std::string& dir, const std::string& rel);

// The data file a header names (`name`, relative to the header's folder and inside it); a
// BadHeader VolumeError otherwise.
std::string resolve_data_file(const std::string& header, const std::string& name);

}  // namespace cutaway::io
