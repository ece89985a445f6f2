// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The raw + .dat descriptor of the seed papers' datasets:
//   ObjectFileName: head.raw
//   Resolution:     256 256 225
//   SliceThickness: 1 1 1
//   Format:         UCHAR | USHORT | CHAR | SHORT | FLOAT
// The raw file is little-endian, x fastest, no header. Geometry: identity direction, origin 0.
// The binary variant some collections use (three little-endian u16 dimensions followed by u16
// voxels in the .dat itself) is read too.

#include <cmath>
#include <map>

#include "kernels/io/io_util.hpp"

namespace cutaway {

namespace {
using io::fail;
using Kind = VolumeError::Kind;
}  // namespace

VolumePtr read_dat(const std::string& path, const ReadOptions& opts) {
  const std::uint64_t size = io::file_size(path);
  const std::string head = io::read_head(path, 1 << 16);
  if (head.find("ObjectFileName") == std::string::npos) {
    if (size < 6) fail(Kind::BadHeader, path, "neither a text .dat descriptor nor a binary .dat volume");
    const std::vector<std::byte> h = io::read_range(path, 0, 6);
    std::array<std::int64_t, 3> dims{};
    for (int i = 0; i < 3; ++i)
      dims[std::size_t(i)] = std::int64_t(std::uint8_t(h[std::size_t(2 * i)])) | (std::int64_t(std::uint8_t(h[std::size_t(2 * i + 1)])) << 8);
    const std::uint64_t bytes = io::checked_bytes(path, dims, 2, opts);
    if (bytes != size - 6)
      fail(Kind::BadHeader, path, "neither a text .dat descriptor nor a binary .dat volume (size does not match)");
    VolumeGeometry g;
    g.dims = dims;
    const std::vector<std::byte> data = io::read_range(path, 6, bytes, io::Report::Voxels);
    return io::decode_raw(path, data.data(), data.size(), io::RawType::U16, false, g, 1, 0, io::base_name(path), "");
  }
  std::map<std::string, std::string> f;
  std::size_t pos = 0;
  while (pos < head.size()) {
    const std::size_t nl = head.find('\n', pos);
    const std::string line = head.substr(pos, nl == std::string::npos ? std::string::npos : nl - pos);
    pos = nl == std::string::npos ? head.size() : nl + 1;
    const auto colon = line.find(':');
    if (colon == std::string::npos) continue;
    f[io::trim(line.substr(0, colon))] = io::trim(line.substr(colon + 1));
  }
  auto need = [&](const std::string& k) -> const std::string& {
    const auto it = f.find(k);
    if (it == f.end()) fail(Kind::BadHeader, path, "required field '" + k + "' missing");
    return it->second;
  };
  const std::array<std::int64_t, 3> dims = io::parse_dims(path, "Resolution", need("Resolution"), 3);
  const std::string fmt = io::lower(need("Format"));
  io::RawType type;
  if (fmt == "uchar") type = io::RawType::U8;
  else if (fmt == "char") type = io::RawType::I8;
  else if (fmt == "ushort") type = io::RawType::U16;
  else if (fmt == "short") type = io::RawType::I16;
  else if (fmt == "float") type = io::RawType::F32;
  else fail(Kind::Unsupported, path, "Format '" + fmt + "' is not supported (UCHAR, CHAR, USHORT, SHORT, FLOAT are)");
  const std::uint64_t bytes = io::checked_bytes(path, dims, io::raw_size(type), opts);
  VolumeGeometry g;
  g.dims = dims;
  if (f.count("SliceThickness")) {
    const std::vector<double> st = io::parse_numbers(path, "SliceThickness", f["SliceThickness"]);
    if (st.size() != 3) fail(Kind::BadHeader, path, "SliceThickness needs three numbers");
    for (int i = 0; i < 3; ++i) g.spacing[i] = st[i];
  }
  try {
    validate(g);
  } catch (const InvalidArgument& e) {
    fail(Kind::BadHeader, path, e.what());
  }
  const std::string raw = io::resolve_data_file(path, need("ObjectFileName"));
  const std::uint64_t raw_size = io::file_size(raw);
  if (raw_size != bytes)
    fail(raw_size < bytes ? Kind::Truncated : Kind::BadHeader, raw,
         "holds " + std::to_string(raw_size) + " bytes; the descriptor " + io::base_name(path) + " implies " + std::to_string(bytes));
  const std::vector<std::byte> data = io::read_range(raw, 0, bytes, io::Report::Voxels);
  return io::decode_raw(path, data.data(), data.size(), type, false, g, 1, 0, io::base_name(path), "");
}

}  // namespace cutaway
