// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// DICOM series through GDCM, against real files from Debian packages and copies made from them
// by tests/make_dicom_fixtures.py (the DicomFixtures test): pydicom's CT5N and CT2, series that
// break one rule each, compressed copies, a full MR series made from mricron's ch2.nii.gz with
// niftitodicom, and nibabel's enhanced multi-frame MPRAGE. Expected values come from pydicom
// (independently of GDCM) or from the files' headers, as noted.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <filesystem>
#include <map>
#include <set>

#include "kernels/core/camera.hpp"
#include "kernels/core/error.hpp"
#include "kernels/core/transfer_function.hpp"
#include "kernels/io/dicom.hpp"
#include "kernels/render/renderer.hpp"
#include "server/session/catalog.hpp"
#include "tests/test_util.hpp"

namespace cutaway {
namespace {

const std::string kFixtures = CUTAWAY_DICOM_FIXTURES;

// DICOM tests need GDCM and the fixtures; the test command (CUTAWAY_REQUIRE_DICOM=1) insists.
#define REQUIRE_DICOM()                                                                                  \
  do {                                                                                                   \
    const char* req = std::getenv("CUTAWAY_REQUIRE_DICOM");                                              \
    const bool must = req && std::strcmp(req, "1") == 0;                                                 \
    if (!dicom_supported()) {                                                                            \
      if (must) FAIL() << "CUTAWAY_REQUIRE_DICOM=1 but this build has no GDCM";                          \
      GTEST_SKIP() << "DICOM test skipped: built without GDCM (apt-get install libgdcm-dev libgdcm-tools)"; \
    }                                                                                                    \
    if (!test::file_exists(kFixtures + "/ct5n")) {                                                       \
      if (must) FAIL() << kFixtures << " missing: run through ctest (DicomFixtures makes it)";           \
      GTEST_SKIP() << "DICOM test skipped: no fixtures in " << kFixtures << " (run through ctest)";      \
    }                                                                                                    \
  } while (0)

std::string fixture(const std::string& name) { return kFixtures + "/" + name; }

// The studies of the fixtures' two source series, as make_dicom_fixtures.py read them with pydicom.
struct StudyFields {
  std::string ct5n_uid, ct5n_date, ct2_uid, ct2_date, ct2_description;
};
StudyFields study_fields() {
  std::ifstream in(fixture("study_fields.txt"));
  StudyFields f;
  for (std::string* s : {&f.ct5n_uid, &f.ct5n_date, &f.ct2_uid, &f.ct2_date, &f.ct2_description}) std::getline(in, *s);
  EXPECT_FALSE(f.ct5n_uid.empty() || f.ct2_uid.empty() || f.ct5n_uid == f.ct2_uid) << "study_fields.txt";
  return f;
}

VolumeError::Kind error_kind(const std::string& path, const ReadOptions& o = {}) {
  try {
    read_dicom(path, o);
  } catch (const VolumeError& e) {
    return e.kind();
  }
  ADD_FAILURE() << path << " was read, but must be refused";
  return VolumeError::Kind::Io;
}

std::string error_text(const std::string& path, const ReadOptions& o = {}) {
  try {
    read_dicom(path, o);
  } catch (const VolumeError& e) {
    return e.what();
  }
  return "(read)";
}

double voxel_sum(const Volume& v) {
  double s = 0;
  const auto& d = v.dims();
  for (std::int64_t k = 0; k < d[2]; ++k)
    for (std::int64_t j = 0; j < d[1]; ++j)
      for (std::int64_t i = 0; i < d[0]; ++i) s += v.value(i, j, k);
  return s;
}

// Dimensions exactly; spacing and origin (mm) within the tolerances.
void expect_grid(const VolumeGeometry& g, std::array<std::int64_t, 3> dims, Vec3d spacing, double spacing_tol, Vec3d origin,
                 double origin_tol) {
  EXPECT_EQ(g.dims, dims);
  for (int a = 0; a < 3; ++a) {
    EXPECT_NEAR(g.spacing[a], spacing[a], spacing_tol) << "axis " << a;
    EXPECT_NEAR(g.origin[a], origin[a], origin_tol) << "axis " << a;
  }
}

// CT5N: 5 axial slices of 16x16, 0.488281 mm pixels, 2.5 mm apart, stored from the top down,
// intercept -1024. Sorted ascending along the normal (+z, superior), the lowest slice at
// z = -1.2375 mm comes first. Values from pydicom: sum -177320 HU, range [-888, 85], voxel
// (i=3, j=5, k=0) -156, (12, 10, 4) -820, (0, 0, 2) -49.
void expect_ct5n(const Volume& v, const std::string& what) {
  SCOPED_TRACE(what);
  const VolumeGeometry& g = v.geometry();
  expect_grid(g, {16, 16, 5}, {0.488281, 0.488281, 2.5}, 1e-4, {-72.199997, -143.0, -1.2375}, 1e-5);
  EXPECT_NEAR(g.direction.m[2][2], 1.0, 1e-9);
  EXPECT_EQ(v.type(), ScalarType::I16);  // integer HU stay integer
  EXPECT_EQ(v.units(), "HU");
  EXPECT_EQ(voxel_sum(v), -177320);
  EXPECT_EQ(v.min_value(), -888);
  EXPECT_EQ(v.max_value(), 85);
  EXPECT_EQ(v.value(3, 5, 0), -156);
  EXPECT_EQ(v.value(12, 10, 4), -820);
  EXPECT_EQ(v.value(0, 0, 2), -49);
}

TEST(Dicom, CT5NSortedAlongTheNormalInHU) {
  REQUIRE_DICOM();
  expect_ct5n(*read_dicom(fixture("ct5n")), "folder");
  // The same through the generic entry points (a folder is a series).
  expect_ct5n(*open_volume(fixture("ct5n")), "open_volume");
}

// pydicom's DICOMDIR stands for its folder: the series under it are listed, and CT5N among them
// opens by its UID. Unsigned pixels of the same values read the same.
TEST(Dicom, ADicomdirAndUnsignedPixels) {
  REQUIRE_DICOM();
  const std::string dicomdir = std::string(test::kPydicomData) + "/DICOMDIR";
  CUTAWAY_REQUIRE_FILE(dicomdir, "python3-pydicom");
  const std::vector<DicomSeriesInfo> all = list_dicom_series(dicomdir);
  EXPECT_GT(all.size(), 5u);
  std::string ct5n;
  for (const DicomSeriesInfo& s : all)
    if (s.modality == "CT" && s.slices == 5) ct5n = s.uid;
  ASSERT_FALSE(ct5n.empty());
  ReadOptions o;
  o.dicom_series = ct5n;
  expect_ct5n(*read_dicom(dicomdir, o), "through the DICOMDIR");
  expect_ct5n(*read_dicom(fixture("ct5n_unsigned")), "unsigned pixels");
}

TEST(Dicom, CompressedCopiesDecodeToTheSameVoxels) {
  REQUIRE_DICOM();
  for (const char* c : {"jpeg", "jpegls", "j2k", "rle"}) {
    const std::string f = fixture(std::string("ct5n_") + c);
    CUTAWAY_REQUIRE_FILE(f, "libgdcm-tools");
    expect_ct5n(*read_dicom(f), c);
  }
}

TEST(Dicom, SpacingToleranceBothSides) {
  REQUIRE_DICOM();
  // One slice 0.02 mm off: within 1 % of 2.5 mm; read, with the mean spacing.
  const VolumePtr v = read_dicom(fixture("ct5n_within"));
  EXPECT_EQ(v->dims()[2], 5);
  EXPECT_NEAR(v->geometry().spacing.z, 2.5, 1e-3);
  // 0.05 mm off: beyond it, refused with the reason.
  EXPECT_EQ(error_kind(fixture("ct5n_beyond")), VolumeError::Kind::BadData);
  EXPECT_NE(error_text(fixture("ct5n_beyond")).find("irregular slice spacing"), std::string::npos);
  // A looser tolerance accepts it.
  ReadOptions loose;
  loose.dicom_spacing_tolerance = 0.05;
  EXPECT_EQ(read_dicom(fixture("ct5n_beyond"), loose)->dims()[2], 5);
}

TEST(Dicom, WhatIsNotOneVolumeIsRefused) {
  REQUIRE_DICOM();
  EXPECT_NE(error_text(fixture("ct5n_duplicate")).find("duplicates"), std::string::npos);
  EXPECT_NE(error_text(fixture("ct5n_tilt")).find("gantry tilt"), std::string::npos);
  EXPECT_EQ(error_kind(fixture("ct5n_noposition")), VolumeError::Kind::BadHeader);
  EXPECT_NE(error_text(fixture("ct5n_noposition")).find("no position"), std::string::npos);
  // A file cut short: an error naming it, no volume.
  const std::string cut = error_text(fixture("ct5n_truncated"));
  EXPECT_NE(cut.find("slice002.dcm"), std::string::npos) << cut;
  // pydicom's CT2: a gap of 202.5 mm among 1.25 mm steps.
  const std::string ct2 = std::string(test::kPydicomData) + "/77654033/CT2";
  CUTAWAY_REQUIRE_FILE(ct2, "python3-pydicom");
  EXPECT_NE(error_text(ct2).find("irregular slice spacing"), std::string::npos);
  // MR700: radial slices, each its own orientation.
  const std::string mr700 = std::string(test::kPydicomData) + "/98892003/MR700";
  EXPECT_NE(error_text(mr700).find("one orientation"), std::string::npos);
  // Not DICOM at all, and no such folder.
  EXPECT_EQ(error_kind(std::string(CUTAWAY_SOURCE_DIR) + "/docs"), VolumeError::Kind::BadData);
  EXPECT_EQ(error_kind(fixture("no-such-series")), VolumeError::Kind::NotFound);
}

// The inputs fuzz_dicom found that crash, abort or exhaust memory inside GDCM (or in this
// reader): each is refused with a typed error naming its cause, before GDCM reads it or from what
// GDCM read, in every build (the ASan build too), not only in the fuzz runs.
TEST(Dicom, FilesThatBreakGdcmAreRefusedBeforeIt) {
  REQUIRE_DICOM();
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(CUTAWAY_SOURCE_DIR) / "tests/fuzz/regressions/dicom";
  const std::map<std::string, std::string> expect = {
      {"gdcm-allocates-declared-length.dcm", "runs past the end of the file"},
      {"gdcm-asserts-at-the-end-of-the-meta-group.dcm", "no data set follows the file meta information"},
      {"gdcm-asserts-on-a-sequence-in-the-meta-group.dcm", "file meta information (group 0002) is malformed"},
      {"gdcm-asserts-on-an-implicit-meta-element-past-the-end.dcm", "file meta information (group 0002) is malformed"},
      {"gdcm-asserts-on-a-delimiter-with-a-length.dcm", "runs past the end of the file"},
      {"gdcm-asserts-samples-per-pixel.dcm", "runs past the end of the file"},  // now refused before its pixel description is checked
      {"gdcm-reads-an-unknown-vr-as-implicit.dcm", "runs past the end of the file"},
      {"gdcm-rereads-big-endian-as-little-endian.dcm", "runs past the end of the file"},
      {"gdcm-overreads-short-native-pixel-data.dcm", "the image needs"},
      {"unknown-photometric-interpretation.dcm", "photometric interpretation (unknown)"},
  };
  std::set<std::string> seen;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    seen.insert(name);
    const auto it = expect.find(name);
    if (it == expect.end()) {
      ADD_FAILURE() << name << ": a regression input this test does not know";
      continue;
    }
    const std::string text = error_text(entry.path().string());
    EXPECT_NE(text.find(it->second), std::string::npos) << name << ": " << text;
    EXPECT_NE(text.find(name), std::string::npos) << "the error names the file: " << text;
  }
  EXPECT_EQ(seen.size(), expect.size());
}

// GDCM runs in a child process: the files that still make it abort, fault or allocate gigabytes
// (tests/fuzz/known/dicom, found by fuzz_dicom) are each that load's error, naming the file, and
// this process goes on. The same series read through the child and in this process agree.
TEST(Dicom, AFileThatStopsGdcmIsThatLoadsErrorNotTheProcesss) {
  REQUIRE_DICOM();
  ASSERT_FALSE(dicom_reader().empty()) << "cutaway-dicom-reader is built with the tests";
  namespace fs = std::filesystem;
  int files = 0;
  for (const auto& entry : fs::directory_iterator(fs::path(CUTAWAY_SOURCE_DIR) / "tests/fuzz/known/dicom")) {
    ++files;
    const std::string name = entry.path().filename().string();
    try {
      read_dicom(entry.path().string());
      ADD_FAILURE() << name << " was read";
    } catch (const VolumeError& e) {
      const std::string text = e.what();
      EXPECT_NE(text.find(name), std::string::npos) << text;
      EXPECT_TRUE(text.find("GDCM failed on this file") != std::string::npos || text.find("(corrupt") != std::string::npos ||
                  text.find("more memory than") != std::string::npos || text.find("could not") != std::string::npos ||
                  text.find("no DICOM images") != std::string::npos)
          << name << ": " << text;
    }
  }
  EXPECT_GE(files, 8);

  // A real series, both ways: the same voxels, geometry, type and sources.
  const auto read_both = [](const std::string& path) {
    ReadSources child_sources;
    const VolumePtr child = read_dicom(path);
    set_dicom_isolation(false);
    ReadSources here_sources;
    const VolumePtr here = read_dicom(path);
    set_dicom_isolation(true);
    EXPECT_EQ(child->dims(), here->dims());
    EXPECT_EQ(child->type(), here->type());
    EXPECT_EQ(child->units(), here->units());
    EXPECT_EQ(child->name(), here->name());
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(child->geometry().spacing[i], here->geometry().spacing[i]);
      EXPECT_EQ(child->geometry().origin[i], here->geometry().origin[i]);
      for (int j = 0; j < 3; ++j) EXPECT_EQ(child->geometry().direction.m[i][j], here->geometry().direction.m[i][j]);
    }
    ASSERT_EQ(child->bytes(), here->bytes());
    EXPECT_EQ(std::memcmp(child->data(), here->data(), here->bytes()), 0);
    EXPECT_EQ(child_sources.files(), here_sources.files());
    EXPECT_EQ(child->min_value(), here->min_value());
    EXPECT_EQ(child->max_value(), here->max_value());
  };
  read_both(fixture("ct5n"));
  read_both(fixture("ct5n_mono1"));
  // Listing too, and progress crosses over (a fraction, rising, ending at 1).
  const auto listed = list_dicom_series(std::string(test::kPydicomData) + "/DICOMDIR");
  set_dicom_isolation(false);
  const auto here = list_dicom_series(std::string(test::kPydicomData) + "/DICOMDIR");
  set_dicom_isolation(true);
  ASSERT_EQ(listed.size(), here.size());
  for (std::size_t i = 0; i < here.size(); ++i) {
    EXPECT_EQ(listed[i].uid, here[i].uid);
    EXPECT_EQ(listed[i].slices, here[i].slices);
    EXPECT_EQ(listed[i].rows, here[i].rows);
    EXPECT_EQ(listed[i].study_uid, here[i].study_uid);
    EXPECT_EQ(listed[i].study_date, here[i].study_date);
    EXPECT_EQ(listed[i].study_description, here[i].study_description);
  }
  std::vector<double> seen;
  {
    ReadProgress progress([&](double f) { seen.push_back(f); }, false);
    read_dicom(fixture("ct5n"));
  }
  ASSERT_FALSE(seen.empty());
  EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end()));
  EXPECT_DOUBLE_EQ(seen.back(), 1.0);
}

