// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// NIfTI-1 and NIfTI-2 (single file .nii / .nii.gz, or a .hdr/.img pair). Geometry follows the
// standard: sform when sform_code > 0, else qform when qform_code > 0, else pixdim alone; the
// result is converted from NIfTI's RAS to LPS.

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>

#include <cmath>
#include <cstring>

#include "kernels/io/io_util.hpp"

namespace cutaway {

namespace {

using io::fail;
using Kind = VolumeError::Kind;

struct GzFile {
  gzFile f = nullptr;
  // Opened as a descriptor first, so that the stamp recorded is of the file read.
  explicit GzFile(const std::string& path) {
    const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) return;
    struct stat st {};
    if (::fstat(fd, &st) == 0 && S_ISREG(st.st_mode)) ReadSources::opened(io::stamp_of(path, st));
    f = gzdopen(fd, "rb");
    if (!f) ::close(fd);
  }
  ~GzFile() {
    if (f) gzclose(f);
  }
  GzFile(const GzFile&) = delete;
  GzFile& operator=(const GzFile&) = delete;
  // Reads up to n bytes; returns how many were read. BadData on a corrupt stream.
  // `progress`: report to ReadProgress (the voxels' read, not the header's or the tail's).
  std::uint64_t read(const std::string& path, void* dst, std::uint64_t n, bool progress = false) {
    std::uint64_t got = 0;
    auto* p = static_cast<char*>(dst);
    while (got < n) {
      const unsigned want = unsigned(std::min<std::uint64_t>(n - got, 1u << 20));  // progress per MiB
      const int r = gzread(f, p + got, want);
      if (r < 0) {
        int err = 0;
        const char* msg = gzerror(f, &err);
        // Z_BUF_ERROR: the stream stopped before its end (a cut-off file, or one that shrank
        // while it was read); anything else is corrupt data.
        if (err == Z_BUF_ERROR)
          fail(Kind::Truncated, path, std::string("compressed data ends early (") + (msg ? msg : "zlib") + ")");
        fail(Kind::BadData, path, std::string("corrupt compressed data (") + (msg ? msg : "zlib") + ")");
      }
      if (r == 0) break;
      got += std::uint64_t(r);
      if (progress) ReadProgress::streamed(got, n);
    }
    return got;
  }
};

template <class T>
T get(const unsigned char* h, std::size_t off, bool swap) {
  unsigned char b[sizeof(T)];
  std::memcpy(b, h + off, sizeof(T));
  if (swap) std::reverse(b, b + sizeof(T));
  T v;
  std::memcpy(&v, b, sizeof(T));
  return v;
}

struct Header {
  int version = 1;
  bool swap = false;
  std::int64_t dim[8]{};
  double pixdim[8]{};
  int datatype = 0;
  double vox_offset = 0;
  double slope = 1, inter = 0;
  int qform_code = 0, sform_code = 0;
  double quatern[3]{}, qoffset[3]{};
  double srow[3][4]{};
  int xyzt_units = 0;
  int intent = 0;     // intent_code: 1002 (NIFTI_INTENT_LABEL) marks a label map
  bool pair = false;  // "ni1"/"ni2": voxels in a separate .img
};

Header parse_header(const std::string& path, const unsigned char* h, std::size_t n) {
  Header r;
  if (n < 348) fail(Kind::Truncated, path, "shorter than a NIfTI header (348 bytes)");
  std::int32_t sz;
  std::memcpy(&sz, h, 4);
  const std::int32_t sz_swapped = get<std::int32_t>(h, 0, true);
  if (sz == 348 || sz_swapped == 348) {
    r.swap = sz != 348;
    if (std::memcmp(h + 344, "n+1", 4) != 0 && std::memcmp(h + 344, "ni1", 4) != 0)
      fail(Kind::BadHeader, path, "NIfTI-1 magic missing (ANALYZE 7.5 is not supported)");
    r.pair = h[345] == 'i';
    for (int i = 0; i < 8; ++i) r.dim[i] = get<std::int16_t>(h, 40 + 2 * i, r.swap);
    r.intent = get<std::int16_t>(h, 68, r.swap);
    r.datatype = get<std::int16_t>(h, 70, r.swap);
    for (int i = 0; i < 8; ++i) r.pixdim[i] = get<float>(h, 76 + 4 * i, r.swap);
    r.vox_offset = get<float>(h, 108, r.swap);
    r.slope = get<float>(h, 112, r.swap);
    r.inter = get<float>(h, 116, r.swap);
    r.xyzt_units = h[123];
    r.qform_code = get<std::int16_t>(h, 252, r.swap);
    r.sform_code = get<std::int16_t>(h, 254, r.swap);
    for (int i = 0; i < 3; ++i) r.quatern[i] = get<float>(h, 256 + 4 * i, r.swap);
    for (int i = 0; i < 3; ++i) r.qoffset[i] = get<float>(h, 268 + 4 * i, r.swap);
    for (int row = 0; row < 3; ++row)
      for (int c = 0; c < 4; ++c) r.srow[row][c] = get<float>(h, 280 + 16 * row + 4 * c, r.swap);
    return r;
  }
  if (sz == 540 || sz_swapped == 540) {
    if (n < 540) fail(Kind::Truncated, path, "shorter than a NIfTI-2 header (540 bytes)");
    r.version = 2;
    r.swap = sz != 540;
    if (std::memcmp(h + 4, "n+2", 4) != 0 && std::memcmp(h + 4, "ni2", 4) != 0)
      fail(Kind::BadHeader, path, "NIfTI-2 magic missing");
    r.pair = h[5] == 'i';
    r.datatype = get<std::int16_t>(h, 12, r.swap);
    for (int i = 0; i < 8; ++i) r.dim[i] = get<std::int64_t>(h, 16 + 8 * i, r.swap);
    for (int i = 0; i < 8; ++i) r.pixdim[i] = get<double>(h, 104 + 8 * i, r.swap);
    r.vox_offset = double(get<std::int64_t>(h, 168, r.swap));
    r.slope = get<double>(h, 176, r.swap);
    r.inter = get<double>(h, 184, r.swap);
    r.qform_code = get<std::int32_t>(h, 344, r.swap);
    r.sform_code = get<std::int32_t>(h, 348, r.swap);
    for (int i = 0; i < 3; ++i) r.quatern[i] = get<double>(h, 352 + 8 * i, r.swap);
    for (int i = 0; i < 3; ++i) r.qoffset[i] = get<double>(h, 376 + 8 * i, r.swap);
    for (int row = 0; row < 3; ++row)
      for (int c = 0; c < 4; ++c) r.srow[row][c] = get<double>(h, 400 + 32 * row + 8 * c, r.swap);
    r.xyzt_units = get<std::int32_t>(h, 500, r.swap);
    r.intent = get<std::int32_t>(h, 504, r.swap);
    return r;
  }
  fail(Kind::BadHeader, path, "not a NIfTI file (sizeof_hdr is neither 348 nor 540)");
}

io::RawType raw_type(const std::string& path, int datatype) {
  switch (datatype) {
    case 2: return io::RawType::U8;
    case 4: return io::RawType::I16;
    case 8: return io::RawType::I32;
    case 16: return io::RawType::F32;
    case 64: return io::RawType::F64;
    case 256: return io::RawType::I8;
    case 512: return io::RawType::U16;
    case 768: return io::RawType::U32;
    case 1024: return io::RawType::I64;
    case 1280: return io::RawType::U64;
    default: break;
  }
  fail(Kind::Unsupported, path, "NIfTI datatype " + std::to_string(datatype) + " is not supported (complex and RGB are not)");
}

bool finite_all(const double* p, int n) {
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(p[i])) return false;
  return true;
}

