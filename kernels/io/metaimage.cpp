// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// MetaImage (.mha with local data, .mhd with a separate file), raw or zlib-compressed. MetaImage
// geometry is LPS already (ITK's convention); TransformMatrix row i is the direction of axis i.

#include <cmath>
#include <map>

#include "kernels/io/io_util.hpp"

namespace cutaway {

namespace {

using io::fail;
using Kind = VolumeError::Kind;

io::RawType meta_type(const std::string& path, const std::string& t) {
  static const std::map<std::string, io::RawType> m = {
      {"MET_CHAR", io::RawType::I8},      {"MET_UCHAR", io::RawType::U8},
      {"MET_SHORT", io::RawType::I16},    {"MET_USHORT", io::RawType::U16},
      {"MET_INT", io::RawType::I32},      {"MET_UINT", io::RawType::U32},
      {"MET_LONG", io::RawType::I32},     {"MET_ULONG", io::RawType::U32},
      {"MET_LONG_LONG", io::RawType::I64}, {"MET_ULONG_LONG", io::RawType::U64},
      {"MET_FLOAT", io::RawType::F32},    {"MET_DOUBLE", io::RawType::F64}};
  const auto it = m.find(t);
  if (it == m.end()) fail(Kind::Unsupported, path, "MetaImage ElementType '" + t + "' is not supported");
  return it->second;
}

bool truthy(const std::string& v) {
  const std::string l = io::lower(v);
  return l == "true" || l == "1" || l == "yes";
}

}  // namespace

VolumePtr read_metaimage(const std::string& path, const ReadOptions& opts) {
  const std::string head = io::read_head(path);
  std::map<std::string, std::string> f;
  std::size_t pos = 0, data_offset = std::string::npos;
  while (pos < head.size()) {
    const std::size_t nl = head.find('\n', pos);
    std::string line = head.substr(pos, nl == std::string::npos ? std::string::npos : nl - pos);
    const std::size_t next = nl == std::string::npos ? head.size() : nl + 1;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    pos = next;
    if (io::trim(line).empty()) continue;
    const auto eq = line.find('=');
    if (eq == std::string::npos) fail(Kind::BadHeader, path, "malformed header line '" + line.substr(0, 80) + "'");
    const std::string key = io::trim(line.substr(0, eq));
    f[key] = io::trim(line.substr(eq + 1));
    if (key == "ElementDataFile") {
      data_offset = next;
      break;
    }
  }
  if (!f.count("ElementDataFile")) fail(Kind::BadHeader, path, "not a MetaImage header (no ElementDataFile)");
  auto need = [&](const std::string& k) -> const std::string& {
    const auto it = f.find(k);
    if (it == f.end()) fail(Kind::BadHeader, path, "required field '" + k + "' missing");
    return it->second;
  };
  const std::vector<double> ndv = io::parse_numbers(path, "NDims", need("NDims"));
  if (ndv.size() != 1 || (ndv[0] != 2 && ndv[0] != 3)) fail(Kind::Unsupported, path, "only 2D and 3D MetaImages are supported");
  const int nd = int(ndv[0]);
  if (f.count("ElementNumberOfChannels") && io::trim(f["ElementNumberOfChannels"]) != "1")
    fail(Kind::Unsupported, path, "multi-channel MetaImages are not supported");
  const io::RawType type = meta_type(path, need("ElementType"));
  const std::array<std::int64_t, 3> dims = io::parse_dims(path, "DimSize", need("DimSize"), nd);
  const std::uint64_t bytes = io::checked_bytes(path, dims, io::raw_size(type), opts);

  VolumeGeometry g;
  g.dims = dims;
  const std::string sp_key = f.count("ElementSpacing") ? "ElementSpacing" : (f.count("ElementSize") ? "ElementSize" : "");
  if (!sp_key.empty()) {
    const std::vector<double> sp = io::parse_numbers(path, sp_key, f[sp_key]);
    if (int(sp.size()) < nd) fail(Kind::BadHeader, path, sp_key + " has too few entries");
    for (int i = 0; i < nd; ++i) g.spacing[i] = std::fabs(sp[i]);
  }
  for (const char* k : {"Offset", "Origin", "Position"})
    if (f.count(k)) {
      const std::vector<double> o = io::parse_numbers(path, k, f[k]);
      if (int(o.size()) < nd) fail(Kind::BadHeader, path, std::string(k) + " has too few entries");
      for (int i = 0; i < nd; ++i) g.origin[i] = o[i];
      break;
    }
  for (const char* k : {"TransformMatrix", "Rotation", "Orientation"})
    if (f.count(k)) {
      const std::vector<double> m = io::parse_numbers(path, k, f[k]);
      if (int(m.size()) != nd * nd) fail(Kind::BadHeader, path, std::string(k) + " needs " + std::to_string(nd * nd) + " entries");
      for (int axis = 0; axis < nd; ++axis)
        for (int r = 0; r < nd; ++r) g.direction.m[r][axis] = m[std::size_t(axis * nd + r)];
      break;
    }
  try {
    validate(g);
  } catch (const InvalidArgument& e) {
    fail(Kind::BadHeader, path, e.what());
  }
  const bool big = (f.count("BinaryDataByteOrderMSB") && truthy(f["BinaryDataByteOrderMSB"])) ||
                   (f.count("ElementByteOrderMSB") && truthy(f["ElementByteOrderMSB"]));
  const bool compressed = f.count("CompressedData") && truthy(f["CompressedData"]);
  const std::string file = f["ElementDataFile"];
  std::string data_path = path;
  std::uint64_t offset = data_offset;
  bool from_end = false;
  if (file != "LOCAL" && file != "Local" && file != "local") {
    if (file.rfind("LIST", 0) == 0 || file.find('%') != std::string::npos || file.find(' ') != std::string::npos)
      fail(Kind::Unsupported, path, "multi-file MetaImage data is not supported");
    data_path = io::resolve_data_file(path, file);
    offset = 0;
    if (f.count("HeaderSize")) {
      const std::vector<double> hs = io::parse_numbers(path, "HeaderSize", f["HeaderSize"]);
      if (hs.size() == 1 && hs[0] == -1) from_end = true;
      else if (hs.size() == 1 && hs[0] >= 0 && hs[0] < 1e15) offset = std::uint64_t(hs[0]);
      else fail(Kind::BadHeader, path, "bad HeaderSize");
    }
  }
  const std::vector<std::byte> data =
      io::read_payload(data_path, offset, from_end, compressed ? io::Encoding::Gzip : io::Encoding::Raw, bytes, type);
  return io::decode_raw(path, data.data(), data.size(), type, big, g, 1, 0, io::base_name(path), "");
}

}  // namespace cutaway