TEST(Dicom, SeveralSeriesInAFolderMustBeChosen) {
  REQUIRE_DICOM();
  std::ifstream uids(fixture("series_uids.txt"));
  std::string ct5n, ct2;
  std::getline(uids, ct5n);
  std::getline(uids, ct2);
  const StudyFields study = study_fields();
  const std::vector<DicomSeriesInfo> list = list_dicom_series(fixture("two_series"));
  ASSERT_EQ(list.size(), 2u);
  for (const DicomSeriesInfo& s : list) {
    EXPECT_EQ(s.modality, "CT");
    EXPECT_EQ(s.columns, 16);
    EXPECT_EQ(s.slices, s.uid == ct5n ? 5 : 4);
    // Each series with its own study (pydicom's two folders are two patients' studies).
    EXPECT_EQ(s.study_uid, s.uid == ct5n ? study.ct5n_uid : study.ct2_uid);
    EXPECT_EQ(s.study_date, s.uid == ct5n ? study.ct5n_date : study.ct2_date);
    if (s.uid != ct5n) EXPECT_EQ(s.study_description, study.ct2_description);
  }
  const std::string why = error_text(fixture("two_series"));
  EXPECT_NE(why.find("2 series"), std::string::npos) << why;
  EXPECT_NE(why.find(ct5n), std::string::npos) << why;  // the choices are listed
  ReadOptions o;
  o.dicom_series = ct5n;
  expect_ct5n(*read_dicom(fixture("two_series"), o), "chosen by UID");
  expect_ct5n(*open_volume(fixture("two_series") + "?series=" + ct5n), "PATH?series=UID");
  o.dicom_series = "1.2.3.4";
  EXPECT_EQ(error_kind(fixture("two_series"), o), VolumeError::Kind::NotFound);
}

