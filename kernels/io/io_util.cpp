// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/io/io_util.hpp"
#include "kernels/io/volume_io.hpp"

#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <cerrno>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include "kernels/core/thread_pool.hpp"

namespace cutaway::io {

std::size_t raw_size(RawType t) {
  switch (t) {
    case RawType::I8: case RawType::U8: return 1;
    case RawType::I16: case RawType::U16: return 2;
    case RawType::I32: case RawType::U32: case RawType::F32: return 4;
    case RawType::I64: case RawType::U64: case RawType::F64: return 8;
  }
  return 1;
}

void fail(VolumeError::Kind k, const std::string& path, const std::string& what) {
  throw VolumeError(k, path, what);
}

std::uint64_t file_size(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) fail(VolumeError::Kind::NotFound, path, "file not found");
  if (!S_ISREG(st.st_mode)) fail(VolumeError::Kind::Io, path, "not a regular file");
  return std::uint64_t(st.st_size);
}

FileStamp stamp_of(const std::string& path, const struct stat& st) {
  return {path, std::uint64_t(st.st_dev), std::uint64_t(st.st_ino), std::uint64_t(st.st_size),
          std::int64_t(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec};
}

namespace {
thread_local ReadProgress* t_progress = nullptr;
thread_local ReadSources* t_sources = nullptr;
}  // namespace

}  // namespace cutaway::io

namespace cutaway {

std::optional<FileStamp> stamp_file(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || !(S_ISREG(st.st_mode) || S_ISDIR(st.st_mode))) return std::nullopt;
  return io::stamp_of(path, st);
}

ReadSources::ReadSources() : outer_(io::t_sources) { io::t_sources = this; }
ReadSources::~ReadSources() { io::t_sources = outer_; }
void ReadSources::opened(FileStamp stamp) {
  ReadSources* r = io::t_sources;
  if (!r) return;
  for (FileStamp& f : r->files_)
    if (f.path == stamp.path) {
      f = std::move(stamp);
      return;
    }
  r->files_.push_back(std::move(stamp));
}

ReadProgress::ReadProgress(std::function<void(double)> sink, bool compressed)
    : sink_(std::move(sink)), read_weight_(compressed ? 0.3 : 1.0), outer_(io::t_progress) {
  io::t_progress = this;
}
ReadProgress::~ReadProgress() { io::t_progress = outer_; }
void ReadProgress::report(double f) {
  if (f >= last_ + 0.01 || (f >= 1 && last_ < 1)) {
    last_ = f;
    if (sink_) sink_(std::min(1.0, f));
  }
}
void ReadProgress::file_read(std::uint64_t done, std::uint64_t total) {
  if (ReadProgress* p = io::t_progress) p->report(p->read_weight_ * double(done) / double(std::max<std::uint64_t>(1, total)));
}
void ReadProgress::inflated(std::uint64_t done, std::uint64_t total) {
  if (ReadProgress* p = io::t_progress)
    p->report(p->read_weight_ + (1 - p->read_weight_) * double(done) / double(std::max<std::uint64_t>(1, total)));
}

void ReadProgress::streamed(std::uint64_t done, std::uint64_t total) {
  if (ReadProgress* p = io::t_progress) p->report(double(done) / double(std::max<std::uint64_t>(1, total)));
}

}  // namespace cutaway

