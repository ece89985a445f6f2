// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// read_dicom and list_dicom_series through the child process cutaway-dicom-reader
// (dicom_child.hpp): the parent's side (the child's is dicom_reader_child.cpp, the messages
// dicom_pipe.hpp). The child writes messages to its standard output: a
// type byte, a 64-bit length (host order: parent and child are one build on one machine), the
// payload. 'F' names the file GDCM is about to read, 'P' a progress fraction, then one answer:
// 'S' the series of a listing, 'V' a volume's header followed by 'D' its voxels, or 'E' the
// reader's error.

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <memory>
#include <new>

#include "kernels/io/dicom_child.hpp"
#include "kernels/io/dicom_pipe.hpp"
#include "kernels/io/io_util.hpp"

extern char** environ;

namespace cutaway {
namespace {

using namespace dicom_pipe;
using Kind = VolumeError::Kind;

std::atomic<bool> g_isolation{true};

// No answer for this long while GDCM reads one file: the child is stopped.
constexpr int kStallSeconds = 300;

std::string find_reader() {
  if (const char* e = std::getenv("CUTAWAY_DICOM_READER")) {
    const std::string s = e;
    if (s == "off") return "";
    return ::access(s.c_str(), X_OK) == 0 ? s : "";
  }
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const std::filesystem::path beside = self.parent_path() / "cutaway-dicom-reader";
    if (::access(beside.c_str(), X_OK) == 0) return beside.string();
  }
#ifdef CUTAWAY_DICOM_READER_BUILT
  if (::access(CUTAWAY_DICOM_READER_BUILT, X_OK) == 0) return CUTAWAY_DICOM_READER_BUILT;
#endif
  return "";
}

class Fd {
 public:
  explicit Fd(int fd = -1) : fd_(fd) {}
  ~Fd() { reset(); }
  Fd(const Fd&) = delete;
  Fd& operator=(const Fd&) = delete;
  int get() const { return fd_; }
  void reset() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }

 private:
  int fd_;
};

class SpawnActions {
 public:
  SpawnActions() { posix_spawn_file_actions_init(&a_); }
  ~SpawnActions() { posix_spawn_file_actions_destroy(&a_); }
  SpawnActions(const SpawnActions&) = delete;
  SpawnActions& operator=(const SpawnActions&) = delete;
  posix_spawn_file_actions_t* get() { return &a_; }

 private:
  posix_spawn_file_actions_t a_;
};