TEST(Dicom, Monochrome1RescalePerSliceAndASingleSlice) {
  REQUIRE_DICOM();
  const VolumePtr plain = read_dicom(fixture("ct5n"));
  // MONOCHROME1: stored values inverted within the 16 stored bits (signed data: negated), so
  // bright stays high: HU' = -(stored) - 1024 = -(HU + 1024) - 1024.
  const VolumePtr m1 = read_dicom(fixture("ct5n_mono1"));
  EXPECT_EQ(m1->value(3, 5, 0), -(plain->value(3, 5, 0) + 1024) - 1024);
  // One slice (the lowest) with slope 2: float volume, that slice doubled before the intercept.
  const VolumePtr rs = read_dicom(fixture("ct5n_rescale"));
  EXPECT_EQ(rs->type(), ScalarType::F32);
  EXPECT_EQ(rs->value(3, 5, 0), 2 * (plain->value(3, 5, 0) + 1024) - 1024);
  EXPECT_EQ(rs->value(12, 10, 4), plain->value(12, 10, 4));
  // A single slice: one plane, spacing from its 2.5 mm slice thickness.
  const VolumePtr one = read_dicom(fixture("ct5n_single"));
  EXPECT_EQ(one->dims()[2], 1);
  EXPECT_NEAR(one->geometry().spacing.z, 2.5, 1e-6);
  EXPECT_EQ(one->value(3, 5, 0), plain->value(3, 5, 1));
}