namespace cutaway::io {

std::vector<std::byte> read_range(const std::string& path, std::uint64_t offset, std::uint64_t n, Report report) {
  // The size checked is the open file's (fstat), so a file renamed over between a stat and the
  // open cannot pass the check with another file's size; a file that shrinks while it is read
  // ends the read early and is refused; one removed meanwhile is read whole (its descriptor keeps
  // it), as any POSIX reader would.
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) {
    if (errno == ENOENT) fail(VolumeError::Kind::NotFound, path, "file not found");
    fail(VolumeError::Kind::Io, path, std::string("cannot open (") + std::strerror(errno) + ")");
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};
  struct stat st {};
  if (::fstat(fd, &st) != 0) fail(VolumeError::Kind::Io, path, std::string("cannot stat (") + std::strerror(errno) + ")");
  if (!S_ISREG(st.st_mode)) fail(VolumeError::Kind::Io, path, "not a regular file");
  const std::uint64_t size = std::uint64_t(st.st_size);
  ReadSources::opened(stamp_of(path, st));
  if (offset > size || n > size - offset)
    fail(VolumeError::Kind::Truncated, path,
         "file holds " + std::to_string(size) + " bytes, needs " + std::to_string(offset + n));
  std::vector<std::byte> buf(n);
  // In pieces, so that a large read reports its progress.
  constexpr std::uint64_t kChunk = std::uint64_t(1) << 20;
  for (std::uint64_t done = 0; done < n;) {
    const std::uint64_t take = std::min(kChunk, n - done);
    const ssize_t r = ::pread(fd, buf.data() + done, std::size_t(take), off_t(offset + done));
    if (r < 0) {
      if (errno == EINTR) continue;
      fail(VolumeError::Kind::Io, path, std::string("read failed (") + std::strerror(errno) + ")");
    }
    if (r == 0)
      fail(VolumeError::Kind::Truncated, path,
           "the file shrank while it was read: it ended after " + std::to_string(offset + done) + " of " +
               std::to_string(offset + n) + " bytes");
    done += std::uint64_t(r);
    if (report == Report::Voxels) ReadProgress::file_read(done, n);
  }
  return buf;
}

std::vector<std::byte> inflate_exact(const std::string& path, const std::byte* src, std::size_t n,
                                     std::uint64_t expected) {
  std::vector<std::byte> out(expected);
  z_stream zs{};
  if (inflateInit2(&zs, 15 + 32) != Z_OK) fail(VolumeError::Kind::Io, path, "zlib init failed");
  std::uint64_t produced = 0;
  const std::byte* in = src;
  std::size_t in_left = n;
  int rc = Z_OK;
  // zlib counts in 32-bit chunks; feed and drain in pieces so that buffers over 4 GiB work.
  while (produced < expected) {
    if (zs.avail_in == 0) {
      const std::size_t take = std::min<std::size_t>(in_left, 1u << 30);
      zs.next_in = reinterpret_cast<Bytef*>(const_cast<std::byte*>(in));
      zs.avail_in = uInt(take);
      in += take;
      in_left -= take;
    }
    const std::uint64_t room = std::min<std::uint64_t>(expected - produced, 1u << 20);  // progress per MiB
    zs.next_out = reinterpret_cast<Bytef*>(out.data() + produced);
    zs.avail_out = uInt(room);
    rc = inflate(&zs, Z_NO_FLUSH);
    produced += room - zs.avail_out;
    ReadProgress::inflated(produced, expected);
    if (rc == Z_STREAM_END) {
      // Concatenated gzip members (pigz, some writers) continue with a new header.
      if (produced < expected && (zs.avail_in > 0 || in_left > 0)) {
        inflateReset(&zs);
        continue;
      }
      break;
    }
    if (rc != Z_OK && rc != Z_BUF_ERROR) {
      inflateEnd(&zs);
      fail(VolumeError::Kind::BadData, path, std::string("corrupt compressed data (") + (zs.msg ? zs.msg : "zlib error") + ")");
    }
    if (rc == Z_BUF_ERROR && zs.avail_in == 0 && in_left == 0) break;
  }
  inflateEnd(&zs);
  if (produced < expected)
    fail(VolumeError::Kind::Truncated, path,
         "compressed data ends after " + std::to_string(produced) + " of " + std::to_string(expected) + " bytes");
  return out;
}

std::array<std::int64_t, 3> parse_dims(const std::string& path, const std::string& field, const std::string& text, int nd) {
  const std::vector<double> v = parse_numbers(path, field, text);
  if (int(v.size()) != nd)
    fail(VolumeError::Kind::BadHeader, path, "'" + field + "' has " + std::to_string(v.size()) + " entries, needs " + std::to_string(nd));
  std::array<std::int64_t, 3> dims{1, 1, 1};
  for (int i = 0; i < nd; ++i) {
    if (!(v[std::size_t(i)] >= 1 && v[std::size_t(i)] <= double(kMaxDim) && v[std::size_t(i)] == std::floor(v[std::size_t(i)])))
      fail(VolumeError::Kind::BadHeader, path,
           "'" + field + "' entry " + std::to_string(v[std::size_t(i)]) + " outside [1, " + std::to_string(kMaxDim) + "]");
    dims[std::size_t(i)] = std::int64_t(v[std::size_t(i)]);
  }
  return dims;
}

