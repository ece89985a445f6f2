// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Readers on real files from Debian packages (expected values read with nibabel and the files'
// own headers), on synthetic files, and on corrupted copies.

#include <gtest/gtest.h>

#include <thread>
#include <unistd.h>
#include <zlib.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include "kernels/core/error.hpp"
#include "kernels/core/text.hpp"
#include "kernels/io/label_table.hpp"
#include "kernels/io/volume_io.hpp"
#include "tests/test_util.hpp"

namespace cutaway {
namespace {

namespace fs = std::filesystem;
using Kind = VolumeError::Kind;

class TempDir {
 public:
  TempDir() {
    path_ = fs::temp_directory_path() / ("cutaway-test-" + std::to_string(::getpid()) + "-" + std::to_string(counter_++));
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
  static inline int counter_ = 0;
};

std::vector<char> slurp(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<char>((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}
void spit(const std::string& p, const void* d, std::size_t n) {
  std::ofstream f(p, std::ios::binary);
  f.write(static_cast<const char*>(d), std::streamsize(n));
}
void spit(const std::string& p, const std::string& s) { spit(p, s.data(), s.size()); }
void spit_gz(const std::string& p, const void* d, std::size_t n) {
  gzFile f = gzopen(p.c_str(), "wb");
  gzwrite(f, d, unsigned(n));
  gzclose(f);
}

// A minimal single-file NIfTI-1 header followed by `data`.
std::vector<char> nifti1(std::array<std::int16_t, 3> dims, std::int16_t datatype, std::int16_t bitpix,
                         const void* data, std::size_t n, float slope = 1, float inter = 0) {
  std::vector<char> f(352 + n, 0);
  const std::int32_t sz = 348;
  std::memcpy(&f[0], &sz, 4);
  const std::int16_t dim[8] = {3, dims[0], dims[1], dims[2], 1, 1, 1, 1};
  std::memcpy(&f[40], dim, 16);
  std::memcpy(&f[70], &datatype, 2);
  std::memcpy(&f[72], &bitpix, 2);
  const float pixdim[8] = {1, 1, 1, 1, 1, 1, 1, 1};
  std::memcpy(&f[76], pixdim, 32);
  const float vox = 352;
  std::memcpy(&f[108], &vox, 4);
  std::memcpy(&f[112], &slope, 4);
  std::memcpy(&f[116], &inter, 4);
  std::memcpy(&f[344], "n+1\0", 4);
  if (n) std::memcpy(&f[352], data, n);
  return f;
}

std::string io_base(const std::string& p) { return p.substr(p.find_last_of('/') + 1); }

Kind kind_of(const std::string& path, const ReadOptions& opts = {}) {
  try {
    read_volume(path, opts);
  } catch (const VolumeError& e) {
    EXPECT_FALSE(e.path().empty());
    EXPECT_NE(std::string(e.what()).find(e.path()), std::string::npos) << "message names the file: " << e.what();
    if (e.path() != path) EXPECT_NE(std::string(e.what()).find(io_base(path)), std::string::npos) << e.what();
    return e.kind();
  }
  ADD_FAILURE() << path << " was read without error";
  return Kind::Io;
}

void expect_vec(const Vec3d& a, const Vec3d& b, double tol = 1e-4) {
  EXPECT_NEAR(a.x, b.x, tol);
  EXPECT_NEAR(a.y, b.y, tol);
  EXPECT_NEAR(a.z, b.z, tol);
}

TEST(NiftiReader, Ch2BetterMatchesNibabel) {
  const std::string p = std::string(test::kMricron) + "ch2better.nii.gz";
  CUTAWAY_REQUIRE_FILE(p, "mricron-data");
  const VolumePtr v = read_volume(p);
  EXPECT_EQ(v->dims(), (std::array<std::int64_t, 3>{301, 370, 316}));
  EXPECT_EQ(v->type(), ScalarType::U8);
  expect_vec(v->geometry().spacing, {0.5, 0.5, 0.5});
  // nibabel's RAS affine has origin (-75, -107, -69.5) and a positive diagonal; LPS flips x and y.
  expect_vec(v->geometry().origin, {75, 107, -69.5});
  expect_vec(v->geometry().direction.column(0), {-1, 0, 0});
  expect_vec(v->geometry().direction.column(1), {0, -1, 0});
  expect_vec(v->geometry().direction.column(2), {0, 0, 1});
  EXPECT_EQ(v->value(150, 185, 158), 62);
  EXPECT_EQ(v->min_value(), 0);
  EXPECT_EQ(v->max_value(), 130);
}

TEST(NiftiReader, AalLabelAtlasUsesTheSform) {
  const std::string p = std::string(test::kMricron) + "aal.nii.gz";
  CUTAWAY_REQUIRE_FILE(p, "mricron-data");
  const VolumePtr v = read_volume(p);  // qform_code 0, sform_code 4
  EXPECT_EQ(v->dims(), (std::array<std::int64_t, 3>{181, 217, 181}));
  EXPECT_EQ(v->max_value(), 116);
  expect_vec(v->geometry().origin, {90, 125, -71});
}

TEST(NiftiReader, BigEndianFile) {
  const std::string p = std::string(test::kNibabel) + "anatomical.nii";
  CUTAWAY_REQUIRE_FILE(p, "python3-nibabel");
  const VolumePtr v = read_volume(p);
  EXPECT_EQ(v->dims(), (std::array<std::int64_t, 3>{33, 41, 25}));
  EXPECT_EQ(v->type(), ScalarType::I16);
  EXPECT_EQ(v->value(16, 20, 12), 11881);
  EXPECT_EQ(v->min_value(), -610);
  EXPECT_EQ(v->max_value(), 30393);
  expect_vec(v->geometry().origin, {-32, 40, -16});
  expect_vec(v->geometry().direction.column(1), {0, -1, 0});
}

TEST(NiftiReader, Nifti2WithObliqueAffineTakesTheFirstVolume) {
  const std::string p = std::string(test::kNibabel) + "example_nifti2.nii.gz";
  CUTAWAY_REQUIRE_FILE(p, "python3-nibabel");
  const VolumePtr v = read_volume(p);
  EXPECT_EQ(v->dims(), (std::array<std::int64_t, 3>{32, 20, 12}));
  EXPECT_EQ(v->value(16, 10, 6), 265);
  expect_vec(v->geometry().spacing, {2.0, std::hypot(1.9737, 0.3232), std::hypot(0.3555, 2.1711)}, 1e-3);
  expect_vec(v->geometry().origin, {-117.8551, 35.7229, -7.2488}, 1e-3);
}

TEST(NiftiReader, ItkKmeansVolumeIsAnisotropic) {
  const std::string p = std::string(test::kItk) + "KmeansTest_T1UCharRaw.nii.gz";
  CUTAWAY_REQUIRE_FILE(p, "insighttoolkit5-examples");
  const VolumePtr v = read_volume(p);
  EXPECT_EQ(v->dims(), (std::array<std::int64_t, 3>{128, 128, 62}));
  expect_vec(v->geometry().spacing, {2, 2, 3});
  // RAS axes (-x, +z, +y) become LPS (+x, +z, -y).
  expect_vec(v->geometry().direction.column(0), {1, 0, 0});
  expect_vec(v->geometry().direction.column(1), {0, 0, 1});
  expect_vec(v->geometry().direction.column(2), {0, -1, 0});
}

TEST(NiftiReader, SlopeAndInterceptGiveHounsfieldUnits) {
  TempDir t;
  const std::uint16_t raw[8] = {0, 1000, 1024, 2048, 3000, 4095, 24, 1};
  const auto f = nifti1({2, 2, 2}, 512, 16, raw, sizeof raw, 1.0f, -1024.0f);
  spit(t.file("ct.nii"), f.data(), f.size());
  const VolumePtr v = read_volume(t.file("ct.nii"));
  EXPECT_EQ(v->type(), ScalarType::I16);  // unsigned stored, signed HU
  EXPECT_EQ(v->value(0, 0, 0), -1024);
  EXPECT_EQ(v->value(1, 1, 0), 1024);
  EXPECT_EQ(v->value(1, 0, 1), 3071);
  // A fractional slope gives floats.
  const auto g = nifti1({2, 2, 2}, 512, 16, raw, sizeof raw, 0.5f, 0.25f);
  spit(t.file("f.nii"), g.data(), g.size());
  const VolumePtr w = read_volume(t.file("f.nii"));
  EXPECT_EQ(w->type(), ScalarType::F32);
  EXPECT_FLOAT_EQ(float(w->value(1, 0, 0)), 500.25f);
}

TEST(NrrdAndMetaImage, SameImageSameGeometryAndVoxels) {
  const std::string nrrd = std::string(test::kItk) + "BrainProtonDensitySliceBorder20DirectionPlus30.nhdr";
  const std::string mhd = std::string(test::kItk) + "BrainProtonDensitySliceBorder20DirectionPlus30.mhd";
  CUTAWAY_REQUIRE_FILE(nrrd, "insighttoolkit5-examples");
  const VolumePtr a = read_volume(nrrd);  // detached raw
  const VolumePtr b = read_volume(mhd);   // zlib-compressed .zraw
  EXPECT_EQ(a->dims(), (std::array<std::int64_t, 3>{221, 257, 1}));
  EXPECT_EQ(a->dims(), b->dims());
  for (int c = 0; c < 3; ++c) expect_vec(a->geometry().direction.column(c), b->geometry().direction.column(c));
  expect_vec(a->geometry().direction.column(0), {0.866025, 0.5, 0});
  ASSERT_EQ(a->bytes(), b->bytes());
  EXPECT_EQ(std::memcmp(a->data(), b->data(), a->bytes()), 0);
}

TEST(MetaImage, LocalFloatDataAndExternalRaw) {
  const std::string local = std::string(test::kItk) + "CorpusCallosumMeanShape.mha";
  CUTAWAY_REQUIRE_FILE(local, "insighttoolkit5-examples");
  const VolumePtr v = read_volume(local);
  EXPECT_EQ(v->dims(), (std::array<std::int64_t, 3>{58, 31, 1}));
  EXPECT_EQ(v->type(), ScalarType::F32);
  expect_vec(v->geometry().spacing, {2, 2, 1});
  expect_vec(v->geometry().origin, {-57.5, -30.5, 0});
  const VolumePtr s = read_volume(std::string(test::kItk) + "BrainProtonDensity3Slices.mha");
  EXPECT_EQ(s->dims(), (std::array<std::int64_t, 3>{181, 217, 3}));
}

TEST(NrrdReader, AttachedGzipAndAsciiAndRas) {
  TempDir t;
  std::vector<std::int16_t> v(4 * 3 * 2);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = std::int16_t(int(i) * 100 - 1000);
  // gzip, attached
  {
    std::string h = "NRRD0004\ntype: short\ndimension: 3\nspace: right-anterior-superior\nsizes: 4 3 2\n"
                    "space directions: (1,0,0) (0,2,0) (0,0,3)\nspace origin: (10,20,30)\nencoding: gzip\nendian: little\n\n";
    uLongf zn = compressBound(uLong(v.size() * 2));
    std::vector<Bytef> z(zn);
    compress2(z.data(), &zn, reinterpret_cast<const Bytef*>(v.data()), uLong(v.size() * 2), 6);
    h.append(reinterpret_cast<const char*>(z.data()), zn);
    spit(t.file("a.nrrd"), h);
  }
  const VolumePtr a = read_volume(t.file("a.nrrd"));
  EXPECT_EQ(a->value(3, 2, 1), 23 * 100 - 1000);
  expect_vec(a->geometry().origin, {-10, -20, 30});
  expect_vec(a->geometry().spacing, {1, 2, 3});
  expect_vec(a->geometry().direction.column(0), {-1, 0, 0});
  // ASCII
  std::string h = "NRRD0004\ntype: short\ndimension: 3\nsizes: 4 3 2\nencoding: ascii\n\n";
  for (auto x : v) h += std::to_string(x) + " ";
  spit(t.file("b.nrrd"), h);
  const VolumePtr b = read_volume(t.file("b.nrrd"));
  ASSERT_EQ(a->bytes(), b->bytes());
  EXPECT_EQ(std::memcmp(a->data(), b->data(), a->bytes()), 0);
}

TEST(DatReader, TextDescriptorAndBinaryForm) {
  TempDir t;
  std::vector<std::uint16_t> v(5 * 4 * 3);
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = std::uint16_t(i * 37);
  spit(t.file("head.raw"), v.data(), v.size() * 2);
  spit(t.file("head.dat"), "ObjectFileName: head.raw\nTaggedFileName: ---\nResolution:     5 4 3\n"
                           "SliceThickness: 0.5 0.5 1.25\nFormat:         USHORT\nObjectModel: I\n");
  const VolumePtr a = read_volume(t.file("head.dat"));
  EXPECT_EQ(a->type(), ScalarType::U16);
  EXPECT_EQ(a->value(4, 3, 2), double(v.back()));
  expect_vec(a->geometry().spacing, {0.5, 0.5, 1.25});
  std::vector<std::uint16_t> bin = {5, 4, 3};
  bin.insert(bin.end(), v.begin(), v.end());
  spit(t.file("bin.dat"), bin.data(), bin.size() * 2);
  const VolumePtr b = read_volume(t.file("bin.dat"));
  EXPECT_EQ(std::memcmp(a->data(), b->data(), a->bytes()), 0);
  // A raw file whose size disagrees with the descriptor is refused.
  spit(t.file("short.raw"), v.data(), v.size() * 2 - 2);
  spit(t.file("short.dat"), "ObjectFileName: short.raw\nResolution: 5 4 3\nSliceThickness: 1 1 1\nFormat: USHORT\n");
  EXPECT_EQ(kind_of(t.file("short.dat")), Kind::Truncated);
}

TEST(BadFiles, EachGivesATypedErrorNamingTheFile) {
  TempDir t;
  EXPECT_EQ(kind_of(t.file("missing.nii.gz")), Kind::NotFound);
  EXPECT_EQ(kind_of(t.file("unknown.xyz")), Kind::NotFound);
  spit(t.file("unknown.xyz"), "hello");
  EXPECT_EQ(kind_of(t.file("unknown.xyz")), Kind::Unsupported);
  spit(t.file("empty.nii"), "");
  EXPECT_EQ(kind_of(t.file("empty.nii")), Kind::Truncated);
  spit(t.file("garbage.nii"), std::string(400, 'x'));
  EXPECT_EQ(kind_of(t.file("garbage.nii")), Kind::BadHeader);

  const std::uint8_t px[8] = {1, 2, 3, 4, 5, 6, 7, 8};
  auto f = nifti1({2, 2, 2}, 2, 8, px, sizeof px);
  spit(t.file("short.nii"), f.data(), f.size() - 3);  // truncated voxels
  EXPECT_EQ(kind_of(t.file("short.nii")), Kind::Truncated);
  auto rgb = nifti1({2, 2, 2}, 128, 24, px, sizeof px);  // RGB24: unsupported
  spit(t.file("rgb.nii"), rgb.data(), rgb.size());
  EXPECT_EQ(kind_of(t.file("rgb.nii")), Kind::Unsupported);
  auto zero = nifti1({0, 2, 2}, 2, 8, px, sizeof px);
  spit(t.file("zero.nii"), zero.data(), zero.size());
  EXPECT_EQ(kind_of(t.file("zero.nii")), Kind::BadHeader);
  const float nanv[8] = {0, 1, 2, std::numeric_limits<float>::quiet_NaN(), 4, 5, 6, 7};
  auto nanf = nifti1({2, 2, 2}, 16, 32, nanv, sizeof nanv);
  spit(t.file("nan.nii"), nanf.data(), nanf.size());
  EXPECT_EQ(kind_of(t.file("nan.nii")), Kind::BadData);
  // Header and size disagree: the header claims far more voxels than the file holds.
  auto big = nifti1({512, 512, 512}, 2, 8, px, sizeof px);
  spit(t.file("big.nii"), big.data(), big.size());
  EXPECT_EQ(kind_of(t.file("big.nii")), Kind::Truncated);

  // A decompression bomb: a tiny .nii.gz claiming 32767^3 doubles (2.8e14 bytes) is refused from
  // the header alone, before anything is allocated.
  auto bomb = nifti1({32767, 32767, 32767}, 64, 64, px, sizeof px);
  spit_gz(t.file("bomb.nii.gz"), bomb.data(), bomb.size());
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(kind_of(t.file("bomb.nii.gz")), Kind::TooLarge);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(1));
  // ... and with a limit, so is a moderate one.
  auto medium = nifti1({1024, 1024, 64}, 2, 8, px, sizeof px);
  spit_gz(t.file("medium.nii.gz"), medium.data(), medium.size());
  ReadOptions small;
  small.max_bytes = 1 << 20;
  EXPECT_EQ(kind_of(t.file("medium.nii.gz"), small), Kind::TooLarge);
  EXPECT_EQ(kind_of(t.file("medium.nii.gz")), Kind::Truncated);  // within the limit, but short

  spit(t.file("sizes.nrrd"), "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 10 10 10\nencoding: raw\n\nabc");
  EXPECT_EQ(kind_of(t.file("sizes.nrrd")), Kind::Truncated);
  spit(t.file("dims.nrrd"), "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 10 10\nencoding: raw\n\nabc");
  EXPECT_EQ(kind_of(t.file("dims.nrrd")), Kind::BadHeader);
  spit(t.file("type.nrrd"), "NRRD0004\ntype: quaternion\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n\na");
  EXPECT_EQ(kind_of(t.file("type.nrrd")), Kind::Unsupported);
  spit(t.file("huge.mha"), "NDims = 3\nDimSize = 100000 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\nabc");
  EXPECT_EQ(kind_of(t.file("huge.mha")), Kind::BadHeader);
  spit(t.file("overflow.mha"), "NDims = 3\nDimSize = 65536 65536 65536\nElementType = MET_DOUBLE\nElementDataFile = LOCAL\nabc");
  EXPECT_EQ(kind_of(t.file("overflow.mha")), Kind::TooLarge);
  spit(t.file("nodata.mhd"), "NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = nothere.raw\n");
  EXPECT_EQ(kind_of(t.file("nodata.mhd")), Kind::NotFound);
}

TEST(BadFiles, CorruptedCopiesOfRealFiles) {
  const std::string p = std::string(test::kMricron) + "ch2.nii.gz";
  CUTAWAY_REQUIRE_FILE(p, "mricron-data");
  TempDir t;
  const std::vector<char> b = slurp(p);
  spit(t.file("half.nii.gz"), b.data(), b.size() / 2);
  const Kind k = kind_of(t.file("half.nii.gz"));
  EXPECT_TRUE(k == Kind::Truncated || k == Kind::BadData) << to_string(k);
  std::vector<char> flipped = b;
  for (std::size_t i = flipped.size() / 3; i < flipped.size() / 3 + 64; ++i) flipped[i] = char(~flipped[i]);
  spit(t.file("flipped.nii.gz"), flipped.data(), flipped.size());
  const Kind k2 = kind_of(t.file("flipped.nii.gz"));
  EXPECT_TRUE(k2 == Kind::BadData || k2 == Kind::Truncated) << to_string(k2);
}

TEST(Phantom, HasRealisticHounsfieldUnits) {
  const VolumePtr v = make_phantom(64, 64, 64);
  EXPECT_EQ(v->type(), ScalarType::I16);
  EXPECT_EQ(v->units(), "HU");
  EXPECT_EQ(v->value(0, 0, 0), -1000);  // air
  EXPECT_LT(v->min_value(), -990);
  EXPECT_GT(v->max_value(), 500);  // bone, blurred by the point-spread function at 6 mm voxels
  expect_vec(v->geometry().spacing, {400.0 / 64, 400.0 / 64, 400.0 / 64});
  expect_vec(v->geometry().center(), {0, 0, 0}, 1e-9);
  // Deterministic.
  const VolumePtr w = make_phantom(64, 64, 64);
  EXPECT_EQ(std::memcmp(v->data(), w->data(), v->bytes()), 0);
}

TEST(OpenVolume, PhantomSpecs) {
  EXPECT_EQ(open_volume("phantom:16")->dims(), (std::array<std::int64_t, 3>{16, 16, 16}));
  EXPECT_EQ(open_volume("phantom:8x9x10")->dims(), (std::array<std::int64_t, 3>{8, 9, 10}));
  EXPECT_THROW(open_volume("phantom:0"), InvalidArgument);
  EXPECT_THROW(open_volume("phantom:99999"), InvalidArgument);
  EXPECT_THROW(open_volume("phantom:abc"), InvalidArgument);
}

}  // namespace
}  // namespace cutaway

namespace cutaway {
namespace {

// Random damage to real files' headers and data: every outcome is a volume or a VolumeError,
// never a crash, a hang or another exception (run under ASan in the sanitizer build).
TEST(BadFiles, RandomCorruptionNeverCrashes) {
  struct Source {
    std::string path;
    std::size_t header;  // bytes at the front that get most of the damage
  };
  const std::vector<Source> sources = {
      {std::string(test::kNibabel) + "anatomical.nii", 352},
      {std::string(test::kItk) + "BrainProtonDensitySliceBorder20DirectionPlus30.nhdr", 400},
      {std::string(test::kItk) + "CorpusCallosumMeanShape.mha", 300},
      {std::string(test::kNibabel) + "example_nifti2.nii.gz", 200},
  };
  TempDir t;
  std::uint32_t rng = 12345;
  auto next = [&] {
    rng = rng * 1664525u + 1013904223u;
    return rng >> 8;
  };
  int read = 0, refused = 0;
  for (const auto& s : sources) {
    CUTAWAY_REQUIRE_FILE(s.path, "python3-nibabel insighttoolkit5-examples");
    const std::vector<char> original = slurp(s.path);
    // Detached data files must sit beside the copy.
    for (const char* side : {"BrainProtonDensitySliceBorder20DirectionPlus30.raw"})
      if (s.path.find(".nhdr") != std::string::npos) fs::copy_file(std::string(test::kItk) + side, t.file(side), fs::copy_options::overwrite_existing);
    const std::string ext = s.path.substr(s.path.find('.', s.path.find_last_of('/')));
    for (int trial = 0; trial < 60; ++trial) {
      std::vector<char> b = original;
      const int edits = 1 + int(next() % 4);
      for (int e = 0; e < edits; ++e) {
        const std::size_t limit = next() % 4 == 0 ? b.size() : std::min(b.size(), s.header);
        const std::size_t at = next() % limit;
        switch (next() % 3) {
          case 0: b[at] = char(next()); break;                      // a random byte
          case 1: b[at] = char(b[at] ^ (1 << (next() % 8))); break;  // a flipped bit
          case 2: b.resize(at); break;                               // truncation
        }
        if (b.empty()) break;
      }
      const std::string copy = t.file("damaged" + ext);
      spit(copy, b.data(), b.size());
      ReadOptions opts;
      opts.max_bytes = std::uint64_t(1) << 28;  // keep hostile headers from allocating much
      try {
        const VolumePtr v = read_volume(copy, opts);
        ASSERT_TRUE(v);
        ++read;
      } catch (const VolumeError&) {
        ++refused;
      }
    }
  }
  EXPECT_EQ(read + refused, 240);
  EXPECT_GT(refused, 40);
}

}  // namespace
}  // namespace cutaway

namespace cutaway {
namespace {

TEST(NiftiReader, HeaderAndImagePairs) {
  for (const char* name : {"nifti1.hdr", "nifti2.hdr"}) {
    const std::string hdr = std::string(test::kNibabel) + name;
    CUTAWAY_REQUIRE_FILE(hdr, "python3-nibabel");
    TempDir t;
    // nibabel ships the headers alone: the voxel file is missing.
    fs::copy_file(hdr, t.file(name));
    EXPECT_EQ(kind_of(t.file(name)), VolumeError::Kind::NotFound);
    // With an .img of 91 x 109 x 91 int16 beside it, the pair reads with nibabel's geometry.
    std::vector<std::int16_t> img(91 * 109 * 91);
    for (std::size_t i = 0; i < img.size(); ++i) img[i] = std::int16_t(int(i % 4000) - 1000);
    const std::string stem = t.file(name).substr(0, t.file(name).size() - 4);
    spit(stem + ".img", img.data(), img.size() * 2);
    const VolumePtr v = read_volume(t.file(name));
    EXPECT_EQ(v->dims(), (std::array<std::int64_t, 3>{91, 109, 91}));
    EXPECT_EQ(v->value(5, 0, 0), -995);
    expect_vec(v->geometry().spacing, {2, 2, 2});
    expect_vec(v->geometry().origin, {-90, 126, -72});  // RAS (90, -126, -72) in LPS
    expect_vec(v->geometry().direction.column(0), {1, 0, 0});  // RAS -x is LPS +x
    expect_vec(v->geometry().direction.column(1), {0, -1, 0});
  }
}

}  // namespace
}  // namespace cutaway

namespace cutaway {
namespace {

// A gzip NIfTI reports its reading and inflating as increasing fractions ending at 1; only on
// the thread that asked, and not at all without a ReadProgress.
TEST(ReadProgress, IncreasingFractionsEndingAtOne) {
  const std::string path = std::string(test::kMricron) + "ch2better.nii.gz";
  CUTAWAY_REQUIRE_FILE(path, "mricron-data");
  std::vector<double> seen;
  {
    ReadProgress p([&](double f) { seen.push_back(f); }, true);
    read_volume(path);
  }
  ASSERT_GE(seen.size(), 5u);
  for (std::size_t i = 1; i < seen.size(); ++i) EXPECT_GT(seen[i], seen[i - 1]);
  EXPECT_EQ(seen.back(), 1.0);
  EXPECT_GT(seen.front(), 0.0);
  const std::size_t n = seen.size();
  read_volume(path);  // no scope: nothing reported
  std::thread([&] { read_volume(path); }).join();
  EXPECT_EQ(seen.size(), n);
}

}  // namespace
}  // namespace cutaway

namespace cutaway {
namespace {

// Files that change while they are read (the reader's own progress reports are the moment: the
// first MiB is in, the rest is not). A file that shrinks is refused with a Truncated error naming
// it; one removed meanwhile is read whole and right (its descriptor keeps it, as with any POSIX
// reader); one replaced by a rename is the file that was opened, never a mixture.
struct Changing {
  std::string name;    // the file read_volume opens
  std::string data;    // the file that holds the voxels (the same, or a detached one)
  bool compressed;
};

std::vector<Changing> changing_files(const TempDir& t, std::vector<std::uint8_t>& voxels) {
  constexpr int kX = 256, kY = 256, kZ = 96;  // 6 MiB of u8, six progress reports
  voxels.resize(std::size_t(kX) * kY * kZ);
  std::uint32_t s = 12345;  // incompressible, so that the gzip file is as long as the voxels
  for (auto& v : voxels) v = std::uint8_t((s = s * 1664525u + 1013904223u) >> 24);
  const std::size_t n = voxels.size();
  const std::vector<char> nii = nifti1({kX, kY, kZ}, 2, 8, voxels.data(), n);
  spit(t.file("a.nii"), nii.data(), nii.size());
  spit_gz(t.file("a.nii.gz"), nii.data(), nii.size());
  std::string nrrd = "NRRD0004\ntype: unsigned char\ndimension: 3\nsizes: 256 256 96\nencoding: raw\n\n";
  nrrd.append(reinterpret_cast<const char*>(voxels.data()), n);
  spit(t.file("a.nrrd"), nrrd);
  spit(t.file("a.raw"), voxels.data(), n);
  spit(t.file("a.mhd"), "ObjectType = Image\nNDims = 3\nDimSize = 256 256 96\nElementType = MET_UCHAR\nElementDataFile = a.raw\n");
  spit(t.file("a.dat"), "ObjectFileName: a.raw\nResolution: 256 256 96\nSliceThickness: 1 1 1\nFormat: UCHAR\n");
  return {{t.file("a.nii"), t.file("a.nii"), false},   {t.file("a.nii.gz"), t.file("a.nii.gz"), true},
          {t.file("a.nrrd"), t.file("a.nrrd"), false}, {t.file("a.mhd"), t.file("a.raw"), false},
          {t.file("a.dat"), t.file("a.raw"), false}};
}

TEST(FilesChangingWhileRead, AFileThatShrinksIsRefusedNamingIt) {
  TempDir t;
  std::vector<std::uint8_t> voxels;
  for (const Changing& c : changing_files(t, voxels)) {
    SCOPED_TRACE(c.name);
    const std::vector<char> whole = slurp(c.data);
    bool cut = false;
    try {
      ReadProgress p([&](double) {
        if (!cut) cut = ::truncate(c.data.c_str(), off_t(whole.size() / 2)) == 0;
      }, c.compressed);
      read_volume(c.name);
      ADD_FAILURE() << "read without error although the file shrank to half";
    } catch (const VolumeError& e) {
      EXPECT_EQ(e.kind(), Kind::Truncated) << e.what();
      EXPECT_NE(std::string(e.what()).find(io_base(c.data)), std::string::npos) << e.what();
      if (!c.compressed) EXPECT_NE(std::string(e.what()).find("shrank while it was read"), std::string::npos) << e.what();
    }
    EXPECT_TRUE(cut) << "the file was cut while it was read";
    spit(c.data, whole.data(), whole.size());  // whole again for the next format
  }
}

TEST(FilesChangingWhileRead, AFileRemovedOrReplacedMeanwhileIsReadAsOpened) {
  TempDir t;
  std::vector<std::uint8_t> voxels;
  for (const Changing& c : changing_files(t, voxels)) {
    SCOPED_TRACE(c.name);
    const std::vector<char> whole = slurp(c.data);
    for (const bool replace : {false, true}) {
      bool done = false;
      VolumePtr v;
      {
        ReadProgress p([&](double) {
          if (done) return;
          done = true;
          if (!replace) {
            done = ::unlink(c.data.c_str()) == 0;
          } else {  // another file of the same size (zeros) renamed over it
            const std::vector<char> zeros(whole.size(), 0);
            spit(c.data + ".new", zeros.data(), zeros.size());
            done = ::rename((c.data + ".new").c_str(), c.data.c_str()) == 0;
          }
        }, c.compressed);
        v = read_volume(c.name);
      }
      EXPECT_TRUE(done);
      ASSERT_EQ(v->bytes(), voxels.size());
      EXPECT_EQ(std::memcmp(v->data(), voxels.data(), voxels.size()), 0) << (replace ? "replaced" : "removed");
      spit(c.data, whole.data(), whole.size());
    }
  }
}

// Label tables (issue 21): the formats that come with label maps, and a hostile one bounded.
TEST(LabelTable, ReadsTheFormatsThatComeWithLabelMaps) {
  const io::LabelTable mricron = io::parse_label_table("1 Precentral_L 2001\n2 Precentral_R 2002\n");
  ASSERT_EQ(mricron.size(), 2u);
  EXPECT_EQ(mricron.at(1).name, "Precentral_L");
  EXPECT_FALSE(mricron.at(1).color);  // 2001 is a code, not a colour
  const io::LabelTable slicer = io::parse_label_table(
      "# Color table file\n# 3 values\n0 Background 0 0 0 0\n17 Left-Hippocampus 220 216 20 255\n");
  ASSERT_EQ(slicer.size(), 1u);  // 0 is the background, not a label
  EXPECT_EQ(slicer.at(17).name, "Left-Hippocampus");
  ASSERT_TRUE(slicer.at(17).color);
  EXPECT_NEAR((*slicer.at(17).color)[0], 220.0 / 255, 1e-12);
  EXPECT_NEAR((*slicer.at(17).color)[2], 20.0 / 255, 1e-12);
  const io::LabelTable snap = io::parse_label_table(
      "################################################\n"
      "#    IDX   -R-  -G-  -B-  -A--  VIS MSH  LABEL\n"
      "    0     0    0    0        0  0  0    \"Clear Label\"\n"
      "    1   255    0    0        1  1  1    \"Left kidney # upper pole\"\n");
  ASSERT_EQ(snap.size(), 1u);
  EXPECT_EQ(snap.at(1).name, "Left kidney # upper pole");
  EXPECT_NEAR((*snap.at(1).color)[0], 1.0, 1e-12);
  // Hostile: an index out of range, a name past the bound, Latin-1 bytes, a line of noise.
  const std::string long_name(5000, 'x');
  const io::LabelTable bad = io::parse_label_table("70000 Big\n-3 Neg\n5 " + long_name + "\n6 Caf\xe9\nnoise here\n7\n");
  EXPECT_EQ(bad.count(70000), 0u);
  EXPECT_EQ(bad.count(-3), 0u);
  EXPECT_EQ(bad.at(5).name.size(), io::kMaxLabelName);
  EXPECT_TRUE(valid_utf8(bad.at(6).name)) << bad.at(6).name;
  EXPECT_EQ(bad.count(7), 0u);
}

TEST(LabelTable, TheAalAtlasNamesItsRegions) {
  const std::string aal = std::string(test::kMricron) + "aal.nii.gz";
  CUTAWAY_REQUIRE_FILE(aal, "mricron-data");
  const io::LabelTable t = io::read_label_table_beside(aal);  // aal.nii.txt
  ASSERT_EQ(t.size(), 116u);
  EXPECT_EQ(t.at(1).name, "Precentral_L");
  EXPECT_EQ(t.at(116).name, "Vermis_10");
  EXPECT_TRUE(io::read_label_table_beside(std::string(test::kMricron) + "ch2.nii.gz").empty());
  // Confined to a folder: a table that links out of it is not read.
  const fs::path dir = fs::temp_directory_path() / ("cutaway-labels-" + std::to_string(getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "atlas.nii.gz") << "x";
  fs::create_symlink(std::string(test::kMricron) + "aal.nii.txt", dir / "atlas.nii.txt");
  EXPECT_EQ(io::read_label_table_beside((dir / "atlas.nii.gz").string()).size(), 116u);
  EXPECT_TRUE(io::read_label_table_beside((dir / "atlas.nii.gz").string(), dir.string()).empty());
  fs::remove_all(dir);
}

}  // namespace
}  // namespace cutaway
