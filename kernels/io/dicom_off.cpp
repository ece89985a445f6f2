// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The DICOM entry points of a build without GDCM: they say so.

#include "kernels/io/dicom.hpp"
#include "kernels/io/io_util.hpp"

namespace cutaway {

namespace {
const char* kOff = "DICOM is off in this build (GDCM was not found when it was configured: install libgdcm-dev)";
}

bool dicom_supported() { return false; }

bool is_dicom_image_file(const std::string&) { return false; }

std::vector<DicomSeriesInfo> list_dicom_series(const std::string& path) {
  io::fail(VolumeError::Kind::Unsupported, path, kOff);
}

VolumePtr read_dicom(const std::string& path, const ReadOptions&) { io::fail(VolumeError::Kind::Unsupported, path, kOff); }

void set_dicom_isolation(bool) {}

std::string dicom_reader() { return ""; }

}  // namespace cutaway
