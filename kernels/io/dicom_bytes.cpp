// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// What is checked of a DICOM file's bytes before GDCM may read it (kernels/io/dicom_bytes.hpp):
// Part 10 image files only (no DICOMDIR), and every element's declared length within the file.
// No GDCM here; dicom.cpp reads the files that pass.
#include "kernels/io/dicom_bytes.hpp"

#include <cctype>
#include <cstdint>
#include <fstream>
#include <set>
#include <string>

#include "kernels/io/dicom.hpp"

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

}  // namespace

std::string dicom_unfit(const std::string& bytes) {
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

}  // namespace cutaway
