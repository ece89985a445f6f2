// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// NRRD (.nrrd with attached data, .nhdr with a detached data file): raw, gzip and ASCII encodings,
// 2D and 3D images, any of the common 3D spaces converted to LPS.

#include <cmath>
#include <map>
#include <sstream>

#include "kernels/io/io_util.hpp"

namespace cutaway {

namespace {

using io::fail;
using Kind = VolumeError::Kind;

io::RawType nrrd_type(const std::string& path, const std::string& t) {
  static const std::map<std::string, io::RawType> m = {
      {"signed char", io::RawType::I8}, {"int8", io::RawType::I8}, {"int8_t", io::RawType::I8},
      {"uchar", io::RawType::U8}, {"unsigned char", io::RawType::U8}, {"uint8", io::RawType::U8},
      {"uint8_t", io::RawType::U8}, {"short", io::RawType::I16}, {"short int", io::RawType::I16},
      {"signed short", io::RawType::I16}, {"signed short int", io::RawType::I16},
      {"int16", io::RawType::I16}, {"int16_t", io::RawType::I16}, {"ushort", io::RawType::U16},
      {"unsigned short", io::RawType::U16}, {"unsigned short int", io::RawType::U16},
      {"uint16", io::RawType::U16}, {"uint16_t", io::RawType::U16}, {"int", io::RawType::I32},
      {"signed int", io::RawType::I32}, {"int32", io::RawType::I32}, {"int32_t", io::RawType::I32},
      {"uint", io::RawType::U32}, {"unsigned int", io::RawType::U32}, {"uint32", io::RawType::U32},
      {"uint32_t", io::RawType::U32}, {"longlong", io::RawType::I64}, {"long long", io::RawType::I64},
      {"long long int", io::RawType::I64}, {"signed long long", io::RawType::I64},
      {"signed long long int", io::RawType::I64}, {"int64", io::RawType::I64}, {"int64_t", io::RawType::I64},
      {"ulonglong", io::RawType::U64}, {"unsigned long long", io::RawType::U64},
      {"unsigned long long int", io::RawType::U64}, {"uint64", io::RawType::U64},
      {"uint64_t", io::RawType::U64}, {"float", io::RawType::F32}, {"double", io::RawType::F64}};
  const auto it = m.find(io::lower(t));
  if (it == m.end()) fail(Kind::Unsupported, path, "NRRD type '" + t + "' is not supported");
  return it->second;
}

// Sign flips that take a NRRD space to LPS.
Vec3d space_to_lps(const std::string& path, const std::string& space) {
  const std::string s = io::lower(space);
  if (s.empty() || s == "left-posterior-superior" || s == "lps" || s == "scanner-xyz" || s == "3d-right-handed")
    return {1, 1, 1};
  if (s == "right-anterior-superior" || s == "ras") return {-1, -1, 1};
  if (s == "left-anterior-superior" || s == "las") return {1, -1, 1};
  fail(Kind::Unsupported, path, "NRRD space '" + space + "' is not supported");
}

}  // namespace

VolumePtr read_nrrd(const std::string& path, const ReadOptions& opts) {
  const std::string head = io::read_head(path);
  if (head.compare(0, 7, "NRRD000") != 0) fail(Kind::BadHeader, path, "not a NRRD file (magic NRRD000x missing)");
  std::map<std::string, std::string> f;
  std::size_t pos = head.find('\n');
  std::size_t data_offset = std::string::npos;
  while (pos != std::string::npos && pos + 1 <= head.size()) {
    const std::size_t start = pos + 1;
    const std::size_t nl = head.find('\n', start);
    std::string line = head.substr(start, nl == std::string::npos ? std::string::npos : nl - start);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) {
      data_offset = nl == std::string::npos ? head.size() : nl + 1;
      break;
    }
    pos = nl;
    if (line[0] == '#' || line.find(":=") != std::string::npos) continue;
    const auto colon = line.find(": ");
    if (colon == std::string::npos) {
      if (nl == std::string::npos) break;  // detached header ends at end of file
      fail(Kind::BadHeader, path, "malformed header line '" + line.substr(0, 80) + "'");
    }
    f[io::lower(io::trim(line.substr(0, colon)))] = io::trim(line.substr(colon + 2));
  }
  auto need = [&](const std::string& k) -> const std::string& {
    const auto it = f.find(k);
    if (it == f.end()) fail(Kind::BadHeader, path, "required field '" + k + "' missing");
    return it->second;
  };
  const io::RawType type = nrrd_type(path, need("type"));
  const std::vector<double> dimv = io::parse_numbers(path, "dimension", need("dimension"));
  if (dimv.size() != 1 || (dimv[0] != 2 && dimv[0] != 3))
    fail(Kind::Unsupported, path, "only 2D and 3D NRRD images are supported");
  const int nd = int(dimv[0]);
  const std::array<std::int64_t, 3> dims = io::parse_dims(path, "sizes", need("sizes"), nd);
  const std::uint64_t bytes = io::checked_bytes(path, dims, io::raw_size(type), opts);