// The running child: stopped and reaped when it goes out of scope unless reaped before.
class Child {
 public:
  Child(const std::string& exe, const std::vector<std::string>& args, const std::string& path) : path_(path) {
    int fds[2];
    if (::pipe2(fds, O_CLOEXEC) != 0)
      io::fail(Kind::Io, path, std::string("cannot start the DICOM reader: ") + std::strerror(errno));
    out_ = std::make_unique<Fd>(fds[0]);
    Fd write_end(fds[1]);
    SpawnActions fa;
    posix_spawn_file_actions_adddup2(fa.get(), write_end.get(), STDOUT_FILENO);
    posix_spawn_file_actions_addopen(fa.get(), STDIN_FILENO, "/dev/null", O_RDONLY, 0);
    // GDCM's own messages (and a sanitizer's report) are no one's business: they may quote the
    // file's values.
    posix_spawn_file_actions_addopen(fa.get(), STDERR_FILENO, "/dev/null", O_WRONLY, 0);
#if defined(__GLIBC__) && (__GLIBC__ > 2 || (__GLIBC__ == 2 && __GLIBC_MINOR__ >= 34))
    posix_spawn_file_actions_addclosefrom_np(fa.get(), 3);  // the server's sockets stay with it
#endif
    std::vector<std::string> all{exe};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    const int rc = ::posix_spawn(&pid_, exe.c_str(), fa.get(), nullptr, argv.data(), environ);
    if (rc != 0) io::fail(Kind::Io, path, "cannot start the DICOM reader " + exe + ": " + std::strerror(rc));
  }
  ~Child() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      reap();
    }
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  // The next message's type and length; false at the end of the child's output.
  bool next(char& type, std::uint64_t& len) {
    char head[9];
    const std::size_t got = read_up_to(head, 9);
    if (got == 0) return false;
    if (got < 9) died();  // it ended while writing
    type = head[0];
    std::memcpy(&len, head + 1, 8);
    return true;
  }
  void payload(void* into, std::uint64_t len) {
    if (read_up_to(static_cast<char*>(into), std::size_t(len)) < len) died();
  }
  std::string payload(std::uint64_t len) {
    if (len > kMaxMessage) broken("a message of " + std::to_string(len) + " bytes");
    std::string s(std::size_t(len), '\0');
    payload(s.data(), len);
    return s;
  }

  const std::string& file() const { return file_; }
  void reading(std::string file) { file_ = std::move(file); }

  // Waits for the child; once it answered, its exit status (a sanitizer's leak report, say) is
  // not the load's.
  void finish(bool answered) {
    if (!answered) died();
    reap();
  }

  // The child ended without an answer: why, as the load's error.
  [[noreturn]] void died() {
    const int status = reap();
    // A non-zero exit is GDCM's failure too: a sanitizer's report ends a faulting child with
    // status 1 rather than the signal.
    const char* name = WIFSIGNALED(status) ? ::strsignal(WTERMSIG(status)) : nullptr;
    const std::string how = WIFSIGNALED(status) ? std::string(": ") + (name ? name : "a signal")
                                                : " with status " + std::to_string(WIFEXITED(status) ? WEXITSTATUS(status) : -1) +
                                                      " and no answer";
    io::fail(Kind::BadData, file_,
             "GDCM failed on this file (the DICOM reader ended" + how + "); it is malformed, or of a kind GDCM cannot read");
  }

  [[noreturn]] void broken(const std::string& what) {
    io::fail(Kind::BadData, file_, "the DICOM reader's answer is broken: " + what);
  }

 private:
  int reap() {
    int status = 0;
    if (pid_ <= 0) return status;
    while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
    pid_ = -1;
    return status;
  }

  // Reads n bytes, fewer only where the child's output ends. A child silent for kStallSeconds
  // is stopped.
  std::size_t read_up_to(char* p, std::size_t n) {
    std::size_t got = 0;
    while (got < n) {
      pollfd pfd{out_->get(), POLLIN, 0};
      const int r = ::poll(&pfd, 1, kStallSeconds * 1000);
      if (r < 0 && errno == EINTR) continue;
      if (r == 0) {
        ::kill(pid_, SIGKILL);
        reap();
        io::fail(Kind::BadData, file_,
                 "GDCM made no progress on this file for " + std::to_string(kStallSeconds) + " s (the DICOM reader was stopped)");
      }
      const ssize_t k = ::read(out_->get(), p + got, n - got);
      if (k < 0 && errno == EINTR) continue;
      if (k < 0) io::fail(Kind::Io, path_, std::string("reading the DICOM reader's answer: ") + std::strerror(errno));
      if (k == 0) break;
      got += std::size_t(k);
    }
    return got;
  }

  std::string path_, file_;
  std::unique_ptr<Fd> out_;
  pid_t pid_ = -1;
};

// Runs the reader and hands each message but 'F' and 'P' to on_answer, which returns true once
// the answer is whole. Throws the child's error ('E') as this process's.
template <class F>
void run_reader(const std::string& exe, const std::vector<std::string>& args, const std::string& path, F on_answer) {
  Child child(exe, args, path);
  child.reading(path);
  bool answered = false;
  char type;
  std::uint64_t len;
  while (!answered && child.next(type, len)) {
    if (type == kFile) {
      child.reading(child.payload(len));
    } else if (type == kProgress) {
      if (len != 8) child.broken("a progress message of " + std::to_string(len) + " bytes");
      double f;
      child.payload(&f, 8);
      if (f >= 0 && f <= 1) ReadProgress::streamed(std::uint64_t(f * 1e6), 1000000);
    } else if (type == kError) {
      const std::string b = child.payload(len);
      In in(b);
      std::uint64_t kind = 0;
      std::string file, message;
      try {
        kind = in.u64();
        file = in.str();
        message = in.str();
      } catch (const std::length_error& e) {
        child.broken(e.what());
      }
      if (kind > std::uint64_t(Kind::BadData)) child.broken("an unknown error kind");
      child.finish(true);
      throw VolumeError(Kind(kind), file, message);
    } else {
      try {
        answered = on_answer(type, len, child);
      } catch (const std::length_error& e) {
        child.broken(e.what());
      }
    }
  }
  child.finish(answered);
}

}  // namespace

