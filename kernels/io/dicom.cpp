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
#include <cctype>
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
#include "kernels/io/dicom_child.hpp"
#include "kernels/io/io_util.hpp"

namespace cutaway {

// Others are not handed to GDCM, whose reader (Debian's build keeps its assertions) aborts the
// process on some of them (pydicom's DICOMDIR-nooffset).
bool is_dicom_image_file(const std::string& file) {
  std::ifstream f(file, std::ios::binary);
  std::string meta(4096, '\0');
  f.read(meta.data(), std::streamsize(meta.size()));
  meta.resize(std::size_t(f.gcount()));
  if (meta.size() < 144 || meta.compare(128, 4, "DICM") != 0) return false;
  // Group 0002 is explicit VR little endian: tag, VR, then a 2-byte length, or for OB, OW, UN,
  // SQ, UT 2 reserved bytes and a 4-byte one.
  for (std::size_t at = 132; at + 8 <= meta.size();) {
    const auto byte = [&](std::size_t i) { return std::uint32_t(static_cast<unsigned char>(meta[i])); };
    if (byte(at) != 2 || byte(at + 1) != 0) break;  // past the meta group
    const std::uint32_t element = byte(at + 2) | byte(at + 3) << 8;
    const std::string vr = meta.substr(at + 4, 2);
    std::size_t len, value;
    if (vr == "OB" || vr == "OW" || vr == "UN" || vr == "SQ" || vr == "UT") {
      if (at + 12 > meta.size()) return false;
      len = byte(at + 8) | byte(at + 9) << 8 | byte(at + 10) << 16 | byte(at + 11) << 24;
      value = at + 12;
    } else {
      len = byte(at + 6) | byte(at + 7) << 8;
      value = at + 8;
    }
    if (value + len > meta.size()) return false;
    if (element == 0x0002 && meta.compare(value, 20, "1.2.840.10008.1.3.10") == 0) return false;  // a DICOMDIR
    at = value + len;
  }
  return true;
}

namespace {

// Whether every element of a Part 10 file declares a length that fits in the bytes after it.
// GDCM allocates an element's declared length before reading it, so a file of a few bytes that
// declares gigabytes would take that much memory (found by fuzz_dicom); such a file is refused
// before GDCM sees it. The elements are walked flat (sequences and items are entered, fragments
// of compressed pixel data skipped), so the work is linear in the file's size. The data set is
// walked in its transfer syntax, or as implicit or explicit VR little
// endian as its first element shows (files that say one and are the other exist; GDCM reads
// them). A deflated data set is left to GDCM, which inflates it.
bool walk_fits(const std::string& bytes, std::size_t start, bool explicit_vr, bool big) {
  const auto u8 = [&](std::size_t i) { return std::uint32_t(static_cast<unsigned char>(bytes[i])); };
  const std::size_t n = bytes.size();
  const auto u16 = [&](std::size_t i) { return big ? u8(i) << 8 | u8(i + 1) : u8(i) | u8(i + 1) << 8; };
  const auto u32 = [&](std::size_t i) {
    return big ? u8(i) << 24 | u8(i + 1) << 16 | u8(i + 2) << 8 | u8(i + 3) : u8(i) | u8(i + 1) << 8 | u8(i + 2) << 16 | u8(i + 3) << 24;
  };
  static const std::set<std::string> long_vr = {"OB", "OD", "OF", "OL", "OV", "OW", "SQ", "SV", "UC", "UN", "UR", "UT", "UV"};
  // In an explicit little-endian data set, an element whose VR is none of these GDCM reads as
  // implicit (a 4-byte length where the VR would be): so is it checked here.
  static const std::set<std::string> known_vr = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FD", "FL", "IS", "LO", "LT",
                                                 "OB", "OD", "OF", "OL", "OV", "OW", "PN", "SH", "SL", "SQ", "SS", "ST",
                                                 "SV", "TM", "UC", "UI", "UL", "UN", "UR", "US", "UT", "UV"};
  // The sequences and items entered, innermost last: where each ends (npos: undefined length, at
  // its delimiter) and the VR mode outside it (a UN of undefined length holds an implicit-VR
  // sequence).
  struct Open {
    std::size_t end;
    bool explicit_vr;
  };
  constexpr std::size_t undefined = std::string::npos;
  std::vector<Open> open;
  bool encapsulated = false;  // inside compressed pixel data: its items are fragments, not data sets
  for (std::size_t at = start; at < n;) {
    while (!open.empty() && open.back().end != undefined && at >= open.back().end) {
      if (at > open.back().end) return false;  // an element runs past its sequence or item
      explicit_vr = open.back().explicit_vr;
      open.pop_back();
    }
    if (at + 8 > n) return false;
    const std::uint32_t group = u16(at), element = u16(at + 2);
    // A byte-swapped item tag: GDCM asserts on it (its unfinished Philips case).
    if (group == 0xFEFF && element == 0x00E0) return false;
    // An item or a delimiter outside any sequence: GDCM asserts re-reading it.
    if (group == 0xFFFE && open.empty() && !encapsulated) return false;
    std::uint64_t len;
    std::size_t value;
    std::string vr;
    // An unknown VR in a big-endian data set: GDCM then reads the whole data set again as little
    // endian, each element explicit or implicit, where no walk of ours agrees with it.
    if (big && explicit_vr && group != 0xFFFE && !known_vr.count(bytes.substr(at + 4, 2))) return false;
    if (group == 0xFFFE) {  // items and delimiters: no VR, a 4-byte length
      len = u32(at + 4);
      value = at + 8;
    } else if (explicit_vr && known_vr.count(bytes.substr(at + 4, 2))) {
      vr = bytes.substr(at + 4, 2);
      if (long_vr.count(vr)) {
        if (at + 12 > n) return false;
        len = u32(at + 8);
        value = at + 12;
      } else {
        len = u16(at + 6);
        value = at + 8;
      }
    } else {
      len = u32(at + 4);
      value = at + 8;
    }
    if (group == 0xFFFE && (element == 0xE00D || element == 0xE0DD)) {  // an item's or a sequence's end
      if (len != 0) return false;  // a delimiter has no value: GDCM and this walk would part ways
      if (element == 0xE0DD && encapsulated) {
        encapsulated = false;
      } else {
        // It must close an open container of undefined length.
        if (open.empty() || open.back().end != undefined) return false;
        explicit_vr = open.back().explicit_vr;
        open.pop_back();
      }
      at = value;
      continue;
    }
    if (len == 0xFFFFFFFFu) {  // undefined: the contents follow as elements (or items)
      if (group == 0x7FE0 && element == 0x0010) {
        if (encapsulated) return false;
        encapsulated = true;
      } else {
        if (encapsulated) return false;  // a fragment of undefined length
        open.push_back({undefined, explicit_vr});
        if (vr == "UN") explicit_vr = false;
      }
      at = value;
      continue;
    }
    if (len > n - value) return false;
    // A sequence or an item of defined length is entered too, and an implicit element whose value
    // starts with an item (GDCM reads those as sequences); anything else is skipped.
    const bool item_inside = vr.empty() && group != 0xFFFE && group != 0x7FE0 && len >= 8 && u16(value) == 0xFFFE &&
                             u16(value + 2) == 0xE000;
    const bool enter = vr == "SQ" || item_inside || (group == 0xFFFE && element == 0xE000 && !encapsulated);
    if (enter) {
      open.push_back({value + std::size_t(len), explicit_vr});
      at = value;
    } else {
      at = value + std::size_t(len);
    }
  }
  return true;
}

// The file meta information (group 0002) as GDCM reads it without reaching one of its
// assertions, which abort the process (Debian's build keeps them; found by fuzz_dicom): explicit
// VR little endian as the standard has it, or implicit where the first element carries no VR
// (GDCM reads such legacy files). Stricter than GDCM where its versions differ: no sequence, and
// of the VRs with 4-byte lengths only those older than the 2008 additions (OB, OF, OW, UN, UT),
// whose length field every GDCM reads the same way.
struct MetaGroup {
  bool ok = false;
  std::size_t end = 0;     // where the data set starts
  std::string syntax;      // (0002,0010), padding kept
};

MetaGroup meta_group(const std::string& bytes) {
  const auto u8 = [&](std::size_t i) { return std::uint32_t(static_cast<unsigned char>(bytes[i])); };
  static const std::set<std::string> short_vr = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FD", "FL", "IS", "LO", "LT",
                                                 "PN", "SH", "SL", "SS", "ST", "TM", "UI", "UL", "US"};
  static const std::set<std::string> long_vr = {"OB", "OF", "OW", "UN", "UT"};
  static const std::set<std::string> other_vr = {"OD", "OL", "OV", "SQ", "SV", "UC", "UR", "UV"};
  const std::size_t n = bytes.size();
  MetaGroup m;
  std::size_t at = 132;
  if (n < at + 8) return m;
  const auto vr_at = [&](std::size_t i) { return bytes.substr(i + 4, 2); };
  const std::string first = vr_at(at);
  const bool expl = short_vr.count(first) || long_vr.count(first) || other_vr.count(first);
  while (at + 8 <= n && u8(at) == 2 && u8(at + 1) == 0) {
    const std::uint32_t element = u8(at + 2) | u8(at + 3) << 8;
    std::uint64_t len;
    std::size_t value;
    const std::string vr = vr_at(at);
    if (!expl) {
      len = u8(at + 4) | u8(at + 5) << 8 | u8(at + 6) << 16 | u8(at + 7) << 24;
      value = at + 8;
    } else if (long_vr.count(vr)) {
      if (at + 12 > n) return m;
      len = u8(at + 8) | u8(at + 9) << 8 | u8(at + 10) << 16 | u8(at + 11) << 24;
      value = at + 12;
    } else if (short_vr.count(vr)) {
      len = u8(at + 6) | u8(at + 7) << 8;
      value = at + 8;
    } else {
      return m;  // a sequence, a newer long VR, or no VR at all, in an explicit meta group
    }
    if (len > n - value) return m;  // an undefined length (0xFFFFFFFF) too
    if (element == 0x0010) m.syntax = bytes.substr(value, std::size_t(len));
    at = value + std::size_t(len);
  }
  m.ok = true;
  m.end = at;
  return m;
}