  VolumeGeometry g;
  g.dims = dims;
  const Vec3d flip = space_to_lps(path, f.count("space") ? f["space"] : "");
  if (f.count("space directions")) {
    // "(x,y,z) (x,y,z) (x,y,z)" or, in 2D, "(x,y) (x,y)"; "none" for non-spatial axes.
    std::istringstream in(f["space directions"]);
    std::string tok;
    int axis = 0;
    while (in >> tok && axis < nd) {
      if (tok == "none") fail(Kind::Unsupported, path, "non-spatial axes are not supported");
      const std::vector<double> v = io::parse_numbers(path, "space directions", tok);
      if (int(v.size()) != nd && v.size() != 3) fail(Kind::BadHeader, path, "space direction '" + tok + "' has the wrong length");
      Vec3d col{v[0], v[1], v.size() > 2 ? v[2] : 0.0};
      col = mul(col, flip);
      const double s = length(col);
      if (!(s > 0) || !std::isfinite(s)) fail(Kind::BadHeader, path, "space direction of zero length");
      g.spacing[axis] = s;
      for (int r = 0; r < 3; ++r) g.direction.m[r][axis] = col[r] / s;
      ++axis;
    }
    if (axis != nd) fail(Kind::BadHeader, path, "'space directions' lists " + std::to_string(axis) + " axes");
  } else if (f.count("spacings")) {
    const std::vector<double> sp = io::parse_numbers(path, "spacings", f["spacings"]);
    for (int i = 0; i < nd && i < int(sp.size()); ++i)
      if (std::isfinite(sp[i]) && sp[i] > 0) g.spacing[i] = sp[i];
  }
  if (f.count("space origin")) {
    const std::vector<double> o = io::parse_numbers(path, "space origin", f["space origin"]);
    if (int(o.size()) != nd && o.size() != 3) fail(Kind::BadHeader, path, "'space origin' has the wrong length");
    g.origin = mul(Vec3d{o[0], o[1], o.size() > 2 ? o[2] : 0.0}, flip);
  }
  try {
    validate(g);
  } catch (const InvalidArgument& e) {
    fail(Kind::BadHeader, path, e.what());
  }

  const std::string enc = io::lower(need("encoding"));
  io::Encoding e;
  if (enc == "raw") e = io::Encoding::Raw;
  else if (enc == "gzip" || enc == "gz") e = io::Encoding::Gzip;
  else if (enc == "ascii" || enc == "text" || enc == "txt") e = io::Encoding::Ascii;
  else fail(Kind::Unsupported, path, "NRRD encoding '" + enc + "' is not supported (raw, gzip and ascii are)");
  const bool big = f.count("endian") && io::lower(f["endian"]) == "big";

  std::string data_path = path;
  std::uint64_t offset = 0;
  bool from_end = false;
  std::string data_file = f.count("data file") ? f["data file"] : (f.count("datafile") ? f["datafile"] : "");
  if (!data_file.empty()) {
    if (data_file.rfind("LIST", 0) == 0 || data_file.find('%') != std::string::npos || data_file.find(' ') != std::string::npos)
      fail(Kind::Unsupported, path, "multi-file NRRD data is not supported");
    data_path = io::resolve_data_file(path, data_file);
  } else {
    if (data_offset == std::string::npos) fail(Kind::Truncated, path, "header has no end (blank line) and no data file");
    offset = data_offset;
  }
  if (f.count("line skip")) {
    const std::vector<double> ls = io::parse_numbers(path, "line skip", f["line skip"]);
    // At most as many lines as the 16 MiB looked at can hold (a count past int's range was
    // converted: undefined behaviour, found by fuzz_nrrd).
    if (ls.size() != 1 || !(ls[0] >= 0) || ls[0] > double(1 << 24) || ls[0] != std::floor(ls[0]))
      fail(Kind::BadHeader, path, "bad 'line skip' (a count of lines, 0 to 16777216)");
    if (ls[0] > 0) {
      const std::string text = io::read_head(data_path, std::size_t(1) << 24);
      std::size_t p = std::size_t(offset);
      for (int i = 0; i < int(ls[0]); ++i) {
        p = text.find('\n', p);
        if (p == std::string::npos) fail(Kind::Truncated, data_path, "file ends inside the skipped lines");
        ++p;
      }
      offset = p;
    }
  }
  if (f.count("byte skip")) {
    const std::vector<double> bs = io::parse_numbers(path, "byte skip", f["byte skip"]);
    if (bs.size() == 1 && bs[0] == -1) from_end = true;
    else if (bs.size() == 1 && bs[0] >= 0 && bs[0] < 1e15) offset += std::uint64_t(bs[0]);
    else fail(Kind::BadHeader, path, "bad 'byte skip'");
  }
  const std::vector<std::byte> data = io::read_payload(data_path, offset, from_end, e, bytes, type);
  return io::decode_raw(path, data.data(), data.size(), type, big && e != io::Encoding::Ascii, g, 1, 0, io::base_name(path), "");
}

}  // namespace cutaway