void set_dicom_isolation(bool on) { g_isolation = on; }

std::string dicom_reader() { return g_isolation ? find_reader() : ""; }

std::vector<DicomSeriesInfo> list_dicom_series(const std::string& path) {
  const std::string exe = dicom_reader();
  if (exe.empty()) return dicom_child::list_here(path);
  std::vector<DicomSeriesInfo> out;
  run_reader(exe, {"list", path}, path, [&](char type, std::uint64_t len, Child& child) {
    if (type != kSeries) child.broken(std::string("an unexpected message '") + type + "'");
    const std::string b = child.payload(len);
    In in(b);
    const std::uint64_t n = in.u64();
    for (std::uint64_t i = 0; i < n; ++i) {
      DicomSeriesInfo s;
      s.uid = in.str();
      s.modality = in.str();
      s.description = in.str();
      s.study_uid = in.str();
      s.study_date = in.str();
      s.study_description = in.str();
      s.slices = int(in.u64());
      s.files = int(in.u64());
      s.columns = int(in.u64());
      s.rows = int(in.u64());
      out.push_back(std::move(s));
    }
    return true;
  });
  return out;
}

VolumePtr read_dicom(const std::string& path, const ReadOptions& opts) {
  const std::string exe = dicom_reader();
  if (exe.empty()) return dicom_child::read_here(path, opts);
  char tolerance[40];
  std::snprintf(tolerance, sizeof tolerance, "%.17g", opts.dicom_spacing_tolerance);
  VolumeGeometry g;
  ScalarType type = ScalarType::U8;
  std::string name, units;
  std::vector<FileStamp> stamps;
  bool have_header = false;
  VolumePtr volume;
  run_reader(exe, {"read", path, opts.dicom_series, tolerance, std::to_string(opts.max_bytes)}, path,
             [&](char t, std::uint64_t len, Child& child) {
               if (t == kVolume && !have_header) {
                 const std::string b = child.payload(len);
                 In in(b);
                 for (auto& d : g.dims) d = std::int64_t(in.u64());
                 for (int i = 0; i < 3; ++i) g.spacing[i] = in.f64();
                 for (int i = 0; i < 3; ++i) g.origin[i] = in.f64();
                 for (int r = 0; r < 3; ++r)
                   for (int c = 0; c < 3; ++c) g.direction.m[r][c] = in.f64();
                 const std::uint64_t ty = in.u64();
                 if (ty > std::uint64_t(ScalarType::F32)) child.broken("an unknown voxel type");
                 type = ScalarType(ty);
                 name = in.str();
                 units = in.str();
                 const std::uint64_t n = in.u64();
                 for (std::uint64_t i = 0; i < n; ++i) {
                   FileStamp s;
                   s.path = in.str();
                   s.device = in.u64();
                   s.inode = in.u64();
                   s.size = in.u64();
                   s.mtime_ns = std::int64_t(in.u64());
                   stamps.push_back(std::move(s));
                 }
                 try {
                   validate(g);
                 } catch (const std::exception& e) {
                   child.broken(e.what());
                 }
                 have_header = true;
                 return false;
               }
               if (t == kData && have_header) {
                 const std::size_t bytes = std::size_t(g.voxel_count()) * scalar_size(type);
                 if (len != bytes) child.broken("voxels of " + std::to_string(len) + " bytes for " + std::to_string(bytes));
                 auto data = Volume::allocate(g, type);
                 child.payload(data.get(), len);
                 volume = Volume::create(g, type, std::move(data), name, units);
                 return true;
               }
               child.broken(std::string("an unexpected message '") + t + "'");
             });
  for (auto& s : stamps) ReadSources::opened(std::move(s));
  return volume;
}

}  // namespace cutaway