VolumeGeometry geometry(const std::string& path, const Header& h, const std::array<std::int64_t, 3>& dims) {
  double unit = 1;  // to mm
  switch (h.xyzt_units & 7) {
    case 1: unit = 1000; break;
    case 3: unit = 0.001; break;
    default: break;
  }
  double px[3];
  for (int i = 0; i < 3; ++i) {
    px[i] = std::fabs(h.pixdim[i + 1]);
    if (!(px[i] > 0) || !std::isfinite(px[i])) px[i] = 1;
  }
  Mat3d lin = Mat3d::identity();
  Vec3d off{0, 0, 0};
  bool have = false;
  if (h.sform_code > 0 && finite_all(&h.srow[0][0], 12)) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) lin.m[r][c] = h.srow[r][c];
      off[r] = h.srow[r][3];
    }
    have = std::fabs(determinant(lin)) > 1e-12;
  }
  if (!have && h.qform_code > 0 && finite_all(h.quatern, 3) && finite_all(h.qoffset, 3)) {
    const double b = h.quatern[0], c = h.quatern[1], d = h.quatern[2];
    const double a = std::sqrt(std::max(0.0, 1.0 - (b * b + c * c + d * d)));
    const double qfac = h.pixdim[0] < 0 ? -1 : 1;
    const double R[3][3] = {{a * a + b * b - c * c - d * d, 2 * (b * c - a * d), 2 * (b * d + a * c)},
                            {2 * (b * c + a * d), a * a + c * c - b * b - d * d, 2 * (c * d - a * b)},
                            {2 * (b * d - a * c), 2 * (c * d + a * b), a * a + d * d - c * c - b * b}};
    const double s[3] = {px[0], px[1], px[2] * qfac};
    for (int r = 0; r < 3; ++r) {
      for (int k = 0; k < 3; ++k) lin.m[r][k] = R[r][k] * s[k];
      off[r] = h.qoffset[r];
    }
    have = true;
  }
  if (!have) {
    lin = Mat3d::identity();
    for (int i = 0; i < 3; ++i) lin.m[i][i] = px[i];
    off = {0, 0, 0};
  }
  VolumeGeometry g;
  g.dims = dims;
  for (int r = 0; r < 3; ++r) {
    const double flip = r < 2 ? -1.0 : 1.0;  // RAS -> LPS
    for (int c = 0; c < 3; ++c) lin.m[r][c] *= flip * unit;
    off[r] *= flip * unit;
  }
  for (int c = 0; c < 3; ++c) {
    const Vec3d col = lin.column(c);
    const double s = length(col);
    if (!(s > 0) || !std::isfinite(s)) fail(Kind::BadHeader, path, "degenerate voxel-to-patient transform");
    g.spacing[c] = s;
    for (int r = 0; r < 3; ++r) g.direction.m[r][c] = col[r] / s;
  }
  g.origin = off;
  try {
    validate(g);
  } catch (const InvalidArgument& e) {
    fail(Kind::BadHeader, path, e.what());
  }
  return g;
}

}  // namespace