// Why GDCM must not read the file (empty: it may).
std::string unfit(const std::string& bytes) {
  const std::size_t n = bytes.size();
  const MetaGroup meta = meta_group(bytes);
  if (!meta.ok) return "the file meta information (group 0002) is malformed";
  const std::size_t at = meta.end;
  std::string ts = meta.syntax;
  // No whole element after the meta group (8 bytes: a tag and a length at least): GDCM (3.0)
  // asserts reading the data set's first tag at the end of the stream, which aborts the process
  // (found by fuzz_dicom).
  if (n - at < 8) return "no data set follows the file meta information";
  while (!ts.empty() && (ts.back() == '\0' || ts.back() == ' ')) ts.pop_back();
  if (ts == "1.2.840.10008.1.2.1.99") return "";  // deflated: GDCM's business
  // The transfer syntax says how the data set is encoded (none: implicit VR little endian), but
  // files exist whose data set is implicit while the syntax says explicit, and the reverse: as
  // GDCM and pydicom do, the first element decides (two capital letters where a VR would be).
  bool expl = !ts.empty() && ts != "1.2.840.10008.1.2";
  if (at + 6 <= n) {
    const bool looks_explicit = std::isupper(static_cast<unsigned char>(bytes[at + 4])) &&
                                std::isupper(static_cast<unsigned char>(bytes[at + 5]));
    if (expl != looks_explicit && (ts.empty() || ts == "1.2.840.10008.1.2" || !looks_explicit)) expl = looks_explicit;
  }
  return walk_fits(bytes, at, expl, expl && ts == "1.2.840.10008.1.2.2") ? "" : "an element's length runs past the end of the file";
}

using io::fail;
using Kind = VolumeError::Kind;
namespace fs = std::filesystem;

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
    if (const std::string why = unfit(bytes); !why.empty())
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

struct SeriesGroup {
  std::vector<Plane> planes;
};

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

Vec3d vec(const double* v) { return {v[0], v[1], v[2]}; }

// Sorted planes, their volume geometry; VolumeError where they do not make one volume.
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