// nibabel's enhanced multi-frame MPRAGE (geometry only): 176 frames of 256x256 whose planes come from the
// per-frame functional groups (headers, read with pydicom): the first plane at (92.709, -125.128,
// 136.495), 1 mm pixels, frames 1 mm apart along the normal (-0.9994, 0, 0.0339).
TEST(Dicom, EnhancedMultiFrameGeometry) {
  REQUIRE_DICOM();
  CUTAWAY_REQUIRE_FILE(fixture("philips_mprage.dcm"), "python3-nibabel");
  const VolumePtr v = read_dicom(fixture("philips_mprage.dcm"));
  const VolumeGeometry& g = v->geometry();
  expect_grid(g, {256, 256, 176}, {1, 1, 1}, 1e-3, {92.709, -125.128, 136.495}, 1e-3);
  const Vec3d n = g.direction.column(2);
  EXPECT_NEAR(n.x, -0.9994, 1e-3);
  EXPECT_NEAR(n.z, 0.0339, 1e-3);
  // The packaged file's pixels are blanked (pydicom reads zeros: geometry only); its per-frame
  // slope 2.1079... still makes it a float volume.
  EXPECT_EQ(v->type(), ScalarType::F32);
  EXPECT_EQ(v->min_value(), 0);
  EXPECT_EQ(v->max_value(), 0);
}

