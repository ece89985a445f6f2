// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// DICOM series through GDCM (which decodes every transfer syntax it knows: JPEG baseline,
// extended and lossless, JPEG-LS, JPEG 2000, RLE). A folder may hold several series: files are
// grouped by SeriesInstanceUID, slices sorted along the slice normal, and a series becomes a
// volume only when it is one: the same rows, columns, pixel spacing and orientation in every
// slice, no two slices at one position, offsets along the normal (no gantry tilt), and a regular
// spacing within the tolerance. Irregular series are refused, not resampled: a renderer that
// invents slices would show anatomy the scanner never saw. DICOM's patient space is LPS, which
// is Cutaway's. Nothing here logs, and no error names a patient attribute.

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include <gdcmDirectory.h>
#include <gdcmImage.h>
#include <gdcmImageReader.h>
#include <gdcmMediaStorage.h>
#include <gdcmReader.h>
#include <gdcmSequenceOfItems.h>
#include <gdcmStringFilter.h>
#include <gdcmTrace.h>

#include "kernels/io/dicom.hpp"
#include "kernels/io/dicom_bytes.hpp"
#include "kernels/io/dicom_child.hpp"
#include "kernels/io/dicom_series.hpp"
#include "kernels/io/io_util.hpp"

namespace cutaway {

namespace {

using namespace dicom_series;
using io::fail;
using Kind = VolumeError::Kind;
namespace fs = std::filesystem;

std::string value_text(const gdcm::DataElement& de) {
  const gdcm::ByteValue* bv = de.GetByteValue();
  if (!bv) return {};
  std::string s(bv->GetPointer(), bv->GetLength());
  while (!s.empty() && (s.back() == ' ' || s.back() == '\0')) s.pop_back();
  std::size_t b = 0;
  while (b < s.size() && s[b] == ' ') ++b;
  return s.substr(b);
}

// A text element of a (nested) data set, "" where absent.
std::string text_of(const gdcm::DataSet& ds, gdcm::Tag t) {
  return ds.FindDataElement(t) ? value_text(ds.GetDataElement(t)) : std::string();
}

// Backslash-separated decimal numbers; empty where absent or not numbers.
std::vector<double> numbers_of(const gdcm::DataSet& ds, gdcm::Tag t) {
  std::vector<double> v;
  const std::string s = text_of(ds, t);
  std::size_t i = 0;
  while (i <= s.size() && !s.empty()) {
    const std::size_t j = std::min(s.find('\\', i), s.size());
    const std::string part = s.substr(i, j - i);
    char* end = nullptr;
    const double d = std::strtod(part.c_str(), &end);
    if (part.empty() || end == part.c_str() || !std::isfinite(d)) return {};
    v.push_back(d);
    i = j + 1;
  }
  return v;
}

// A sequence element's items (held: GDCM may parse them into a new object), or null.
gdcm::SmartPointer<gdcm::SequenceOfItems> sequence(const gdcm::DataSet& ds, gdcm::Tag seq) {
  if (!ds.FindDataElement(seq)) return nullptr;
  return ds.GetDataElement(seq).GetValueAsSQ();
}

// A copy of the first item's data set of a sequence element, if there is one.
std::optional<gdcm::DataSet> first_item(const gdcm::DataSet& ds, gdcm::Tag seq) {
  const gdcm::SmartPointer<gdcm::SequenceOfItems> sq = sequence(ds, seq);
  if (!sq || sq->GetNumberOfItems() < 1) return std::nullopt;
  return sq->GetItem(1).GetNestedDataSet();
}

const gdcm::Tag kStudyUid(0x0020, 0x000d), kStudyDate(0x0008, 0x0020), kStudyDescription(0x0008, 0x1030);
const gdcm::Tag kSeriesUid(0x0020, 0x000e), kModality(0x0008, 0x0060), kSeriesDescription(0x0008, 0x103e),
    kPosition(0x0020, 0x0032), kOrientation(0x0020, 0x0037), kPixelSpacing(0x0028, 0x0030),
    kThickness(0x0018, 0x0050), kFrames(0x0028, 0x0008), kRows(0x0028, 0x0010), kCols(0x0028, 0x0011),
    kSlope(0x0028, 0x1053), kIntercept(0x0028, 0x1052), kPerFrame(0x5200, 0x9230), kShared(0x5200, 0x9229),
    kPlanePosition(0x0020, 0x9113), kPlaneOrientation(0x0020, 0x9116), kPixelMeasures(0x0028, 0x9110),
    kValueTransform(0x0028, 0x9145), kPixelData(0x7fe0, 0x0010);

// A functional group of an enhanced frame: its own, else the shared one.
std::optional<gdcm::DataSet> frame_group(const gdcm::DataSet& per_frame, const std::optional<gdcm::DataSet>& shared,
                                         gdcm::Tag seq) {
  if (auto d = first_item(per_frame, seq)) return d;
  return shared ? first_item(*shared, seq) : std::nullopt;
}

void read_geometry(const gdcm::DataSet& ds, Plane& p) {
  const std::vector<double> pos = numbers_of(ds, kPosition), iop = numbers_of(ds, kOrientation);
  if (pos.size() == 3) {
    p.position = {pos[0], pos[1], pos[2]};
    p.has_position = true;
  }
  if (iop.size() == 6) {
    std::copy(iop.begin(), iop.end(), p.iop);
    p.has_orientation = true;
  }
  const std::vector<double> ps = numbers_of(ds, kPixelSpacing);
  if (ps.size() == 2 && ps[0] > 0 && ps[1] > 0) {
    p.row_spacing = ps[0];
    p.col_spacing = ps[1];
  }
  const std::vector<double> th = numbers_of(ds, kThickness);
  if (th.size() == 1 && th[0] > 0) p.thickness = th[0];
}

int whole(const std::string& s) {
  char* end = nullptr;
  const long v = std::strtol(s.c_str(), &end, 10);
  return end == s.c_str() || v < 0 || v > (1 << 20) ? 0 : int(v);
}

// The planes of one file (several for an enhanced multi-frame image); empty if the file is not a
// DICOM image (a DICOMDIR, a report, anything else).
std::vector<Plane> planes_of(const std::string& file) {
  if (!is_dicom_image_file(file)) return {};
  {
    std::ifstream in(file, std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (const std::string why = dicom_unfit(bytes); !why.empty())
      throw VolumeError(VolumeError::Kind::BadData, file, why + " (corrupt)");
  }
  if (dicom_child::g_gdcm_reads) dicom_child::g_gdcm_reads(file);
  gdcm::Reader r;
  r.SetFileName(file.c_str());
  if (!r.ReadUpToTag(kPixelData)) return {};
  const gdcm::File& f = r.GetFile();
  gdcm::MediaStorage ms;
  ms.SetFromFile(f);
  if (ms == gdcm::MediaStorage::MediaStorageDirectoryStorage) return {};
  const gdcm::DataSet& ds = f.GetDataSet();
  gdcm::StringFilter sf;
  sf.SetFile(f);
  Plane base;
  base.file = file;
  base.series = text_of(ds, kSeriesUid);
  base.modality = text_of(ds, kModality);
  base.description = text_of(ds, kSeriesDescription);
  base.study = text_of(ds, kStudyUid);
  base.study_date = text_of(ds, kStudyDate);
  base.study_description = text_of(ds, kStudyDescription);
  base.rows = whole(sf.ToString(kRows));
  base.cols = whole(sf.ToString(kCols));
  if (base.series.empty() || base.rows <= 0 || base.cols <= 0) return {};
  // The pixel description, checked here: GDCM asserts on some impossible values (it was built with
  // assertions, and an assertion ends the whole server; found by fuzz_dicom). Absent elements are
  // left to GDCM's defaults.
  {
    const auto us = [&](std::uint16_t element) {
      const gdcm::Tag t(0x0028, element);
      return ds.FindDataElement(t) ? whole(sf.ToString(t)) : -1;
    };
    const int samples = us(0x0002), allocated = us(0x0100), stored = us(0x0101), high = us(0x0102), sign = us(0x0103);
    if (samples != -1 && samples != 1)
      throw VolumeError(VolumeError::Kind::Unsupported, file, "samples per pixel " + std::to_string(samples) + " (only grey images are read)");
    if (allocated != -1 && allocated != 8 && allocated != 16 && allocated != 32)
      throw VolumeError(VolumeError::Kind::BadHeader, file, "bits allocated " + std::to_string(allocated));
    if (stored != -1 && (stored < 1 || (allocated > 0 && stored > allocated)))
      throw VolumeError(VolumeError::Kind::BadHeader, file, "bits stored " + std::to_string(stored));
    if (high != -1 && (high < 0 || (allocated > 0 && high >= allocated)))
      throw VolumeError(VolumeError::Kind::BadHeader, file, "high bit " + std::to_string(high));
    if (sign != -1 && sign != 0 && sign != 1)
      throw VolumeError(VolumeError::Kind::BadHeader, file, "pixel representation " + std::to_string(sign));
  }
  const int frames = std::max(1, whole(text_of(ds, kFrames)));
  read_geometry(ds, base);
  if (frames == 1 || !ds.FindDataElement(kPerFrame)) {
    if (frames > 1) {
      // Legacy multi-frame without functional groups: frames share the file's plane, and only a
      // single such file can make a volume (its spacing from the slice thickness).
      std::vector<Plane> out(std::size_t(frames), base);
      for (int k = 0; k < frames; ++k) out[std::size_t(k)].frame = k;
      return out;
    }
    return {base};
  }
  const gdcm::SmartPointer<gdcm::SequenceOfItems> per = sequence(ds, kPerFrame);
  const std::optional<gdcm::DataSet> shared = first_item(ds, kShared);
  if (!per || int(per->GetNumberOfItems()) != frames) return {base};  // refused later: no per-frame planes
  std::vector<Plane> out;
  for (int k = 0; k < frames; ++k) {
    const gdcm::DataSet& item = per->GetItem(gdcm::SequenceOfItems::SizeType(k + 1)).GetNestedDataSet();
    Plane p = base;
    p.frame = k;
    p.has_position = p.has_orientation = false;
    if (const auto d = frame_group(item, shared, kPlanePosition)) read_geometry(*d, p);
    if (const auto d = frame_group(item, shared, kPlaneOrientation)) read_geometry(*d, p);
    if (const auto d = frame_group(item, shared, kPixelMeasures)) read_geometry(*d, p);
    if (const auto d = frame_group(item, shared, kValueTransform)) {
      const std::vector<double> s = numbers_of(*d, kSlope), i = numbers_of(*d, kIntercept);
      if (s.size() == 1 && i.size() == 1) {
        p.has_rescale = true;
        p.slope = s[0];
        p.intercept = i[0];
      }
    }
    out.push_back(p);
  }
  return out;
}

std::vector<std::string> files_under(const std::string& path) {
  // GDCM's own messages go to stderr and may quote header values (patient attributes among
  // them): silenced. Every problem reaches the caller as a VolumeError instead.
  static const bool quiet = [] {
    gdcm::Trace::DebugOff();
    gdcm::Trace::WarningOff();
    gdcm::Trace::ErrorOff();
    return true;
  }();
  (void)quiet;
  std::error_code ec;
  if (fs::is_regular_file(path, ec)) {
    // A DICOMDIR stands for its folder; any other file for itself.
    if (io::lower(io::base_name(path)) == "dicomdir") return files_under(io::directory_of(path));
    return {path};
  }
  if (!fs::is_directory(path, ec)) fail(Kind::NotFound, path, "no such file or folder");
  gdcm::Directory d;
  d.Load(path, true);
  std::vector<std::string> files = d.GetFilenames();
  std::sort(files.begin(), files.end());
  return files;
}

std::map<std::string, SeriesGroup> group_series(const std::string& path) {
  const std::vector<std::string> files = files_under(path);
  std::map<std::string, SeriesGroup> groups;
  for (std::size_t i = 0; i < files.size(); ++i) {
    for (Plane& p : planes_of(files[i])) groups[p.series].planes.push_back(std::move(p));
    ReadProgress::file_read(i + 1, 2 * files.size());  // headers: the first half
  }
  if (groups.empty()) fail(Kind::BadData, path, "no DICOM images found");
  return groups;
}

// Stored values of one plane as int32, MONOCHROME1 turned to MONOCHROME2.
struct DecodedFile {
  std::vector<char> buffer;
  gdcm::PixelFormat format;
  bool monochrome1 = false;
  double slope = 1, intercept = 0;
  int frames = 1;
};

// Whether a native little-endian file's bytes hold a pixel data element of `bytes` (or one more,
// the even padding) whole.
bool pixel_data_complete(const std::string& data, std::size_t bytes) {
  const std::string tag("\xe0\x7f\x10\x00", 4);
  auto u32 = [&](std::size_t at) {
    std::uint32_t v = 0;
    std::memcpy(&v, data.data() + at, 4);
    return v;
  };
  bool seen = false;
  for (std::size_t at = data.find(tag, 132); at != std::string::npos; at = data.find(tag, at + 1)) {
    for (std::size_t header : {std::size_t(12), std::size_t(8)}) {  // explicit OB/OW, implicit
      if (at + header > data.size()) continue;
      if (header == 12 && (data.compare(at + 4, 2, "OW") != 0 && data.compare(at + 4, 2, "OB") != 0)) continue;
      const std::uint32_t len = u32(at + header - 4);
      if (len != bytes && len != bytes + 1) continue;
      seen = true;
      if (data.size() - (at + header) >= bytes) return true;
    }
  }
  // A length stating the image's size was found but the file ends early: cut short. None at all
  // (a layout this check does not know): left to GDCM.
  return !seen;
}

DecodedFile decode_file(const std::string& file) {
  // Read once: GDCM decodes from memory, and the completeness check below looks at the same bytes.
  std::ifstream f(file, std::ios::binary);
  if (!f) fail(Kind::NotFound, file, "cannot open");
  const std::string data((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (auto s = stamp_file(file)) ReadSources::opened(std::move(*s));
  std::istringstream stream(data);
  if (dicom_child::g_gdcm_reads) dicom_child::g_gdcm_reads(file);
  gdcm::ImageReader ir;
  ir.SetStream(stream);
  if (!ir.Read()) fail(Kind::BadData, file, "GDCM could not read the image");
  const gdcm::Image& img = ir.GetImage();
  DecodedFile d;
  d.format = img.GetPixelFormat();
  if (d.format.GetSamplesPerPixel() != 1) fail(Kind::Unsupported, file, "colour images are not volumes");
  const auto pi = img.GetPhotometricInterpretation();
  if (pi != gdcm::PhotometricInterpretation::MONOCHROME1 && pi != gdcm::PhotometricInterpretation::MONOCHROME2)
    fail(Kind::Unsupported, file, std::string("photometric interpretation ") + (pi.GetString() ? pi.GetString() : "(unknown)") +
                                      " is not a grey scale");
  d.monochrome1 = pi == gdcm::PhotometricInterpretation::MONOCHROME1;
  d.slope = img.GetSlope();
  d.intercept = img.GetIntercept();
  d.frames = img.GetNumberOfDimensions() > 2 ? int(img.GetDimension(2)) : 1;
  d.buffer.resize(img.GetBufferLength());
  // Native (uncompressed) pixel data must all be in the file: GDCM reads a file cut short without
  // complaint. The pixel data element is found by its tag and a length field that states the
  // image's size (so bytes inside other values cannot pass for it), and its value must be whole.
  // Encapsulated data is checked by its codec.
  if (!ir.GetFile().GetHeader().GetDataSetTransferSyntax().IsEncapsulated()) {
    if (!pixel_data_complete(data, d.buffer.size()))
      fail(Kind::Truncated, file, "pixel data cut short (the file ends before its " + std::to_string(d.buffer.size()) + " bytes)");
    // The element GDCM read must hold the whole image too: its raw codec copies the image's size
    // out of a shorter value (a heap overread, found by fuzz_dicom).
    const gdcm::DataSet& ds = ir.GetFile().GetDataSet();
    const gdcm::ByteValue* bv = ds.FindDataElement(kPixelData) ? ds.GetDataElement(kPixelData).GetByteValue() : nullptr;
    if (!bv || std::uint64_t(bv->GetLength()) < d.buffer.size())
      fail(Kind::BadData, file, "the pixel data holds " + std::to_string(bv ? std::uint64_t(bv->GetLength()) : std::uint64_t(0)) + " bytes, the image needs " +
                                    std::to_string(d.buffer.size()) + " (corrupt)");
  }
  if (!img.GetBuffer(d.buffer.data())) fail(Kind::BadData, file, "the pixel data could not be decoded");
  return d;
}

std::int32_t stored_value(const DecodedFile& d, std::size_t i) {
  const char* b = d.buffer.data();
  switch (d.format.GetScalarType()) {
    case gdcm::PixelFormat::UINT8: return std::int32_t(reinterpret_cast<const std::uint8_t*>(b)[i]);
    case gdcm::PixelFormat::INT8: return std::int32_t(reinterpret_cast<const std::int8_t*>(b)[i]);
    case gdcm::PixelFormat::UINT16: {
      std::uint16_t v;
      std::memcpy(&v, b + 2 * i, 2);
      return v;
    }
    case gdcm::PixelFormat::INT16: {
      std::int16_t v;
      std::memcpy(&v, b + 2 * i, 2);
      return v;
    }
    case gdcm::PixelFormat::UINT32: {
      std::uint32_t v;
      std::memcpy(&v, b + 4 * i, 4);
      return std::int32_t(std::min<std::uint32_t>(v, 0x7fffffffu));
    }
    case gdcm::PixelFormat::INT32: {
      std::int32_t v;
      std::memcpy(&v, b + 4 * i, 4);
      return v;
    }
    default: return 0;
  }
}

}  // namespace

bool dicom_supported() { return true; }

namespace dicom_child {
void (*g_gdcm_reads)(const std::string& file) = nullptr;
}  // namespace dicom_child

std::vector<DicomSeriesInfo> dicom_child::list_here(const std::string& path) {
  std::vector<DicomSeriesInfo> out;
  for (const auto& [uid, g] : group_series(path)) out.push_back(info_of(uid, g));
  return out;
}

VolumePtr dicom_child::read_here(const std::string& path, const ReadOptions& opts) {
  // The folder's stamp too: a file added to the series changes it.
  if (auto s = stamp_file(path)) ReadSources::opened(std::move(*s));
  std::map<std::string, SeriesGroup> groups = group_series(path);
  SeriesGroup* chosen = nullptr;
  if (!opts.dicom_series.empty()) {
    auto it = groups.find(opts.dicom_series);
    if (it == groups.end())
      fail(Kind::NotFound, path, "no series " + opts.dicom_series + " here; the series are:" + describe_choices(groups));
    chosen = &it->second;
  } else if (groups.size() == 1) {
    chosen = &groups.begin()->second;
  } else {
    fail(Kind::BadData, path,
         std::to_string(groups.size()) + " series here; choose one (--series UID, or NAME?series=UID):" +
             describe_choices(groups));
  }
  std::vector<Plane>& planes = chosen->planes;
  const VolumeGeometry g = check_and_sort(path, planes, opts);
  validate(g);
  io::checked_bytes(path, g.dims, 4, opts);  // the staging buffer of stored values
  const std::size_t plane_voxels = std::size_t(g.dims[0]) * std::size_t(g.dims[1]);
  // Stored values per plane, then one rescale for all when every plane shares it (integer
  // volumes stay integer), else float.
  std::vector<std::int32_t> stored(plane_voxels * planes.size());
  std::vector<double> slopes(planes.size()), intercepts(planes.size());
  std::map<std::string, std::vector<std::size_t>> by_file;
  for (std::size_t k = 0; k < planes.size(); ++k) by_file[planes[k].file].push_back(k);
  std::size_t done = 0;
  for (const auto& [file, ks] : by_file) {
    const DecodedFile d = decode_file(file);
    const std::size_t bytes = std::size_t(d.format.GetPixelSize());
    if (bytes == 0 || d.buffer.size() < plane_voxels * bytes * std::size_t(d.frames))
      fail(Kind::Truncated, file, "less pixel data than rows x columns x frames");
    const std::uint16_t bits = d.format.GetBitsStored();
    const std::int32_t mono1_max =
        d.format.GetPixelRepresentation() ? 0 : std::int32_t((std::uint64_t(1) << std::min<int>(bits, 31)) - 1);
    for (std::size_t k : ks) {
      const Plane& p = planes[k];
      if (p.frame >= d.frames) fail(Kind::Truncated, file, "fewer frames than the header lists");
      std::int32_t* dst = stored.data() + k * plane_voxels;
      const std::size_t first = std::size_t(p.frame) * plane_voxels;
      for (std::size_t i = 0; i < plane_voxels; ++i) {
        const std::int32_t v = stored_value(d, first + i);
        // MONOCHROME1 shows low values bright; turned so that high is bright as everywhere else.
        dst[i] = d.monochrome1 ? (mono1_max ? mono1_max - v : -v) : v;
      }
      slopes[k] = p.has_rescale ? p.slope : d.slope;
      intercepts[k] = p.has_rescale ? p.intercept : d.intercept;
      if (!(slopes[k] != 0) || !std::isfinite(slopes[k]) || !std::isfinite(intercepts[k]))
        fail(Kind::BadHeader, file, "rescale slope must be finite and non-zero");
    }
    done += ks.size();
    ReadProgress::file_read(planes.size() + done, 2 * planes.size());
  }
  const std::string name = io::base_name(path);
  const std::string units = planes.front().modality == "CT" ? "HU" : "";
  const bool one_rescale = std::all_of(slopes.begin(), slopes.end(), [&](double s) { return s == slopes[0]; }) &&
                           std::all_of(intercepts.begin(), intercepts.end(), [&](double i) { return i == intercepts[0]; });
  if (one_rescale)
    return io::decode_raw(path, reinterpret_cast<const std::byte*>(stored.data()), stored.size() * 4, io::RawType::I32,
                          false, g, slopes[0], intercepts[0], name, units);
  auto data = Volume::allocate(g, ScalarType::F32);
  float* out = reinterpret_cast<float*>(data.get());
  for (std::size_t k = 0; k < planes.size(); ++k)
    for (std::size_t i = 0; i < plane_voxels; ++i)
      out[k * plane_voxels + i] = float(slopes[k] * double(stored[k * plane_voxels + i]) + intercepts[k]);
  return Volume::create(g, ScalarType::F32, std::move(data), name, units);
}

}  // namespace cutaway
