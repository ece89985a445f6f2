// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// A DICOM series' planes and the checks that make them one volume (dicom_series.cpp), apart
// from GDCM: dicom.cpp reads the planes' headers and pixels, this decides what they are.

#include <map>
#include <string>
#include <vector>

#include "kernels/core/volume.hpp"
#include "kernels/io/dicom.hpp"
#include "kernels/io/volume_io.hpp"

namespace cutaway::dicom_series {

// One image plane: a slice file, or one frame of an enhanced multi-frame file.
struct Plane {
  std::string file;
  int frame = 0;
  std::string series, modality, description;
  std::string study, study_date, study_description;
  Vec3d position{0, 0, 0};
  double iop[6] = {1, 0, 0, 0, 1, 0};
  double row_spacing = 1, col_spacing = 1;  // PixelSpacing: between rows, between columns
  double thickness = 0;
  int rows = 0, cols = 0;
  bool has_position = false, has_orientation = false;
  // Rescale for enhanced frames (per frame); single-frame files take theirs from the image.
  bool has_rescale = false;
  double slope = 1, intercept = 0;
};

// The planes of one SeriesInstanceUID.
struct SeriesGroup {
  std::vector<Plane> planes;
};

// What a listing says of a series.
DicomSeriesInfo info_of(const std::string& uid, const SeriesGroup& g);
// The series of a folder, one per line, for an error that asks the user to choose.
std::string describe_choices(const std::map<std::string, SeriesGroup>& groups);
// Sorted planes, their volume geometry; VolumeError where they do not make one volume.
VolumeGeometry check_and_sort(const std::string& path, std::vector<Plane>& planes, const ReadOptions& opts);

}  // namespace cutaway::dicom_series