// The MR series niftitodicom made from ch2.nii.gz holds the NIfTI's voxels at the NIfTI's
// patient positions: every DICOM voxel centre lands on a NIfTI voxel centre with the same value.
// And both render the same anterior view.
TEST(Dicom, ASeriesMadeFromNiftiHasItsVoxelsAndGeometry) {
  REQUIRE_DICOM();
  const std::string nii = "/usr/share/mricron/templates/ch2.nii.gz";
  CUTAWAY_REQUIRE_FILE(nii, "mricron-data");
  CUTAWAY_REQUIRE_FILE(fixture("ch2_dicom"), "vtk-dicom-tools");
  const VolumePtr a = read_volume(nii), b = read_dicom(fixture("ch2_dicom"));
  ASSERT_EQ(a->geometry().voxel_count(), b->geometry().voxel_count());
  const Affine<double> to_a = a->geometry().patient_to_index(), from_b = b->geometry().index_to_patient();
  const auto& d = b->dims();
  std::int64_t off_grid = 0, differ = 0;
  for (std::int64_t k = 0; k < d[2]; ++k)
    for (std::int64_t j = 0; j < d[1]; ++j)
      for (std::int64_t i = 0; i < d[0]; ++i) {
        const Vec3d ia = to_a.apply(from_b.apply(Vec3d{double(i), double(j), double(k)}));
        const double ri = std::round(ia.x), rj = std::round(ia.y), rk = std::round(ia.z);
        if (std::abs(ia.x - ri) > 1e-3 || std::abs(ia.y - rj) > 1e-3 || std::abs(ia.z - rk) > 1e-3 || ri < 0 ||
            rj < 0 || rk < 0 || ri >= double(a->dims()[0]) || rj >= double(a->dims()[1]) || rk >= double(a->dims()[2])) {
          ++off_grid;
          continue;
        }
        if (a->value(std::int64_t(ri), std::int64_t(rj), std::int64_t(rk)) != b->value(i, j, k)) ++differ;
      }
  EXPECT_EQ(off_grid, 0);
  EXPECT_EQ(differ, 0);
  // Same anatomy, same patient space: the anterior view (azimuth 0, elevation 0) is the same
  // image from either load.
  auto r = make_renderer("cpu");
  Image img[2];
  for (int n = 0; n < 2; ++n) {
    const VolumePtr v = n ? b : a;
    Scene s;
    s.volume = v;
    s.transfer_function = make_preset("MR-Default", v->min_value(), v->max_value());
    s.width = s.height = 96;
    s.camera = orbit_camera(v->geometry(), 0, 0, 1.0);
    img[n] = r->render(s);
  }
  EXPECT_GT(compare(img[0], img[1]).psnr_db, 40);
}

