// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// cutaway-bench: fixed views of real volumes and the phantom at every quality preset on every
// available backend; time per frame, sample rate, and error against the reference renderer.

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>
#include <sys/stat.h>

#include "kernels/core/error.hpp"
#include "kernels/io/volume_io.hpp"
#include "kernels/render/progressive.hpp"
#include "kernels/render/renderer.hpp"
#include "tools/bench.hpp"
#include "tools/cli.hpp"

#if defined(CUTAWAY_HAVE_CUDA)
#include "kernels/cuda/cuda_renderer.hpp"
#endif

using namespace cutaway;
using bench::Record;

namespace {

const char* kUsage = R"(cutaway-bench: speed and accuracy of every quality preset on every backend

  --quick              ch2better.nii.gz and phantom:256 at 512x512, one view (a 2-core CPU: minutes)
  --backend LIST       comma-separated: cpu,cuda (default: every available one)
  --volume LIST        comma-separated volume specs (default: ch2better.nii.gz from mricron-data and phantom:256)
  --quality LIST       default interactive,standard,high,reference (with --parts: one quality, default standard)
  --classification L   of post, pre-integrated, auto (default post,pre-integrated): each quality's
                       knobs with each
  --tf LIST            transfer-function presets (default: CT-AAA,CT-Bone,CT-Muscle for a CT volume,
                       MR-Default for others); a preset that does not suit a volume's units is skipped
                       (--backends, --volumes, --qualities, --classifications, --tfs: the old names, deprecated)
  --size WxH           default 512x512 (--quick) or 1024x1024
  --views N            orbit views per volume (default 1 with --quick, else 16)
  --repeat N           timed frames per view (default 3 on the CPU, 20 on the GPU)
  --json FILE          write the records
  --plot FILE          write the speed-accuracy plot (SVG)
  --replot FILE        with --plot: draw the plot from records written earlier by --json, render nothing
  --progressive FILE   also: each quality's progressive still (its passes averaged as the server
                       sends them): error against the reference and time after each pass, a table
                       after the others and the records in FILE
  --parts              instead: frame time for 1, 2, 4, 8, 16, 32 z slabs of ch2.nii.gz and AAL's 116
                       labels, at rest and exploded, with re-cut and layout times (records have "parts")
)";

const char* kCh2 = "/usr/share/mricron/templates/ch2better.nii.gz";

bool exists(const std::string& p) {
  struct stat st {};
  return ::stat(p.c_str(), &st) == 0;
}

std::string short_name(const std::string& spec) {
  const auto p = spec.find_last_of('/');
  return p == std::string::npos ? spec : spec.substr(p + 1);
}

}  // namespace

