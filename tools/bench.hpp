// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace cutaway::bench {

struct Record {
  std::string backend, volume, preset, quality, device;
  std::string classification = "post";  // "post" or "pre-integrated"
  int width = 0, height = 0, views = 0, frames = 0;
  double ms_median = 0, ms_p95 = 0, samples_per_s = 0;
  double psnr_db = 0, max_abs_err = 0;
  double texture_fraction = 0;  // samples_per_s over the card's measured texture rate (GPU only)
};

// The speed-accuracy trade as an SVG scatter plot: time per frame (log) against PSNR.
void write_tradeoff_svg(const std::vector<Record>& records, const std::string& path);

struct PartsBenchOptions {
  std::vector<std::string> backends;
  std::string data_dir = "/usr/share/mricron/templates/";  // ch2.nii.gz and aal.nii.gz
  std::string quality = "standard";
  std::string device;
  int width = 1024, height = 1024, views = 16, repeat = 0;  // repeat 0: 3 on the CPU, 20 on the GPU
};

// Prints the part-count table and returns its records.
nlohmann::json run_parts_bench(const PartsBenchOptions& o);

}  // namespace cutaway::bench
