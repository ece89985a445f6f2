// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The names (and colours) of a label map's labels, from the table that comes beside it: the
// `.txt` of an mricron/FSL atlas ("1 Precentral_L 2001"), a 3D Slicer colour table or FreeSurfer
// LUT ("17 Left-Hippocampus 220 216 20 0"), an ITK-SNAP label description
// ("1 255 0 0 1 1 1 \"Liver\"").

#include <array>
#include <map>
#include <optional>
#include <string>
#include <string_view>

namespace cutaway::io {

struct LabelEntry {
  std::string name;                               // valid UTF-8, at most kMaxLabelName bytes
  std::optional<std::array<double, 3>> color;     // RGB in [0, 1], where the table gives one
};
using LabelTable = std::map<int, LabelEntry>;

inline constexpr std::size_t kMaxLabelTableBytes = 4u << 20;
inline constexpr std::size_t kMaxLabelName = 128;

// Reads a table's text: one label per line (index 1 to 65535), '#' comments and lines that read
// as none of the formats skipped. A hostile table costs at most its bounded size: names are cut
// to kMaxLabelName and made valid UTF-8.
LabelTable parse_label_table(std::string_view text);

// The table beside a label map at `path` (for `aal.nii.gz`: `aal.nii.txt`, `aal.txt`,
// `aal.ctbl`, `aal.label`, the first that exists; a file larger than kMaxLabelTableBytes is not
// read). With `root`, a table whose real path (links resolved) is outside that folder is not
// read either. Empty where there is none.
LabelTable read_label_table_beside(const std::string& path, const std::string& root = "");

}  // namespace cutaway::io
