// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// DICOM series (through GDCM, an optional dependency: without it these report that DICOM is off).

#include <string>
#include <vector>

#include "kernels/io/volume_io.hpp"

namespace cutaway {

// True when this build reads DICOM (GDCM was found at configure time).
bool dicom_supported();

// What a viewer needs to tell series apart; no patient attribute.
struct DicomSeriesInfo {
  std::string uid, modality, description;
  // Its study: StudyInstanceUID, StudyDate (YYYYMMDD as written) and StudyDescription; empty
  // where the files lack them.
  std::string study_uid, study_date, study_description;
  int slices = 0, files = 0, columns = 0, rows = 0;
};

// A DICOM Part 10 file that may hold an image: "DICM" after the preamble and a file meta group
// that is whole and names no directory (DICOMDIR). Only such files are handed to GDCM. False
// without GDCM.
bool is_dicom_image_file(const std::string& path);

// The image series under a folder (recursively; a DICOMDIR stands for its folder) or in one file.
std::vector<DicomSeriesInfo> list_dicom_series(const std::string& path);

// One series as a volume in LPS patient space: the only series under `path`, or
// opts.dicom_series. Slices are sorted along their normal; the series must be one volume (one
// size, pixel spacing and orientation; no duplicate positions; offsets along the normal; regular
// spacing within opts.dicom_spacing_tolerance of the median gap), else VolumeError says which
// rule failed. Rescale slope and intercept per slice (CT in HU), signed and unsigned pixels,
// MONOCHROME1 (inverted so that high values are bright), enhanced multi-frame images (per-frame
// planes and rescales) and single slices (spacing from the slice thickness).
//
// GDCM runs in a child process (cutaway-dicom-reader, found beside the running program, or at
// $CUTAWAY_DICOM_READER): a file that makes it abort, fault, hang or allocate past the limit is
// this call's VolumeError naming that file, and the caller's process goes on. Where no reader
// is found (or isolation is off) GDCM runs in this process.
VolumePtr read_dicom(const std::string& path, const ReadOptions& opts = {});

// Whether read_dicom and list_dicom_series use the child process (default on); the fuzzers turn
// it off to find what the child would die of.
void set_dicom_isolation(bool on);
// The reader they start: its path, or empty where it runs in this process.
std::string dicom_reader();

}  // namespace cutaway
