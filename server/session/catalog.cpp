// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/session/catalog.hpp"

#include <algorithm>
#include <filesystem>
#include <future>
#include <map>

#include "kernels/core/error.hpp"
#include "kernels/io/dicom.hpp"
#include "kernels/io/io_util.hpp"
#include "kernels/io/volume_io.hpp"

namespace cutaway::server {

namespace fs = std::filesystem;

namespace {

bool known_format(const std::string& n) {
  for (const char* e : {".nii", ".nii.gz", ".hdr", ".nrrd", ".nhdr", ".mha", ".mhd", ".dat"}) {
    const std::string ext(e);
    if (n.size() > ext.size() && n.compare(n.size() - ext.size(), ext.size(), ext) == 0) return true;
  }
  return false;
}

// What read_volume takes as DICOM: a folder, a DICOMDIR, a .dcm file.
bool dicom_name(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec) || p.extension() == ".dcm" || p.filename() == "DICOMDIR";
}

}  // namespace

Catalog::Catalog(std::string data_dir, std::uint64_t budget_bytes) : dir_(std::move(data_dir)), budget_(budget_bytes) {
  if (!dir_.empty()) {
    std::error_code ec;
    const fs::path canon = fs::canonical(dir_, ec);
    if (ec || !fs::is_directory(canon)) throw InvalidArgument("--data " + dir_ + ": not a directory");
    dir_ = canon.string();
  }
}

std::string Catalog::resolve(const std::string& name) const {
  if (name.rfind("phantom:", 0) == 0) return name;
  if (name.rfind("pacs:", 0) == 0) {
    if (!pacs_) throw InvalidArgument("open_volume.name: this server has no PACS (start it with --pacs URL)");
    const std::size_t slash = name.find('/');
    if (slash == std::string::npos || !is_dicom_uid(name.substr(5, slash - 5)) || !is_dicom_uid(name.substr(slash + 1)))
      throw InvalidArgument("open_volume.name: write pacs:STUDY_UID/SERIES_UID (DICOM UIDs: digits and dots)");
    return name;
  }
  if (dir_.empty()) throw InvalidArgument("open_volume.name: this server has no data directory (only phantom:N)");
  if (name.empty() || name.find('\0') != std::string::npos) throw InvalidArgument("open_volume.name: empty or not text");
  // "FOLDER?series=UID": one series of a DICOM folder.
  const std::size_t q = name.find("?series=");
  const std::string series = q == std::string::npos ? std::string() : name.substr(q);
  const fs::path p = fs::path(q == std::string::npos ? name : name.substr(0, q));
  if (p.is_absolute()) throw InvalidArgument("open_volume.name: must be relative to the data directory");
  // Inside the data directory after resolving "..", links and all.
  const auto within = io::path_within(dir_, p.string());
  if (!within) throw InvalidArgument("open_volume.name: '" + name + "' is outside the data directory");
  const std::string& s = *within;
  if (!known_format(s) && !dicom_name(s))
    throw InvalidArgument("open_volume.name: '" + name + "' is not a volume format this server reads");
  return s + series;
}

std::vector<VolumeEntry> Catalog::list() const {
  std::vector<VolumeEntry> out;
  std::map<std::string, std::uint64_t> dicom;  // folders holding DICOM files, their bytes
  if (!dir_.empty()) {
    std::error_code ec;
    for (fs::recursive_directory_iterator it(dir_, fs::directory_options::skip_permission_denied, ec), end; it != end;
         it.increment(ec)) {
      if (ec) break;
      if (!it->is_regular_file(ec)) continue;
      const std::string rel = fs::relative(it->path(), dir_, ec).string();
      if (known_format(rel) && rel.find(".img") == std::string::npos)
        out.push_back({rel, std::uint64_t(it->file_size(ec))});
      else if (dicom_supported() && is_dicom_image_file(it->path().string()))
        dicom[fs::relative(it->path().parent_path(), dir_, ec).string()] += std::uint64_t(it->file_size(ec));
    }
  }
  // A folder of DICOM files is one entry per series it holds (where this build reads DICOM).
  for (const auto& [folder, bytes] : dicom) {
    try {
      const std::vector<DicomSeriesInfo> series = list_dicom_series((fs::path(dir_) / folder).string());
      for (const DicomSeriesInfo& info : series)
        out.push_back({series.size() == 1 ? folder : folder + "?series=" + info.uid, bytes / series.size()});
    } catch (const VolumeError&) {
      // Files that make no series are not offered.
    }
  }
  std::sort(out.begin(), out.end(), [](const VolumeEntry& a, const VolumeEntry& b) { return a.name < b.name; });
  for (const char* p : {"phantom:128", "phantom:256"}) out.push_back({p, 0});
  return out;
}