std::string too_large_text(std::uint64_t bytes, std::uint64_t max_bytes) {
  const auto mib = [](std::uint64_t b) { return std::to_string((b + (1u << 20) - 1) >> 20); };
  return "needs " + mib(bytes) + " MiB, over the limit of " + mib(max_bytes) + " MiB (the server's --gpu-memory-budget-mib)";
}

std::uint64_t checked_bytes(const std::string& path, const std::array<std::int64_t, 3>& dims,
                            std::size_t elem, const ReadOptions& opts) {
  std::uint64_t total = elem;
  for (int i = 0; i < 3; ++i) {
    if (dims[i] < 1 || dims[i] > kMaxDim)
      fail(VolumeError::Kind::BadHeader, path, "dimension " + std::to_string(dims[i]) + " outside [1, " + std::to_string(kMaxDim) + "]");
    if (total > std::numeric_limits<std::uint64_t>::max() / std::uint64_t(dims[i]))
      fail(VolumeError::Kind::TooLarge, path, "dimensions overflow");
    total *= std::uint64_t(dims[i]);
  }
  if (total / elem > std::uint64_t(kMaxVoxels)) fail(VolumeError::Kind::TooLarge, path, "more than 2^36 voxels");
  if (total > opts.max_bytes)
    fail(VolumeError::Kind::TooLarge, path, too_large_text(total, opts.max_bytes));
  // The stored voxels and the volume converted from them live together for a moment.
  if (opts.reserve) opts.reserve(2 * total);
  return total;
}

