// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// cutaway-bench --parts: frame time against part count (slabs of Colin27, and AAL's 116 labels),
// at rest and exploded, with the re-cut and layout times.

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>

#include "kernels/core/error.hpp"
#include "kernels/io/volume_io.hpp"
#include "kernels/parts/exploded.hpp"
#include "kernels/render/renderer.hpp"
#include "tools/bench.hpp"

namespace cutaway::bench {

namespace {

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double p95(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, std::size_t(0.95 * double(v.size() - 1) + 0.5))];
}

}  // namespace

nlohmann::json run_parts_bench(const PartsBenchOptions& o) {
  const VolumePtr ch2 = open_volume(o.data_dir + "ch2.nii.gz");
  VolumePtr aal;
  try {
    aal = open_volume(o.data_dir + "aal.nii.gz");
  } catch (const std::exception& e) {
    std::printf("# %s: the 116-part rows are left out\n", e.what());
  }
  const double aspect = double(o.width) / o.height;
  nlohmann::json out = nlohmann::json::array();
  std::printf("%-8s %-6s %7s %9s %9s %7s %10s %9s %10s %8s\n", "backend", "parts", "explode", "ms_med", "ms_p95", "x1part",
              "Gsample/s", "recut_ms", "layout_ms", "iters");
  for (const std::string& b : o.backends) {
    auto r = make_renderer(b);
    const bool on_gpu = b == "cuda";
    const int repeat = o.repeat > 0 ? o.repeat : (on_gpu ? 20 : 3);
    std::map<double, double> one_part_ms;
    std::vector<int> counts = {1, 2, 4, 8, 16, 32};
    if (aal) counts.push_back(116);
    for (double f : {0.0, 1.0}) {
      for (int n : counts) {
        Scene s;
        s.volume = ch2;
        s.transfer_function = make_preset("MR-Default", ch2->min_value(), ch2->max_value());
        s.quality = quality_preset(o.quality);
        s.width = o.width;
        s.height = o.height;
        CutSpec cut;
        if (n == 116) {
          s.labels = aal;
          cut.by_label = true;
          // At rest the context completes the head, so the scene covers the same volume as one part.
          s.context_opacity = f == 0 ? 1.0 : 0.1;
        } else {
          cut.slab_axis = 2;
          cut.slabs = n;
        }
        ExplodeSpec ex;
        ex.k.progress = f;
        const Camera start = orbit_camera(ch2->geometry(), 30, 10, aspect);
        auto t0 = std::chrono::steady_clock::now();
        s.parts = cut_parts(*ch2, s.labels.get(), cut);
        const double cut_ms = ms_since(t0);
        const std::vector<LayoutBody> bodies = layout_bodies(*ch2, s.labels.get(), s.parts);
        t0 = std::chrono::steady_clock::now();
        const LayoutResult lr = layout_parts(*ch2, s.parts, bodies, ex, start.position);
        const double layout_ms = ms_since(t0);
        // The same framing for every count at one explode factor: the exploded extent of the slabs
        // changes little with the count.
        const auto corners = parts_extent(*ch2, s.labels.get(), s.parts);
        std::vector<double> times, setup;
        double samples = 0, sample_ms = 0;
        for (int v = 0; v < o.views; ++v) {
          const double az = o.views == 1 ? 30.0 : 360.0 * v / o.views;
          s.camera = orbit_camera(corners, az, 10, aspect);
          FrameStats st;
          r->render(s, &st);  // warm-up
          for (int i = 0; i < repeat; ++i) {
            r->render(s, &st);
            times.push_back(st.render_ms);
            samples += double(st.samples);
            sample_ms += st.render_ms;
          }
        }
        // Re-cut: new parts for the renderer (cut, compile, upload), the camera unchanged.
        for (int i = 0; i < 5; ++i) {
          t0 = std::chrono::steady_clock::now();
          s.parts = cut_parts(*ch2, s.labels.get(), cut);
          layout_parts(*ch2, s.parts, bodies, ex, start.position, &lr.offsets);
          for (auto& p : s.parts) p.offset = p.offset + Vec3d{1e-3 * (i + 1), 0, 0};  // a new part table each time
          const double host_ms = ms_since(t0);
          FrameStats st;
          r->render(s, &st);
          setup.push_back(host_ms + st.setup_ms);
        }
        const double med = median(times);
        if (n == 1) one_part_ms[f] = med;
        const double ratio = one_part_ms.count(f) && one_part_ms[f] > 0 ? med / one_part_ms[f] : 0;
        const double rate = sample_ms > 0 ? samples / (sample_ms * 1e-3) : 0;
        std::printf("%-8s %-6d %7.1f %9.3f %9.3f %7.2f %10.2f %9.3f %10.3f %8d\n", b.c_str(), n, f, med, p95(times), ratio,
                    rate * 1e-9, median(setup), layout_ms + cut_ms, lr.iterations);
        std::fflush(stdout);
        out.push_back({{"backend", b}, {"device", on_gpu ? o.device : "cpu"}, {"volume", n == 116 ? "ch2.nii.gz+aal.nii.gz" : "ch2.nii.gz"},
                       {"parts", n}, {"cut", n == 116 ? "labels" : "z slabs"}, {"explode", f}, {"quality", o.quality},
                       {"width", o.width}, {"height", o.height}, {"views", o.views}, {"frames", times.size()},
                       {"ms_median", med}, {"ms_p95", p95(times)}, {"ratio_to_one_part", ratio}, {"samples_per_s", rate},
                       {"recut_ms", median(setup)}, {"cut_ms", cut_ms}, {"layout_ms", layout_ms},
                       {"layout_iterations", lr.iterations}, {"layout_converged", lr.converged}});
      }
    }
  }
  return out;
}

}  // namespace cutaway::bench
