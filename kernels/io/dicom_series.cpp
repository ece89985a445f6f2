// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// A DICOM series' planes made one volume (dicom_series.hpp): the listing's summary, the choice of
// series, and check_and_sort, which refuses what is not one regular volume (kernels/io/dicom.cpp's
// header says why). No GDCM here.
#include "kernels/io/dicom_series.hpp"

#include <algorithm>
#include <cmath>
#include <set>

#include "kernels/io/io_util.hpp"

namespace cutaway::dicom_series {

using io::fail;
using Kind = VolumeError::Kind;

DicomSeriesInfo info_of(const std::string& uid, const SeriesGroup& g) {
  std::set<std::string> files;
  for (const Plane& p : g.planes) files.insert(p.file);
  const Plane& p = g.planes.front();
  DicomSeriesInfo info;
  info.uid = uid;
  info.modality = p.modality;
  info.description = p.description;
  info.study_uid = p.study;
  info.study_date = p.study_date;
  info.study_description = p.study_description;
  info.slices = int(g.planes.size());
  info.files = int(files.size());
  info.columns = p.cols;
  info.rows = p.rows;
  return info;
}

std::string describe_choices(const std::map<std::string, SeriesGroup>& groups) {
  std::string s;
  for (const auto& [uid, g] : groups) {
    const DicomSeriesInfo i = info_of(uid, g);
    s += "\n  " + uid + " (" + (i.modality.empty() ? "?" : i.modality) + ", " + std::to_string(i.slices) + " slice(s))";
  }
  return s;
}

namespace {
Vec3d vec(const double* v) { return {v[0], v[1], v[2]}; }
}  // namespace

VolumeGeometry check_and_sort(const std::string& path, std::vector<Plane>& planes, const ReadOptions& opts) {
  const Plane& p0 = planes.front();
  if (!p0.has_orientation || !p0.has_position)
    fail(Kind::BadHeader, path, "slices without ImagePositionPatient / ImageOrientationPatient: no patient geometry");
  Vec3d r = vec(p0.iop), c = vec(p0.iop + 3);
  if (std::abs(length(r) - 1) > 1e-3 || std::abs(length(c) - 1) > 1e-3 || std::abs(dot(r, c)) > 1e-3)
    fail(Kind::BadHeader, path, "ImageOrientationPatient is not two perpendicular unit vectors");
  r = r / length(r);
  c = c / length(c);
  const Vec3d n = cross(r, c) / length(cross(r, c));
  for (const Plane& p : planes) {
    if (!p.has_orientation || !p.has_position) fail(Kind::BadHeader, path, "a slice has no position or orientation");
    if (p.rows != p0.rows || p.cols != p0.cols)
      fail(Kind::BadData, path, "slices of different sizes (" + std::to_string(p0.cols) + "x" + std::to_string(p0.rows) +
                                    " and " + std::to_string(p.cols) + "x" + std::to_string(p.rows) + "): not one volume");
    for (int k = 0; k < 6; ++k)
      if (std::abs(p.iop[k] - p0.iop[k]) > 1e-4)
        fail(Kind::BadData, path,
             "slices do not share one orientation (radial or multi-planar acquisitions are not a volume)");
    if (std::abs(p.row_spacing - p0.row_spacing) > 1e-4 * p0.row_spacing ||
        std::abs(p.col_spacing - p0.col_spacing) > 1e-4 * p0.col_spacing)
      fail(Kind::BadData, path, "slices with different pixel spacings: not one volume");
  }
  std::stable_sort(planes.begin(), planes.end(),
                   [&](const Plane& a, const Plane& b) { return dot(a.position, n) < dot(b.position, n); });
  VolumeGeometry g;
  g.dims = {p0.cols, p0.rows, std::int64_t(planes.size())};
  g.spacing = {p0.col_spacing, p0.row_spacing, p0.thickness > 0 ? p0.thickness : 1.0};
  g.origin = planes.front().position;
  g.direction = Mat3d::from_columns(r, c, n);
  if (planes.size() == 1) return g;
  std::vector<double> gaps;
  for (std::size_t i = 0; i + 1 < planes.size(); ++i) {
    const Vec3d o = planes[i + 1].position - planes[i].position;
    const double along = dot(o, n);
    if (along < 1e-3)
      fail(Kind::BadData, path,
           "two slices at one position (" + std::to_string(dot(planes[i].position, n)) + " mm along the normal): duplicates");
    gaps.push_back(along);
  }
  std::vector<double> sorted = gaps;
  std::nth_element(sorted.begin(), sorted.begin() + std::ptrdiff_t(sorted.size() / 2), sorted.end());
  const double median = sorted[sorted.size() / 2];
  const double tol = std::max(0.005, opts.dicom_spacing_tolerance * median);
  for (std::size_t i = 0; i < gaps.size(); ++i) {
    if (std::abs(gaps[i] - median) > tol)
      fail(Kind::BadData, path,
           "irregular slice spacing: slices " + std::to_string(i + 1) + " and " + std::to_string(i + 2) + " are " +
               std::to_string(gaps[i]) + " mm apart, the series' spacing is " + std::to_string(median) +
               " mm (tolerance " + std::to_string(tol) + " mm); irregular series are refused, not resampled");
    const Vec3d o = planes[i + 1].position - planes[i].position;
    const double lateral = length(o - n * dot(o, n));
    if (lateral > tol)
      fail(Kind::BadData, path,
           "slice offsets are not along the slice normal (" + std::to_string(lateral) +
               " mm sideways): a gantry tilt or a sheared series, refused");
  }
  g.spacing[2] = (dot(planes.back().position, n) - dot(planes.front().position, n)) / double(planes.size() - 1);
  return g;
}

}  // namespace cutaway::dicom_series