namespace {

template <class T>
T load(const std::byte* p, bool swap) {
  unsigned char b[sizeof(T)];
  std::memcpy(b, p, sizeof(T));
  if (swap) std::reverse(b, b + sizeof(T));
  T v;
  std::memcpy(&v, b, sizeof(T));
  return v;
}

template <class F>
decltype(auto) visit_raw(RawType t, F&& f) {
  switch (t) {
    case RawType::I8: return f(std::int8_t{});
    case RawType::U8: return f(std::uint8_t{});
    case RawType::I16: return f(std::int16_t{});
    case RawType::U16: return f(std::uint16_t{});
    case RawType::I32: return f(std::int32_t{});
    case RawType::U32: return f(std::uint32_t{});
    case RawType::I64: return f(std::int64_t{});
    case RawType::U64: return f(std::uint64_t{});
    case RawType::F32: return f(float{});
    case RawType::F64: break;
  }
  return f(double{});
}

template <class Src, class Dst>
void convert(const std::byte* src, Dst* dst, std::int64_t n, bool swap, double slope, double inter) {
  const bool identity = slope == 1.0 && inter == 0.0;
  const std::int64_t chunk = 1 << 20;
  ThreadPool::shared().parallel_for((n + chunk - 1) / chunk, [&](std::int64_t c) {
    const std::int64_t b = c * chunk, e = std::min(n, b + chunk);
    for (std::int64_t i = b; i < e; ++i) {
      const Src v = load<Src>(src + i * std::int64_t(sizeof(Src)), swap);
      if constexpr (std::is_integral_v<Dst>) {
        dst[i] = identity ? Dst(v) : Dst(std::llround(slope * double(v) + inter));
      } else {
        dst[i] = identity ? Dst(v) : Dst(slope * double(v) + inter);
      }
    }
  });
}

template <class Src>
void raw_range(const std::byte* src, std::int64_t n, bool swap, double& lo, double& hi) {
  lo = std::numeric_limits<double>::infinity();
  hi = -lo;
  for (std::int64_t i = 0; i < n; ++i) {
    const double v = double(load<Src>(src + i * std::int64_t(sizeof(Src)), swap));
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
}

bool is_integer(double x) { return std::isfinite(x) && x == std::floor(x) && std::fabs(x) < 1e15; }

}  // namespace

VolumePtr decode_raw(const std::string& path, const std::byte* src, std::size_t n, RawType type,
                     bool big_endian, const VolumeGeometry& g, double slope, double inter,
                     const std::string& name, const std::string& units) {
  if (!std::isfinite(slope) || slope == 0) slope = 1, inter = 0;
  if (!std::isfinite(inter)) inter = 0;
  const std::int64_t count = g.voxel_count();
  const std::size_t need = std::size_t(count) * raw_size(type);
  if (n < need)
    fail(VolumeError::Kind::Truncated, path, "voxel data holds " + std::to_string(n) + " bytes, needs " + std::to_string(need));
  const bool integral = type != RawType::F32 && type != RawType::F64;
  const bool swap = big_endian && raw_size(type) > 1;
  ScalarType out = ScalarType::F32;
  if (integral && is_integer(slope) && is_integer(inter)) {
    if (slope == 1 && inter == 0 && (type == RawType::U8 || type == RawType::I16 || type == RawType::U16)) {
      out = type == RawType::U8 ? ScalarType::U8 : (type == RawType::I16 ? ScalarType::I16 : ScalarType::U16);
    } else {
      double lo, hi;
      visit_raw(type, [&](auto t) { raw_range<decltype(t)>(src, count, swap, lo, hi); });
      const double a = slope * lo + inter, b = slope * hi + inter;
      const double mn = std::min(a, b), mx = std::max(a, b);
      if (mn >= 0 && mx <= 255 && type == RawType::U8) out = ScalarType::U8;
      else if (mn >= -32768 && mx <= 32767) out = ScalarType::I16;
      else if (mn >= 0 && mx <= 65535) out = ScalarType::U16;
    }
  }
  std::unique_ptr<std::byte[]> data;
  try {
    data = Volume::allocate(g, out);
  } catch (const InvalidArgument& e) {
    fail(VolumeError::Kind::BadHeader, path, e.what());
  }
  visit_raw(type, [&](auto t) {
    using Src = decltype(t);
    switch (out) {
      case ScalarType::U8: convert<Src>(src, reinterpret_cast<std::uint8_t*>(data.get()), count, swap, slope, inter); break;
      case ScalarType::I16: convert<Src>(src, reinterpret_cast<std::int16_t*>(data.get()), count, swap, slope, inter); break;
      case ScalarType::U16: convert<Src>(src, reinterpret_cast<std::uint16_t*>(data.get()), count, swap, slope, inter); break;
      case ScalarType::F32: convert<Src>(src, reinterpret_cast<float*>(data.get()), count, swap, slope, inter); break;
    }
  });
  try {
    return Volume::create(g, out, std::move(data), name, units);
  } catch (const InvalidArgument& e) {
    fail(VolumeError::Kind::BadData, path, e.what());
  }
}

std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

std::string lower(std::string s) {
  for (auto& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::vector<double> parse_numbers(const std::string& path, const std::string& field, const std::string& s) {
  std::vector<double> out;
  std::string t = s;
  for (char& c : t)
    if (c == '(' || c == ')' || c == ',') c = ' ';
  std::istringstream in(t);
  std::string tok;
  while (in >> tok) {
    char* end = nullptr;
    const double v = std::strtod(tok.c_str(), &end);
    if (end == tok.c_str() || *end != '\0')
      fail(VolumeError::Kind::BadHeader, path, "field '" + field + "': '" + tok + "' is not a number");
    out.push_back(v);
  }
  return out;
}

std::string directory_of(const std::string& path) {
  const auto p = path.find_last_of('/');
  return p == std::string::npos ? std::string(".") : path.substr(0, p);
}

std::string base_name(const std::string& path) {
  const auto p = path.find_last_of('/');
  return p == std::string::npos ? path : path.substr(p + 1);
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace cutaway::io

namespace cutaway::io {

namespace {
template <class T>
void parse_ascii_into(const std::string& path, const std::string& text, std::vector<std::byte>& out, std::uint64_t count) {
  const char* p = text.c_str();
  const char* end = p + text.size();
  std::uint64_t i = 0;
  while (i < count) {
    while (p < end && (std::isspace(static_cast<unsigned char>(*p)) || *p == ',')) ++p;
    if (p >= end) break;
    char* q = nullptr;
    const double v = std::strtod(p, &q);
    if (q == p) fail(VolumeError::Kind::BadData, path, "ASCII voxel data holds a non-number");
    // A value the type cannot hold is an error, not a conversion (undefined for integers; found by
    // fuzz_nrrd).
    if constexpr (std::is_integral_v<T>) {
      if (!(v >= double(std::numeric_limits<T>::lowest()) && v <= double(std::numeric_limits<T>::max())))
        fail(VolumeError::Kind::BadData, path, "ASCII voxel value " + std::string(p, std::size_t(std::min<std::ptrdiff_t>(q - p, 32))) +
                                                   " does not fit the data type");
    } else if (!(std::abs(v) <= double(std::numeric_limits<T>::max()))) {
      fail(VolumeError::Kind::BadData, path, "ASCII voxel value is not a finite number of the data type");
    }
    const T t = T(v);
    std::memcpy(out.data() + i * sizeof(T), &t, sizeof(T));
    ++i;
    p = q;
  }
  if (i < count)
    fail(VolumeError::Kind::Truncated, path, "ASCII voxel data holds " + std::to_string(i) + " of " + std::to_string(count) + " values");
}
}  // namespace

std::vector<std::byte> read_payload(const std::string& path, std::uint64_t offset, bool from_end,
                                    Encoding enc, std::uint64_t expected, RawType type) {
  const std::uint64_t size = file_size(path);
  if (enc == Encoding::Raw) {
    if (from_end) {
      if (expected > size) fail(VolumeError::Kind::Truncated, path, "file holds " + std::to_string(size) + " bytes, needs " + std::to_string(expected));
      offset = size - expected;
    }
    return read_range(path, offset, expected, Report::Voxels);
  }
  if (offset > size) fail(VolumeError::Kind::Truncated, path, "file ends before its voxel data");
  const std::vector<std::byte> src = read_range(path, offset, size - offset, Report::Voxels);
  if (enc == Encoding::Gzip) return inflate_exact(path, src.data(), src.size(), expected);
  const std::string text(reinterpret_cast<const char*>(src.data()), src.size());
  std::vector<std::byte> out(expected);
  const std::uint64_t count = expected / raw_size(type);
  switch (type) {
    case RawType::I8: parse_ascii_into<std::int8_t>(path, text, out, count); break;
    case RawType::U8: parse_ascii_into<std::uint8_t>(path, text, out, count); break;
    case RawType::I16: parse_ascii_into<std::int16_t>(path, text, out, count); break;
    case RawType::U16: parse_ascii_into<std::uint16_t>(path, text, out, count); break;
    case RawType::I32: parse_ascii_into<std::int32_t>(path, text, out, count); break;
    case RawType::U32: parse_ascii_into<std::uint32_t>(path, text, out, count); break;
    case RawType::I64: parse_ascii_into<std::int64_t>(path, text, out, count); break;
    case RawType::U64: parse_ascii_into<std::uint64_t>(path, text, out, count); break;
    case RawType::F32: parse_ascii_into<float>(path, text, out, count); break;
    case RawType::F64: parse_ascii_into<double>(path, text, out, count); break;
  }
  return out;
}

std::string read_head(const std::string& path, std::size_t limit) {
  const std::uint64_t size = file_size(path);
  const std::vector<std::byte> b = read_range(path, 0, std::min<std::uint64_t>(size, limit));
  return std::string(reinterpret_cast<const char*>(b.data()), b.size());
}

std::string resolve_data_file(const std::string& header, const std::string& name) {
  // Inside the header's folder only: a header must not name /etc/passwd or ../../secret as its
  // voxels (a server would read and show files outside its data directory; found by the
  // bad-input table).
  if (name.empty() || name[0] == '/')
    fail(VolumeError::Kind::BadHeader, header, "the data file '" + name + "' must be a name relative to the header's folder");
  const std::string dir = directory_of(header);
  const auto file = path_within(dir, name);
  if (!file || *file == path_within(dir, ".").value_or(""))
    fail(VolumeError::Kind::BadHeader, header, "the data file '" + name + "' is outside the header's folder");
  return *file;
}

std::optional<std::string> path_within(const std::string& dir, const std::string& rel) {
  namespace fs = std::filesystem;
  if (fs::path(rel).is_absolute()) return std::nullopt;
  std::error_code ec;
  const std::string d = fs::weakly_canonical(fs::path(dir), ec).string();
  if (ec) return std::nullopt;
  const std::string f = fs::weakly_canonical(fs::path(d) / rel, ec).string();
  if (ec || f.compare(0, d.size(), d) != 0 || (f.size() > d.size() && f[d.size()] != '/')) return std::nullopt;
  return f;
}

}  // namespace cutaway::io
