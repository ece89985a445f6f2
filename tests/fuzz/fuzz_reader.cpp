// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// One volume reader on arbitrary bytes, built once per format (CUTAWAY_FUZZ_EXT: ".nii",
// ".nii.gz", ".nrrd", ".mha", ".dat", ".dcm"). A reader may refuse the input with a
// cutaway::Error (VolumeError, InvalidArgument); anything else (a crash, a sanitizer report, an
// exception of another type, an allocation past the limit) is a finding. For ".dat" the input is
// the descriptor; its raw file is the rest of the input after the first NUL byte.

#include <cstring>

#include "kernels/core/error.hpp"
#include "kernels/io/dicom.hpp"
#include "kernels/io/volume_io.hpp"
#include "tests/fuzz/fuzz_common.hpp"

// GDCM in this process: what would stop the DICOM reader's child process is what is looked for.
extern "C" int LLVMFuzzerInitialize(int*, char***) {
  cutaway::set_dicom_isolation(false);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace cutaway;
  const std::string ext = CUTAWAY_FUZZ_EXT;
  std::string path;
  if (ext == ".dat") {
    const auto* nul = static_cast<const std::uint8_t*>(std::memchr(data, 0, size));
    const std::size_t head = nul ? std::size_t(nul - data) : size;
    path = fuzz::write_file("input.dat", data, head);
    fuzz::write_file("input.raw", nul ? nul + 1 : data, nul ? size - head - 1 : 0);
  } else {
    path = fuzz::write_file("input" + ext, data, size);
  }
  ReadOptions opts;
  opts.max_bytes = std::uint64_t(64) << 20;  // as a server with a small budget
  try {
    read_volume(path, opts);
  } catch (const Error&) {
  }
  return 0;
}
