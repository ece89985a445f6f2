// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The checks of a DICOM file's bytes that keep GDCM from reading what would abort or exhaust the
// process (dicom_bytes.cpp; is_dicom_image_file, in dicom.hpp, is the other).

#include <string>

namespace cutaway {

// Why GDCM must not read the Part 10 file whose bytes these are ("": it may): a malformed file
// meta group, no data set after it, or an element whose declared length runs past the end of the
// file (GDCM allocates a declared length before reading it).
std::string dicom_unfit(const std::string& bytes);

}  // namespace cutaway