int main(int argc, char** argv) {
  try {
    // Singular names that take a list, as every other tool's; the plural ones of before still work.
    const cli::Args a(argc, argv, {"help", "quick", "parts"},
                      {"backend", "volume", "quality", "classification", "tf", "size", "views", "repeat", "json", "plot", "progressive",
                       "replot"},
                      {{"backends", "backend"}, {"volumes", "volume"}, {"qualities", "quality"}, {"classifications", "classification"},
                       {"tfs", "tf"}});
    if (a.has("help")) {
      std::cout << kUsage;
      return 0;
    }
    if (a.has("replot")) {
      if (!a.has("plot")) throw InvalidArgument("--replot needs --plot FILE");
      std::ifstream in(a.get("replot"));
      if (!in) throw Error(a.get("replot") + ": cannot open");
      std::vector<Record> records;
      for (const auto& j : nlohmann::json::parse(in)) {
        Record r;
        r.backend = j.at("backend");
        r.volume = j.at("volume");
        r.quality = j.at("quality");
        r.classification = j.value("classification", "post");
        r.width = j.at("width");
        r.height = j.at("height");
        r.ms_median = j.at("ms_median");
        r.psnr_db = j.at("psnr_db");
        records.push_back(r);
      }
      bench::write_tradeoff_svg(records, a.get("plot"));
      return 0;
    }
    const bool quick = a.has("quick");
    int width = quick ? 512 : 1024, height = width;
    a.size("size", width, height);
    const int views = int(a.number("views", quick ? 1 : 16, 1, 360));

    std::vector<std::string> backends;
    if (a.has("backend")) {
      backends = cli::split(a.get("backend"), ',');
    } else {
      backends.push_back("cpu");
      if (cuda_available()) backends.push_back("cuda");
    }
    std::string why;
    const bool gpu = cuda_available(&why);
    if (!gpu) std::printf("# CUDA backend not run: %s\n", why.c_str());

    std::vector<std::string> volumes;
    if (a.has("volume")) {
      volumes = cli::split(a.get("volume"), ',');
    } else {
      if (exists(kCh2)) volumes.push_back(kCh2);
      else std::printf("# %s missing (apt-get install mricron-data); benchmarking the phantom only\n", kCh2);
      volumes.push_back("phantom:256");
    }
    const std::vector<std::string> qualities =
        cli::split(a.get("quality", "interactive,standard,high,reference"), ',');
    std::vector<Classification> classifications;
    for (const auto& c : cli::split(a.get("classification", "post,pre-integrated"), ','))
      classifications.push_back(classification_from_name(c));

    double tex_rate = 0;
    std::string device = "cpu";
#if defined(CUTAWAY_HAVE_CUDA)
    if (gpu) {
      const TextureRate tr = measure_texture_rate(301, 370, 316);
      tex_rate = tr.samples_per_s;
      device = tr.device;
      std::printf("# %s: trilinear u8 3D-texture rate %.1f G samples/s (%.3f ms for %.0f M samples)\n", tr.device.c_str(),
                  tex_rate * 1e-9, tr.ms, double(tr.samples) * 1e-6);
    }
#endif

    if (a.has("parts")) {
      bench::PartsBenchOptions o;
      o.backends = backends;
      o.width = width;
      o.height = height;
      o.views = views;
      o.repeat = int(a.number("repeat", 0, 0, 10000));
      o.quality = a.get("quality", "standard");
      o.device = device;
      const nlohmann::json j = bench::run_parts_bench(o);
      if (a.has("json")) {
        std::ofstream f(a.get("json"));
        f << j.dump(2) << "\n";
        if (!f) throw Error(a.get("json") + ": cannot write");
      }
      return 0;
    }

    std::vector<Record> records;
    nlohmann::json progressive = nlohmann::json::array();  // --progressive: one record per pass count
    std::map<std::string, std::unique_ptr<Renderer>> renderers;
    for (const auto& b : backends) renderers[b] = make_renderer(b);

    std::printf("%-8s %-18s %-12s %-11s %-5s %9s %9s %10s %8s %7s %6s\n", "backend", "volume", "preset", "quality", "class",
                "ms_med", "ms_p95", "Gsample/s", "psnr_dB", "maxerr", "tex%");
    for (const auto& spec : volumes) {
      const VolumePtr vol = open_volume(spec);
      const bool ct = vol->units() == "HU";
      for (const auto& tf_name : cli::split(a.get("tf", ct ? "CT-AAA,CT-Bone,CT-Muscle" : "MR-Default"), ',')) {
      if ((tf_name.rfind("CT-", 0) == 0) != ct) continue;  // a CT preset on MR values (or the reverse) means nothing
      Scene base;
      base.volume = vol;
      base.width = width;
      base.height = height;
      base.transfer_function = make_preset(tf_name, vol->min_value(), vol->max_value());
      std::vector<Camera> cams;
      for (int v = 0; v < views; ++v)
        cams.push_back(orbit_camera(vol->geometry(), views == 1 ? 30.0 : 360.0 * v / views, views == 1 ? 10.0 : 0.0,
                                    double(width) / height));
      // References per view and shading mode, computed once (on the GPU when there is one).
      std::map<std::pair<int, bool>, ImageF> refs;
      std::map<bool, std::vector<double>> ref_ms;
      auto reference = [&](int v, bool shading) -> const ImageF& {
        auto key = std::make_pair(v, shading);
        auto it = refs.find(key);
        if (it != refs.end()) return it->second;
        Scene s = base;
        s.camera = cams[std::size_t(v)];
        s.quality.shading = shading;
        const auto t0 = std::chrono::steady_clock::now();
        ImageF img = render_reference(s, gpu);
        ref_ms[shading].push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
        return refs.emplace(key, std::move(img)).first->second;
      };

      for (const auto& q : qualities) {
        for (const Classification cls : classifications)
        for (const auto& b : backends) {
          Renderer& r = *renderers[b];
          const bool on_gpu = b == "cuda";
          Scene s = base;
          s.quality = quality_preset(q);
          s.quality.classification = cls;
          // The CPU renders the reference quality only as the reference itself.
          if (q == "reference" && !on_gpu) continue;
          const int repeat = int(a.number("repeat", on_gpu ? 20 : (q == "high" ? 2 : 3), 1, 10000));
          std::vector<double> times;
          double samples = 0, sample_ms = 0, se = 0, maxerr = 0, n = 0;
          for (int v = 0; v < views; ++v) {
            s.camera = cams[std::size_t(v)];
            FrameStats st;
            Image img = r.render(s, &st);  // warm-up
            for (int i = 0; i < repeat; ++i) {
              img = r.render(s, &st);
              times.push_back(st.render_ms);
              samples += double(st.samples);
              sample_ms += st.render_ms;
            }
            const ImageError e = compare(img, reference(v, s.quality.shading));
            se += e.rmse * e.rmse;
            maxerr = std::max(maxerr, e.max_abs_err);
            n += 1;
          }
          Record rec;
          rec.backend = b;
          rec.volume = short_name(spec);
          rec.preset = base.transfer_function.name;
          rec.quality = q;
          rec.classification = classification_name(cls);
          rec.device = on_gpu ? device : "cpu";
          rec.width = width;
          rec.height = height;
          rec.views = views;
          rec.frames = int(times.size());
          rec.ms_median = cli::percentile(times, 0.5);
          rec.ms_p95 = cli::percentile(times, 0.95);
          rec.samples_per_s = sample_ms > 0 ? samples / (sample_ms * 1e-3) : 0;
          const double rmse = std::sqrt(se / n);
          rec.psnr_db = rmse > 0 ? std::min(99.0, 20 * std::log10(255.0 / rmse)) : 99.0;
          rec.max_abs_err = maxerr;
          rec.texture_fraction = on_gpu && tex_rate > 0 ? rec.samples_per_s / tex_rate : 0;
          records.push_back(rec);
          std::printf("%-8s %-18s %-12s %-11s %-5s %9.3f %9.3f %10.2f %8.2f %7.0f %6.1f\n", rec.backend.c_str(), rec.volume.c_str(),
                      rec.preset.c_str(), rec.quality.c_str(), cls == Classification::PreIntegrated ? "pre" : classification_name(cls), rec.ms_median,
                      rec.ms_p95, rec.samples_per_s * 1e-9, rec.psnr_db, rec.max_abs_err, rec.texture_fraction * 100);
          std::fflush(stdout);
          // The progressive still: passes k = 0 .. passes-1 averaged (StillAccumulator, as the
          // server does), the error of the mean after each, over the views.
          if (a.has("progressive") && s.quality.passes > 1) {
            std::vector<double> pass_se(std::size_t(s.quality.passes), 0), pass_ms(std::size_t(s.quality.passes), 0);
            for (int v = 0; v < views; ++v) {
              s.camera = cams[std::size_t(v)];
              StillAccumulator acc;
              Image mean;
              double spent = 0;
              for (int k = 0; k < s.quality.passes; ++k) {
                Scene p = s;
                p.pass = std::uint32_t(k);
                FrameStats st;
                Image img = r.render(p, &st);
                spent += st.render_ms;
                if (k == 0) acc.start(img), mean = std::move(img);
                else acc.add(img, mean);
                const ImageError e = compare(mean, reference(v, s.quality.shading));
                pass_se[std::size_t(k)] += e.rmse * e.rmse;
                pass_ms[std::size_t(k)] += spent;
              }
            }
            for (int k = 0; k < s.quality.passes; ++k) {
              const double rmse = std::sqrt(pass_se[std::size_t(k)] / views);
              progressive.push_back({{"backend", b}, {"device", on_gpu ? device : "cpu"}, {"volume", short_name(spec)},
                                     {"preset", base.transfer_function.name}, {"quality", q},
                                     {"classification", classification_name(cls)}, {"width", width}, {"height", height},
                                     {"views", views}, {"passes", k + 1},
                                     // what the server sends: 2, 4, 8, ... passes and the last
                                     {"sent", next_sent_passes(k, s.quality.passes) == k + 1},
                                     {"ms_total", pass_ms[std::size_t(k)] / views},
                                     {"psnr_db", rmse > 0 ? std::min(99.0, 20 * std::log10(255.0 / rmse)) : 99.0}});
            }
          }
        }
      }
      // The reference renderer's own cost, as the last point of the trade.
      for (const auto& [shading, ms] : ref_ms) {
        Record rec;
        rec.backend = gpu ? "cuda-reference" : "reference";
        rec.volume = short_name(spec);
        rec.preset = base.transfer_function.name;
        rec.quality = shading ? "reference+shading" : "reference";
        rec.device = gpu ? device : "cpu";
        rec.width = width;
        rec.height = height;
        rec.views = views;
        rec.frames = int(ms.size());
        rec.ms_median = cli::percentile(ms, 0.5);
        rec.ms_p95 = cli::percentile(ms, 0.95);
        rec.psnr_db = 99;
        records.push_back(rec);
        std::printf("%-8s %-18s %-12s %-11s %-5s %9.1f %9.1f %10s %8s %7s %6s\n", rec.backend.substr(0, 8).c_str(),
                    rec.volume.c_str(), rec.preset.c_str(), rec.quality.substr(0, 11).c_str(), "post", rec.ms_median,
                    rec.ms_p95, "-", "(ref)", "0", "-");
      }
      }
    }
    if (a.has("progressive")) {
      std::printf("\nprogressive stills: the mean of the first n passes against the reference (sent: what the server\n"
                  "sends, the means of 2, 4, 8, ... passes and the last)\n");
      std::printf("%-8s %-18s %-12s %-11s %-5s %6s %4s %10s %8s\n", "backend", "volume", "preset", "quality", "class", "passes",
                  "sent", "ms_total", "psnr_dB");
      for (const auto& r : progressive)
        std::printf("%-8s %-18s %-12s %-11s %-5s %6d %4s %10.2f %8.2f\n", r["backend"].get<std::string>().c_str(),
                    r["volume"].get<std::string>().c_str(), r["preset"].get<std::string>().c_str(),
                    r["quality"].get<std::string>().c_str(),
                    r["classification"] == "pre-integrated" ? "pre" : r["classification"].get<std::string>().c_str(),
                    r["passes"].get<int>(), r["sent"].get<bool>() ? "yes" : "-", r["ms_total"].get<double>(),
                    r["psnr_db"].get<double>());
      std::ofstream f(a.get("progressive"));
      f << progressive.dump(2) << "\n";
      if (!f) throw Error(a.get("progressive") + ": cannot write");
    }
    if (a.has("json")) {
      nlohmann::json j = nlohmann::json::array();
      for (const auto& r : records)
        j.push_back({{"backend", r.backend}, {"device", r.device}, {"volume", r.volume}, {"preset", r.preset},
                     {"quality", r.quality}, {"classification", r.classification}, {"width", r.width}, {"height", r.height}, {"views", r.views},
                     {"frames", r.frames}, {"ms_median", r.ms_median}, {"ms_p95", r.ms_p95},
                     {"samples_per_s", r.samples_per_s}, {"psnr_db", r.psnr_db}, {"max_abs_err", r.max_abs_err},
                     {"texture_rate_samples_per_s", tex_rate}, {"texture_fraction", r.texture_fraction}});
      std::ofstream f(a.get("json"));
      f << j.dump(2) << "\n";
      if (!f) throw Error(a.get("json") + ": cannot write");
    }
    if (a.has("plot")) bench::write_tradeoff_svg(records, a.get("plot"));
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cutaway-bench: %s\n", e.what());
    return 2;
  }
}
