// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <sstream>

#include "kernels/core/error.hpp"
#include "tools/bench.hpp"

namespace cutaway::bench {

void write_tradeoff_svg(const std::vector<Record>& all, const std::string& path) {
  // The reference renders score 99 dB by definition: they are listed, not plotted.
  std::vector<Record> records, refs;
  for (const auto& r : all) (r.quality.rfind("reference", 0) == 0 && r.psnr_db >= 99 ? refs : records).push_back(r);
  const double W = 1000, H = 490 + 14 * double(refs.size()), L = 70, R = 400, T = 40, B = 70 + 14 * double(refs.size());
  double tmin = 1e30, tmax = 0, pmin = 1e30, pmax = 0;
  for (const auto& r : records) {
    tmin = std::min(tmin, r.ms_median);
    tmax = std::max(tmax, r.ms_median);
    pmin = std::min(pmin, r.psnr_db);
    pmax = std::max(pmax, std::min(r.psnr_db, 99.0));
  }
  if (records.empty()) tmin = 0.1, tmax = 1000, pmin = 20, pmax = 60;
  const double lt0 = std::floor(std::log10(std::max(tmin, 1e-3))), lt1 = std::ceil(std::log10(std::max(tmax, 1e-3)) + 1e-9);
  const double p0 = std::floor(pmin / 10) * 10, p1 = std::max(p0 + 10, std::ceil(pmax / 10) * 10);
  auto X = [&](double ms) { return L + (std::log10(std::max(ms, 1e-3)) - lt0) / std::max(1.0, lt1 - lt0) * (W - L - R); };
  auto Y = [&](double p) { return H - B - (std::min(p, 99.0) - p0) / (p1 - p0) * (H - T - B); };
  std::ostringstream s;
  s << "<svg xmlns='http://www.w3.org/2000/svg' width='" << W << "' height='" << H << "' font-family='sans-serif' font-size='12'>\n";
  s << "<rect width='100%' height='100%' fill='white'/>\n";
  s << "<text x='" << L << "' y='22' font-size='15'>Cutaway speed-accuracy trade (PSNR against the reference)</text>\n";
  for (double e = lt0; e <= lt1; ++e) {
    const double x = X(std::pow(10, e));
    s << "<line x1='" << x << "' y1='" << T << "' x2='" << x << "' y2='" << H - B << "' stroke='#ddd'/>";
    s << "<text x='" << x << "' y='" << H - B + 16 << "' text-anchor='middle'>" << std::pow(10, e) << "</text>\n";
  }
  for (double p = p0; p <= p1 + 1e-9; p += 10) {
    const double y = Y(p);
    s << "<line x1='" << L << "' y1='" << y << "' x2='" << W - R << "' y2='" << y << "' stroke='#ddd'/>";
    s << "<text x='" << L - 6 << "' y='" << y + 4 << "' text-anchor='end'>" << p << "</text>\n";
  }
  s << "<text x='" << (L + W - R) / 2 << "' y='" << H - B + 36 << "' text-anchor='middle'>time per frame, ms (log)</text>\n";
  s << "<text x='18' y='" << (T + H - B) / 2 << "' transform='rotate(-90 18 " << (T + H - B) / 2 << ")' text-anchor='middle'>PSNR, dB</text>\n";
  const char* palette[] = {"#1f77b4", "#d62728", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b"};
  std::map<std::string, int> series;
  auto name = [](const Record& r) {
    return r.backend + " / " + r.volume + " " + r.preset + " " + r.classification + " " + std::to_string(r.width) + "x" +
           std::to_string(r.height);
  };
  // One colour per backend, volume, transfer function and size; the classifications share it.
  std::map<std::string, int> colors;
  for (const auto& r : records) {
    series.emplace(name(r), 0);
    colors.emplace(r.backend + r.volume + r.preset + std::to_string(r.width), 0);
  }
  int i = 0;
  for (auto& kv : series) kv.second = i++;
  i = 0;
  for (auto& kv : colors) kv.second = i++;
  for (const auto& kv : series) {
    const Record& first = *std::find_if(records.begin(), records.end(), [&](const Record& r) { return name(r) == kv.first; });
    const char* color = palette[colors[first.backend + first.volume + first.preset + std::to_string(first.width)] % 6];
    std::vector<const Record*> pts;
    for (const auto& r : records)
      if (name(r) == kv.first) pts.push_back(&r);
    std::sort(pts.begin(), pts.end(), [](auto* a, auto* b) { return a->ms_median < b->ms_median; });
    // Pre-integrated curves dashed beside their post-classified ones.
    s << "<polyline fill='none' stroke='" << color << "'"
      << (kv.first.find("pre-integrated") != std::string::npos ? " stroke-dasharray='6 3'" : "") << " points='";
    for (auto* r : pts) s << X(r->ms_median) << "," << Y(r->psnr_db) << " ";
    s << "'/>\n";
    for (auto* r : pts) {
      s << "<circle cx='" << X(r->ms_median) << "' cy='" << Y(r->psnr_db) << "' r='4' fill='" << color << "'/>";
      s << "<text x='" << X(r->ms_median) + 6 << "' y='" << Y(r->psnr_db) - 6 << "' font-size='10'>" << r->quality << "</text>\n";
    }
    const double ly = T + 16 * kv.second;
    s << "<rect x='" << W - R + 10 << "' y='" << ly << "' width='10' height='10' fill='" << color << "'/>";
    s << "<text x='" << W - R + 26 << "' y='" << ly + 9 << "' font-size='10'>" << kv.first << "</text>\n";
  }
  for (std::size_t k = 0; k < refs.size(); ++k)
    s << "<text x='" << L << "' y='" << H - B + 58 + 14 * double(k) << "' font-size='11'>" << refs[k].backend << " "
      << refs[k].quality << ", " << refs[k].volume << " " << refs[k].width << "x" << refs[k].height << ": "
      << refs[k].ms_median << " ms per frame (the 0-error point)</text>\n";
  s << "</svg>\n";
  std::ofstream f(path);
  if (!f) throw Error(path + ": cannot write");
  f << s.str();
}

}  // namespace cutaway::bench
