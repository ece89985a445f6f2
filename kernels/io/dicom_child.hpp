// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// DICOM is read in a child process, cutaway-dicom-reader: GDCM asserts, faults or allocates
// gigabytes on some crafted files (docs/RELIABILITY.md), and in the server's process any of those
// would stop every session. The child reads the series with the functions below and streams the
// result (or the error) back; read_dicom and list_dicom_series (dicom.hpp) start it, and turn its
// death into the load's VolumeError naming the file it was reading. Internal to kernels/io, the
// helper's main and the tests.

#include <string>
#include <vector>

#include "kernels/io/dicom.hpp"

namespace cutaway::dicom_child {

// The readers themselves, in this process (the child runs them; so do the fuzzers, to find what
// the child would die of).
std::vector<DicomSeriesInfo> list_here(const std::string& path);
VolumePtr read_here(const std::string& path, const ReadOptions& opts);

// Called with each file just before GDCM reads it (the child tells the parent).
extern void (*g_gdcm_reads)(const std::string& file);

// The helper's main: `cutaway-dicom-reader list PATH` or `cutaway-dicom-reader read PATH SERIES
// TOLERANCE MAX_BYTES`, the answer on standard output.
int reader_main(int argc, char** argv);

}  // namespace cutaway::dicom_child
