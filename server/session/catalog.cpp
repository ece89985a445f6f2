// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/session/catalog.hpp"

#include <algorithm>
#include <filesystem>
#include <future>
#include <map>

#include "kernels/core/error.hpp"
#include "kernels/core/text.hpp"
#include "kernels/io/dicom.hpp"
#include "kernels/io/io_util.hpp"
#include "kernels/io/volume_io.hpp"
#include "kernels/io/label_table.hpp"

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

// The on-disk path under `dir` of a name as list() shows it: each component that does not exist
// as written is looked up among its folder's entries by its UTF-8 form (a Latin-1 file name
// "caf\xe9.nii" is listed, and opened, as "café.nii"). The name itself where nothing matches.
fs::path on_disk(const fs::path& dir, const fs::path& rel) {
  fs::path at = dir, out;
  std::error_code ec;
  for (const fs::path& part : rel) {
    fs::path next = at / part;
    if (!fs::exists(fs::symlink_status(next, ec)) && part != "." && part != "..")
      for (fs::directory_iterator it(at, ec), end; !ec && it != end; it.increment(ec))
        if (to_utf8(it->path().filename().string()) == part.string()) {
          next = it->path();
          break;
        }
    out /= next.filename();
    at = next;
  }
  return out;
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
    if (!pacs_) throw PacsError("this server has no PACS (start it with --pacs-url URL)");
    const std::size_t slash = name.find('/');
    if (slash == std::string::npos || !is_dicom_uid(name.substr(5, slash - 5)) || !is_dicom_uid(name.substr(slash + 1)))
      throw InvalidArgument("write pacs:STUDY_UID/SERIES_UID (DICOM UIDs: digits and dots)");
    return name;
  }
  if (dir_.empty()) throw InvalidArgument("this server has no data directory (only phantom:N)");
  if (name.empty() || name.find('\0') != std::string::npos) throw InvalidArgument("empty or not text");
  // "FOLDER?series=UID": one series of a DICOM folder (unless a file is named so).
  std::error_code exists_ec;
  const std::size_t q = fs::exists(on_disk(dir_, name), exists_ec) ? std::string::npos : name.find("?series=");
  const std::string series = q == std::string::npos ? std::string() : name.substr(q);
  const fs::path given = fs::path(q == std::string::npos ? name : name.substr(0, q));
  if (given.is_absolute()) throw InvalidArgument("must be relative to the data directory");
  const fs::path p = on_disk(dir_, given);
  // Inside the data directory after resolving "..", links and all.
  const auto within = io::path_within(dir_, p.string());
  if (!within) throw InvalidArgument("'" + name + "' is outside the data directory");
  std::string s = *within;
  while (s.size() > 1 && s.back() == '/') s.pop_back();  // "sub/.." of a missing sub: the folder and a slash
  if (s == dir_) throw InvalidArgument("'" + name + "' is the data directory itself, not a volume in it");
  if (!known_format(s) && !dicom_name(s))
    throw InvalidArgument("'" + name + "' is not a volume format this server reads");
  return s + series;
}

std::shared_ptr<const io::LabelTable> Catalog::label_table(const std::string& name) const {
  if (name.empty() || name.rfind("phantom:", 0) == 0 || name.rfind("pacs:", 0) == 0) return nullptr;
  const std::string path = resolve(name);
  if (path.find("?series=") != std::string::npos || !fs::is_regular_file(path)) return nullptr;
  auto t = std::make_shared<const io::LabelTable>(io::read_label_table_beside(path, dir_));
  return t->empty() ? nullptr : t;
}

std::vector<VolumeEntry> Catalog::list() const {
  // Many sessions listing at once (every web client lists on connect) share one walk of the
  // folder: a DICOM folder costs a reader process per listing.
  std::lock_guard<std::mutex> lock(list_mutex_);
  const auto now = std::chrono::steady_clock::now();
  if (listed_ && now - listed_at_ < std::chrono::milliseconds(std::int64_t(list_ttl_s_ * 1000))) return *listed_;
  listed_ = walk();
  listed_at_ = std::chrono::steady_clock::now();
  return *listed_;
}

namespace {
VolumeEntry entry(std::string name, std::uint64_t bytes, std::string kind) {
  VolumeEntry e;
  e.name = std::move(name);
  e.bytes = bytes;
  e.kind = std::move(kind);
  return e;
}
}  // namespace