// The server's data directory offers each DICOM folder's series by name and opens them.
TEST(Dicom, TheCatalogOffersAndOpensSeries) {
  REQUIRE_DICOM();
  server::Catalog catalog(kFixtures, std::uint64_t(1) << 30);
  std::set<std::string> names;
  for (const auto& e : catalog.list()) names.insert(e.name);
  EXPECT_TRUE(names.count("ct5n"));
  const StudyFields study = study_fields();
  for (const auto& e : catalog.list()) {
    if (e.name == "ct5n") EXPECT_TRUE(e.modality == "CT" && e.slices == 5 && e.kind == "volume") << e.modality << " " << e.slices;
    // The catalog tells each series' study: the copies made from CT5N keep its study.
    if (e.name == "ct5n" || e.name == "ct5n_within" || e.name == "two_series/a")
      EXPECT_TRUE(e.study_uid == study.ct5n_uid && e.study_date == study.ct5n_date) << e.name << ": " << e.study_uid;
    if (e.name == "two_series/b")
      EXPECT_TRUE(e.study_uid == study.ct2_uid && e.study_description == study.ct2_description) << e.study_description;
    if (e.name.rfind("phantom:", 0) == 0) EXPECT_TRUE(e.study_uid.empty());
  }
  EXPECT_TRUE(names.count("ct5n_jpegls"));
  EXPECT_TRUE(names.count("two_series/a"));  // one series per folder: the folder's name
  EXPECT_TRUE(names.count("ct5n_beyond"));   // listed: opening it says why it is refused
  EXPECT_FALSE(names.count("two_series"));   // no files of its own
  expect_ct5n(*catalog.open("ct5n"), "catalog");
  std::ifstream uids(fixture("series_uids.txt"));
  std::string ct5n;
  std::getline(uids, ct5n);
  expect_ct5n(*catalog.open("two_series?series=" + ct5n), "catalog, series chosen");
  EXPECT_THROW(catalog.open("two_series"), VolumeError);  // two series: choose one
  EXPECT_THROW(catalog.open("../ct5n"), InvalidArgument);
}

}  // namespace
}  // namespace cutaway