bool nifti_is_label_map(const std::string& path) {
  try {
    unsigned char hdr[540]{};
    GzFile f(path);
    if (!f.f) return false;
    const std::uint64_t got = f.read(path, hdr, sizeof hdr);
    return parse_header(path, hdr, std::size_t(got)).intent == 1002;
  } catch (const std::exception&) {
    return false;  // not a NIfTI file that reads: the open will say why
  }
}

VolumePtr read_nifti(const std::string& path, const ReadOptions& opts) {
  io::file_size(path);  // NotFound before zlib's vaguer errors
  unsigned char hdr[540]{};
  std::uint64_t got = 0;
  {
    GzFile f(path);
    if (!f.f) fail(Kind::Io, path, "cannot open");
    got = f.read(path, hdr, sizeof hdr);
  }
  const Header h = parse_header(path, hdr, std::size_t(got));
  if (h.dim[0] < 1 || h.dim[0] > 7) fail(Kind::BadHeader, path, "dim[0] = " + std::to_string(h.dim[0]) + " outside [1, 7]");
  std::array<std::int64_t, 3> dims{1, 1, 1};
  for (int i = 0; i < 3 && i < h.dim[0]; ++i) dims[std::size_t(i)] = h.dim[i + 1];
  // Higher dimensions (time, components) must be 1 or are skipped: the first 3D volume is read.
  for (int i = 4; i <= h.dim[0]; ++i)
    if (h.dim[i] < 1) fail(Kind::BadHeader, path, "dim[" + std::to_string(i) + "] < 1");
  const io::RawType type = raw_type(path, h.datatype);
  const std::uint64_t bytes = io::checked_bytes(path, dims, io::raw_size(type), opts);

  std::string data_path = path;
  std::uint64_t offset = 0;
  if (h.pair) {
    const std::string stem = io::ends_with(path, ".hdr.gz") ? path.substr(0, path.size() - 7)
                             : io::ends_with(path, ".hdr") ? path.substr(0, path.size() - 4) : path;
    data_path = stem + ".img";
    if (io::ends_with(path, ".gz")) data_path += ".gz";
  } else {
    const double minimum = h.version == 1 ? 348 : 540;
    if (!(h.vox_offset >= minimum && h.vox_offset < 1e12))
      fail(Kind::BadHeader, path, "vox_offset " + std::to_string(h.vox_offset) + " is before the end of the header");
    offset = std::uint64_t(h.vox_offset);
  }
  bool gz = false;
  {
    // An uncompressed file must hold the voxels before we allocate for them.
    const std::vector<std::byte> magic = io::read_range(data_path, 0, std::min<std::uint64_t>(2, io::file_size(data_path)));
    gz = magic.size() == 2 && magic[0] == std::byte(0x1f) && magic[1] == std::byte(0x8b);
    const std::uint64_t size = io::file_size(data_path);
    if (!gz && (offset > size || bytes > size - offset))
      fail(Kind::Truncated, data_path, "file holds " + std::to_string(size) + " bytes, needs " + std::to_string(offset + bytes));
  }
  std::vector<std::byte> buf(bytes);
  {
    GzFile f(data_path);
    if (!f.f) fail(Kind::NotFound, data_path, "cannot open the voxel file");
    if (offset > 0) {
      if (gzseek(f.f, z_off_t(offset), SEEK_SET) < 0) fail(Kind::Truncated, data_path, "file ends before vox_offset");
    }
    const std::uint64_t n = f.read(data_path, buf.data(), bytes, true);
    if (n < bytes)
      fail(Kind::Truncated, data_path,
           std::string(gz ? "" : "the file shrank while it was read: ") + "voxel data holds " + std::to_string(n) +
               " bytes, needs " + std::to_string(bytes));
    // Read on to the end of the stream so that gzip's CRC check sees every byte (corruption that
    // still inflates is caught there). Trailing bytes after the voxels are allowed.
    char tail[4096];
    std::uint64_t extra = 0;
    while (extra < (std::uint64_t(64) << 20)) {
      const std::uint64_t r = f.read(data_path, tail, sizeof tail);
      if (r == 0) break;
      extra += r;
    }
  }
  const VolumeGeometry g = geometry(path, h, dims);
  return io::decode_raw(path, buf.data(), buf.size(), type, h.swap, g, h.slope, h.inter,
                        io::base_name(path), "");
}

}  // namespace cutaway