std::vector<VolumeEntry> Catalog::walk() const {
  std::vector<VolumeEntry> out;
  std::map<std::string, std::uint64_t> dicom;  // folders holding DICOM files, their bytes
  if (!dir_.empty()) {
    std::error_code ec;
    for (fs::recursive_directory_iterator it(dir_, fs::directory_options::skip_permission_denied, ec), end; it != end;
         it.increment(ec)) {
      if (ec) break;
      if (!it->is_regular_file(ec)) continue;
      // The name as found here (never where a link points), and only what resolve() would open:
      // a link to a file outside the data directory is not offered.
      const std::string rel = it->path().lexically_relative(dir_).string();
      if (!io::path_within(dir_, rel)) continue;
      // Names that read as the built-in ones cannot be opened as files: not offered.
      if (rel.rfind("phantom:", 0) == 0 || rel.rfind("pacs:", 0) == 0) continue;
      if (known_format(rel) && rel.find(".img") == std::string::npos) {
        const std::string path = it->path().string();
        const bool nifti = rel.find(".nii") != std::string::npos || rel.find(".hdr") != std::string::npos;
        const bool labels = (nifti && nifti_is_label_map(path)) || !io::read_label_table_beside(path, dir_).empty();
        out.push_back(entry(to_utf8(rel), std::uint64_t(it->file_size(ec)), labels ? "labels" : "volume"));
      }
      else if (dicom_supported() && is_dicom_image_file(it->path().string()))
        dicom[it->path().parent_path().lexically_relative(dir_).string()] += std::uint64_t(it->file_size(ec));
    }
  }
  // A folder of DICOM files is one entry per series it holds (where this build reads DICOM).
  for (const auto& [folder, bytes] : dicom) {
    try {
      const std::vector<DicomSeriesInfo> series = list_dicom_series((fs::path(dir_) / folder).string());
      for (const DicomSeriesInfo& info : series) {
        VolumeEntry e = entry(to_utf8(series.size() == 1 ? folder : folder + "?series=" + info.uid), bytes / series.size(), "volume");
        e.modality = to_utf8(info.modality);
        e.description = to_utf8(info.description);
        e.slices = info.slices;
        e.study_uid = to_utf8(info.study_uid);
        e.study_date = to_utf8(info.study_date);
        e.study_description = to_utf8(info.study_description);
        out.push_back(std::move(e));
      }
    } catch (const VolumeError&) {
      // Files that make no series are not offered.
    }
  }
  std::sort(out.begin(), out.end(), [](const VolumeEntry& a, const VolumeEntry& b) { return a.name < b.name; });
  for (const char* p : {"phantom:128", "phantom:256"}) out.push_back(entry(p, 0, "volume"));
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
  // Host memory at the read's peak counts too, before anything is allocated: what sessions hold,
  // what other reads have reserved, and this read's peak (raw and converted voxels at once)
  // must fit the budget together.
  std::uint64_t reserved = 0;
  struct Release {
    Catalog& c;
    std::uint64_t& r;
    ~Release() {
      std::lock_guard<std::mutex> l(c.mutex_);
      c.reserved_ -= r;
    }
  } release{*this, reserved};
  limits.reserve = [&](std::uint64_t peak) {
    std::lock_guard<std::mutex> l(mutex_);
    std::uint64_t held = 0;
    for (const Cached& c : recent_)
      if (c.volume.use_count() > 1) held += c.volume->bytes();
    const std::uint64_t others = reserved_ - reserved;
    if (held + others + peak > budget_)
      throw VolumeError(VolumeError::Kind::TooLarge, name,
                        "reading it needs " + std::to_string(peak >> 20) + " MiB at its peak; with " +
                            std::to_string((held + others) >> 20) + " MiB in use or being read that is over this server's budget of " +
                            std::to_string(budget_ >> 20) + " MiB (--gpu-memory-budget-mib)");
    reserved_ = reserved_ - reserved + peak;  // this read's whole peak replaces what it had reserved
    reserved = peak;
  };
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
    give_up(std::make_exception_ptr(VolumeError(
        VolumeError::Kind::TooLarge, name,
        std::to_string(v->bytes() >> 20) + " MiB would take the volumes in use to " + std::to_string(held >> 20) +
            " MiB, over this server's budget of " + std::to_string(budget_ >> 20) + " MiB (--gpu-memory-budget-mib)")));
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
  if (!dir_.empty()) {
    const std::string prefix = dir_ + "/";
    for (std::size_t at = text.find(prefix); at != std::string::npos; at = text.find(prefix, at)) text.erase(at, prefix.size());
    // The folder itself (a message about the data directory): "." to a client.
    for (std::size_t at = text.find(dir_); at != std::string::npos; at = text.find(dir_, at)) text.replace(at, dir_.size(), ".");
  }
  return to_utf8(text);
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
