// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The DICOM reader process's side (cutaway-dicom-reader, dicom_child.hpp): GDCM reads in it, and
// it answers its parent (dicom_isolated.cpp) on standard output in dicom_pipe.hpp's messages:
// the file being read, progress, then the series, the volume, or the error.

#include <sys/resource.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

#include "kernels/io/dicom_child.hpp"
#include "kernels/io/dicom_pipe.hpp"
#include "kernels/io/io_util.hpp"

namespace cutaway {
namespace {

using namespace dicom_pipe;
using Kind = VolumeError::Kind;

void write_all(const void* data, std::size_t n) {
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t w = ::write(STDOUT_FILENO, p, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) std::_Exit(3);  // the parent went: nobody to answer
    p += w;
    n -= std::size_t(w);
  }
}

void send(char type, const void* data, std::size_t n) {
  char head[9];
  head[0] = type;
  const std::uint64_t len = n;
  std::memcpy(head + 1, &len, 8);
  write_all(head, 9);
  write_all(data, n);
}

void send(char type, const Out& o) { send(type, o.bytes().data(), o.bytes().size()); }

void send_error(Kind kind, const std::string& path, const std::string& message) {
  Out o;
  o.u64(std::uint64_t(kind));
  o.str(path);
  o.str(message);
  send(kError, o);
}

// The memory the child may take: what a volume of opts.max_bytes needs while it is assembled (its
// stored values, 4 bytes a voxel, and the result), and room for GDCM. Sanitizers reserve far more
// address space than they use: no limit under them.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define CUTAWAY_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define CUTAWAY_SANITIZED 1
#endif
#endif

void limit_memory(std::uint64_t max_bytes) {
#ifndef CUTAWAY_SANITIZED
  const std::uint64_t limit = std::min<std::uint64_t>(max_bytes, std::uint64_t(1) << 40) * 3 + (std::uint64_t(1) << 30);
  rlimit r{rlim_t(limit), rlim_t(limit)};
  ::setrlimit(RLIMIT_AS, &r);
#else
  (void)max_bytes;
#endif
}

std::string g_reading;  // the file GDCM reads now (the child is single-threaded)

}  // namespace

int dicom_child::reader_main(int argc, char** argv) {
  rlimit no_core{0, 0};  // GDCM's aborts leave no core files
  ::setrlimit(RLIMIT_CORE, &no_core);
  const std::string mode = argc > 1 ? argv[1] : "";
  if (!((mode == "list" && argc == 3) || (mode == "read" && argc == 6))) {
    std::fprintf(stderr,
                 "cutaway-dicom-reader: reads DICOM for cutaway-server, which starts it\n"
                 "  cutaway-dicom-reader list PATH\n"
                 "  cutaway-dicom-reader read PATH SERIES TOLERANCE MAX_BYTES\n");
    return 2;
  }
  const std::string path = argv[2];
  g_reading = path;
  g_gdcm_reads = [](const std::string& file) {
    g_reading = file;
    send(kFile, file.data(), file.size());
  };
  try {
    if (mode == "list") {
      const std::vector<DicomSeriesInfo> series = list_here(path);
      Out o;
      o.u64(series.size());
      for (const auto& s : series) {
        o.str(s.uid);
        o.str(s.modality);
        o.str(s.description);
        o.str(s.study_uid);
        o.str(s.study_date);
        o.str(s.study_description);
        o.u64(std::uint64_t(s.slices));
        o.u64(std::uint64_t(s.files));
        o.u64(std::uint64_t(s.columns));
        o.u64(std::uint64_t(s.rows));
      }
      send(kSeries, o);
      return 0;
    }
    ReadOptions opts;
    opts.dicom_series = argv[3];
    opts.dicom_spacing_tolerance = std::strtod(argv[4], nullptr);
    opts.max_bytes = std::strtoull(argv[5], nullptr, 10);
    limit_memory(opts.max_bytes);
    ReadSources sources;
    ReadProgress progress([](double f) { send(kProgress, &f, 8); }, false);
    const VolumePtr v = read_here(path, opts);
    Out o;
    const VolumeGeometry& g = v->geometry();
    for (auto d : g.dims) o.u64(std::uint64_t(d));
    for (int i = 0; i < 3; ++i) o.f64(g.spacing[i]);
    for (int i = 0; i < 3; ++i) o.f64(g.origin[i]);
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) o.f64(g.direction.m[r][c]);
    o.u64(std::uint64_t(v->type()));
    o.str(v->name());
    o.str(v->units());
    o.u64(sources.files().size());
    for (const auto& s : sources.files()) {
      o.str(s.path);
      o.u64(s.device);
      o.u64(s.inode);
      o.u64(s.size);
      o.u64(std::uint64_t(s.mtime_ns));
    }
    send(kVolume, o);
    send(kData, v->data(), v->bytes());
    return 0;
  } catch (const VolumeError& e) {
    // what() is "PATH: MESSAGE"; the message alone travels.
    const std::string w = e.what(), prefix = e.path() + ": ";
    send_error(e.kind(), e.path(), w.compare(0, prefix.size(), prefix) == 0 ? w.substr(prefix.size()) : w);
  } catch (const std::bad_alloc&) {
    send_error(Kind::TooLarge, g_reading, "reading it takes more memory than the DICOM reader may use (is it corrupt?)");
  } catch (const std::exception& e) {
    send_error(Kind::BadData, g_reading, e.what());
  }
  return 0;
}

}  // namespace cutaway
