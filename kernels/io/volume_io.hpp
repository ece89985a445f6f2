// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "kernels/core/volume.hpp"

namespace cutaway {

struct ReadOptions {
  // Largest voxel buffer a header may ask for; guards against hostile headers and decompression
  // bombs (a .nii.gz of a few KiB can claim terabytes).
  std::uint64_t max_bytes = std::uint64_t(16) << 30;
  // DICOM: the series to read where a folder holds several (SeriesInstanceUID), and how far a
  // slice gap may stray from the series' median gap (a fraction of it; at least 0.005 mm).
  std::string dicom_series;
  double dicom_spacing_tolerance = 0.01;
  // Where set, called once a read knows its size and before it allocates any voxel buffer, with
  // the bytes of host memory it will hold at its peak (raw and converted voxels together; the
  // phantom's float fields). It may throw to refuse the read; it may be called more than once
  // per read, each time with the read's whole peak (not an increment).
  std::function<void(std::uint64_t peak_bytes)> reserve;
};

// While one lives, volume reads on the constructing thread report their progress to `sink`:
// fractions in (0, 1], increasing, at most one per percent. `compressed`: the file is gzip (its
// reading then counts for 30 %, inflating for the rest). Reads on other threads are unaffected.
class ReadProgress {
 public:
  ReadProgress(std::function<void(double)> sink, bool compressed);
  ~ReadProgress();
  ReadProgress(const ReadProgress&) = delete;
  ReadProgress& operator=(const ReadProgress&) = delete;
  // Called by the readers.
  static void file_read(std::uint64_t done, std::uint64_t total);
  static void inflated(std::uint64_t done, std::uint64_t total);
  static void streamed(std::uint64_t done, std::uint64_t total);  // read and inflated at once

 private:
  void report(double f);
  std::function<void(double)> sink_;
  double read_weight_;
  double last_ = 0;
  ReadProgress* outer_;
};

// A file as it was when read: its device, inode, size and modification time. A cache compares
// the stamps of the files a volume came from with theirs now to tell whether its copy is still
// the files' (a file replaced, rewritten or removed since is not).
struct FileStamp {
  std::string path;
  std::uint64_t device = 0, inode = 0, size = 0;
  std::int64_t mtime_ns = 0;
  bool operator==(const FileStamp&) const = default;
};
// The file's (or folder's) stamp now; nothing where it is gone. A folder's stamp changes when a
// file is added to it, removed or renamed.
std::optional<FileStamp> stamp_file(const std::string& path);

// While one lives, the files that volume reads on the constructing thread take their data from
// are recorded, once each, with their stamps as opened.
class ReadSources {
 public:
  ReadSources();
  ~ReadSources();
  ReadSources(const ReadSources&) = delete;
  ReadSources& operator=(const ReadSources&) = delete;
  const std::vector<FileStamp>& files() const { return files_; }
  // Called by the readers for each file they read from.
  static void opened(FileStamp stamp);

 private:
  std::vector<FileStamp> files_;
  ReadSources* outer_;
};

// Reads a volume by its file name: .nii, .nii.gz, .hdr (NIfTI-1/-2), .nrrd, .nhdr, .mha, .mhd,
// .dat (text descriptor of a raw file); a folder, a DICOMDIR or a .dcm file is a DICOM series
// (read_dicom). Throws VolumeError naming the file and the problem.
// Geometry is converted to LPS patient space.
VolumePtr read_volume(const std::string& path, const ReadOptions& opts = {});

VolumePtr read_nifti(const std::string& path, const ReadOptions& opts = {});
// Whether a NIfTI file's header calls it a label map (intent_code NIFTI_INTENT_LABEL, 1002), as
// FSL's and mricron's atlases do; reads the header alone. False for anything that does not read.
bool nifti_is_label_map(const std::string& path);
VolumePtr read_nrrd(const std::string& path, const ReadOptions& opts = {});
VolumePtr read_metaimage(const std::string& path, const ReadOptions& opts = {});
VolumePtr read_dat(const std::string& path, const ReadOptions& opts = {});

// A procedural CT phantom of a torso in HU (i16): air, fat, soft tissue, lungs, liver, kidneys,
// a contrast-filled heart and aorta, spine and ribs. 400 mm field of view on every axis, centred
// on the origin, deterministic for a given size.
VolumePtr make_phantom(int nx, int ny, int nz);

}  // namespace cutaway

namespace cutaway {

// Opens a volume named by `spec`: "phantom:N" (N^3) or "phantom:NXxNYxNZ" for the phantom, each
// size in [1, 2048]; anything else is a path for read_volume, where "PATH?series=UID" picks a
// DICOM series (it overrides opts.dicom_series).
VolumePtr open_volume(const std::string& spec, const ReadOptions& opts = {});

}  // namespace cutaway
