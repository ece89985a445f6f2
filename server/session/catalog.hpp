// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The volumes a server offers: the files of its data directory and the phantom. A name resolves
// only inside the data directory; a volume is loaded once and shared by every session while any
// holds it, and kept (least recently used first out) under a memory budget after the last lets go.
// A kept volume whose files have changed since (rewritten, replaced, removed; for a DICOM folder
// also a file added) is read again on the next open; sessions holding the old copy keep it.

#include <chrono>
#include <cstdint>
#include <functional>
#include <future>
#include <list>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "kernels/core/volume.hpp"
#include "kernels/io/volume_io.hpp"
#include "kernels/io/label_table.hpp"
#include "server/session/pacs_source.hpp"

namespace cutaway::server {

struct VolumeEntry {
  std::string name;  // relative to the data directory, or phantom:N
  std::uint64_t bytes = 0;  // file size (0 for the phantom)
  // "labels": a label map (a NIfTI whose header's intent says so, or any file with a label
  // table beside it); "volume" otherwise (intensities: MRI, CT, a DICOM series, the phantoms).
  std::string kind = "volume";
  // A DICOM series: its modality, description and slice count (empty and 0 for other files).
  std::string modality, description;
  int slices = 0;
  // Its study (StudyInstanceUID, StudyDate YYYYMMDD, StudyDescription; empty where absent), by
  // which clients group series.
  std::string study_uid, study_date, study_description;
};

class Catalog {
 public:
  // data_dir may be empty: only the phantom is offered. budget_bytes bounds every volume kept
  // loaded: an open that would take the volumes sessions hold past it is refused, and volumes no
  // session holds are let go, least recently used first, to stay under it.
  Catalog(std::string data_dir, std::uint64_t budget_bytes = std::uint64_t(8) << 30);

  // The volumes offered, names as UTF-8 (a file name that is not is read as Latin-1, and
  // resolve() maps it back); links are listed by their own names and only where they point
  // inside the data directory. Cached for `list_ttl_s` (one walk serves every session meanwhile).
  std::vector<VolumeEntry> list() const;
  void set_list_ttl(double seconds) { list_ttl_s_ = seconds; }
  // Throws InvalidArgument for a name outside the data directory or of no known format, and
  // VolumeError for a file that will not read.
  // `progress`, when given, hears the read's progress (fractions, on this thread) of a volume
  // not yet loaded.
  VolumePtr open(const std::string& name, const std::function<void(double)>& progress = {});
  // The names of the labels of label map `name`, from the table beside its file
  // (io::read_label_table_beside); null for phantoms, PACS series, DICOM and maps without one.
  std::shared_ptr<const io::LabelTable> label_table(const std::string& name) const;
  std::uint64_t loads() const;
  // Bytes of the volumes loaded now (held by a session or kept under the budget).
  std::uint64_t resident_bytes() const;

  // The path a name resolves to, or throws InvalidArgument ("phantom:N" and "pacs:STUDY/SERIES"
  // resolve to themselves).
  std::string resolve(const std::string& name) const;

  // `text` with the data directory's path taken off the names of files in it ("/srv/data/a/b.nii:
  // ..." becomes "a/b.nii: ..."), for messages to clients.
  std::string for_client(std::string text) const;

  // The PACS that "pacs:STUDY_UID/SERIES_UID" names are fetched from (none: such names are
  // refused). Set before sessions start.
  void set_pacs(std::shared_ptr<PacsSource> pacs) { pacs_ = std::move(pacs); }
  PacsSource* pacs() const { return pacs_.get(); }

 private:
  std::vector<VolumeEntry> walk() const;
  std::string dir_;
  std::uint64_t budget_;
  mutable std::mutex mutex_;
  std::uint64_t reserved_ = 0;  // host memory reserved by the reads in progress (their peaks)
  mutable std::mutex list_mutex_;  // one listing at a time; the others take its result
  mutable std::optional<std::vector<VolumeEntry>> listed_;
  mutable std::chrono::steady_clock::time_point listed_at_;
  double list_ttl_s_ = 2;
  struct Cached {
    std::string path;
    VolumePtr volume;
    std::vector<FileStamp> sources;  // the files it was read from, as they were
  };
  std::list<Cached> recent_;  // most recent first
  std::map<std::string, std::shared_future<VolumePtr>> loading_;  // files being read now
  std::uint64_t loads_ = 0;
  std::shared_ptr<PacsSource> pacs_;
};

}  // namespace cutaway::server