VolumePtr Catalog::open(const std::string& name, const std::function<void(double)>& progress) {
  const std::string path = resolve(name);
  std::promise<VolumePtr> promise;
  {
    std::unique_lock<std::mutex> lock(mutex_);
    for (auto it = recent_.begin(); it != recent_.end(); ++it)
      if (it->path == path) {
        const bool current = std::all_of(it->sources.begin(), it->sources.end(),
                                         [](const FileStamp& f) { return stamp_file(f.path) == f; });
        if (!current) {  // read again below; sessions holding the old copy keep it
          recent_.erase(it);
          break;
        }
        recent_.splice(recent_.begin(), recent_, it);
        return recent_.front().volume;
      }
    // One load per file: a second open while the first reads waits for it (one resident copy).
    if (auto it = loading_.find(path); it != loading_.end()) {
      std::shared_future<VolumePtr> f = it->second;
      lock.unlock();
      return f.get();  // the first open's volume, or its error
    }
    loading_.emplace(path, promise.get_future().share());
  }
  auto give_up = [&](std::exception_ptr e) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      loading_.erase(path);
    }
    promise.set_exception(e);
    std::rethrow_exception(e);
  };
  // No volume larger than the whole budget is even allocated: a header (or a phantom size) that
  // declares more is refused before its bytes are read or inflated, so a small .nii.gz that
  // inflates to gigabytes (a decompression bomb) costs nothing.
  ReadOptions limits;
  limits.max_bytes = std::min(limits.max_bytes, budget_);
  VolumePtr v;
  ReadSources sources;
  try {
    if (path.rfind("pacs:", 0) == 0) {
      // Fetched into the cache (80 % of the progress), then read as a DICOM folder.
      const std::size_t slash = path.find('/');
      const std::string dir = pacs_->fetch(path.substr(5, slash - 5), path.substr(slash + 1), [&](double f) {
        if (progress) progress(0.8 * f);
      });
      ReadProgress scope([&](double f) {
        if (progress) progress(0.8 + 0.2 * f);
      }, false);
      v = read_volume(dir, limits);
    } else {
      const bool gz = path.size() > 3 && path.compare(path.size() - 3, 3, ".gz") == 0;
      ReadProgress scope(progress, gz);
      v = open_volume(path, limits);  // outside the lock: other sessions keep going
    }
  } catch (...) {
    give_up(std::current_exception());
  }
  std::unique_lock<std::mutex> lock(mutex_);
  ++loads_;
  // Admission: what sessions hold (the catalog's own reference aside) plus this one.
  std::uint64_t held = v->bytes();
  for (const Cached& c : recent_)
    if (c.volume.use_count() > 1 && c.path != path) held += c.volume->bytes();
  if (held > budget_) {
    lock.unlock();
    give_up(std::make_exception_ptr(InvalidArgument(
        "open_volume.name: '" + name + "' (" + std::to_string(v->bytes() >> 20) + " MiB) would take the volumes in use to " +
        std::to_string(held >> 20) + " MiB, over this server's budget of " + std::to_string(budget_ >> 20) + " MiB")));
  }
  recent_.push_front({path, v, sources.files()});
  loading_.erase(path);
  // Evict the least recently used volumes no session holds while over the budget.
  std::uint64_t total = 0;
  for (const Cached& c : recent_) total += c.volume->bytes();
  for (auto it = std::prev(recent_.end()); total > budget_ && it != recent_.begin();) {
    auto prev = std::prev(it);
    if (it->volume.use_count() == 1) {
      total -= it->volume->bytes();
      recent_.erase(it);
    }
    it = prev;
  }
  lock.unlock();
  promise.set_value(v);
  return v;
}

std::string Catalog::for_client(std::string text) const {
  if (dir_.empty()) return text;
  const std::string prefix = dir_ + "/";
  for (std::size_t at = text.find(prefix); at != std::string::npos; at = text.find(prefix, at)) text.erase(at, prefix.size());
  return text;
}

std::uint64_t Catalog::loads() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return loads_;
}

std::uint64_t Catalog::resident_bytes() const {
  std::lock_guard<std::mutex> lock(mutex_);
  std::uint64_t total = 0;
  for (const Cached& c : recent_) total += c.volume->bytes();
  return total;
}

}  // namespace cutaway::server
