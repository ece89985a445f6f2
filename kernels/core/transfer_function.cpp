// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/core/transfer_function.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>

#include "kernels/core/error.hpp"

namespace cutaway {

const char* to_string(RenderMode m) {
  switch (m) {
    case RenderMode::Composite: return "composite";
    case RenderMode::Mip: return "mip";
    case RenderMode::Minip: return "minip";
  }
  return "?";
}

namespace {

// Maps a data value back into the control points' frame when a window is set.
double unwindow(const TransferFunction& tf, double v) {
  if (!tf.window) return v;
  const double lo = tf.span_lo(), hi = tf.span_hi();
  const double span = hi > lo ? hi - lo : 1.0;
  return lo + (v - (tf.window->level - 0.5 * tf.window->width)) * span / tf.window->width;
}

template <class P, class Get>
auto piecewise(const std::vector<P>& pts, double v, Get get) {
  if (v <= pts.front().value) return get(pts.front());
  if (v >= pts.back().value) return get(pts.back());
  auto it = std::upper_bound(pts.begin(), pts.end(), v,
                             [](double x, const P& p) { return x < p.value; });
  const P& b = *it;
  const P& a = *(it - 1);
  const double w = b.value > a.value ? (v - a.value) / (b.value - a.value) : 1.0;
  return get(a) * (1.0 - w) + get(b) * w;
}

struct Fnv {
  std::uint64_t h = 1469598103934665603ull;
  void bytes(const void* p, std::size_t n) {
    const auto* c = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ c[i]) * 1099511628211ull;
  }
  void d(double x) { bytes(&x, sizeof x); }
};

}  // namespace

double TransferFunction::span_lo() const {
  return std::min(opacity.empty() ? 0.0 : opacity.front().value,
                  color.empty() ? 0.0 : color.front().value);
}
double TransferFunction::span_hi() const {
  return std::max(opacity.empty() ? 0.0 : opacity.back().value,
                  color.empty() ? 0.0 : color.back().value);
}

double TransferFunction::alpha_at(double v) const {
  return piecewise(opacity, unwindow(*this, v), [](const OpacityPoint& p) { return p.alpha; });
}

Vec3d TransferFunction::color_at(double v) const {
  return piecewise(color, unwindow(*this, v), [](const ColorPoint& p) { return p.rgb; });
}

std::uint64_t TransferFunction::digest() const {
  Fnv f;
  for (const auto& p : opacity) f.d(p.value), f.d(p.alpha);
  f.d(-1);
  for (const auto& p : color) f.d(p.value), f.d(p.rgb.x), f.d(p.rgb.y), f.d(p.rgb.z);
  f.d(unit_distance_mm);
  f.d(double(int(mode)));
  f.d(material.ambient), f.d(material.diffuse), f.d(material.specular), f.d(material.shininess);
  f.d(window ? window->width : -1.0);
  f.d(window ? window->level : 0.0);
  return f.h;
}

double extinction_from_alpha(double alpha, double unit_distance_mm) {
  if (alpha <= 0) return 0;
  if (alpha >= 1) return kMaxExtinction;
  return std::min(kMaxExtinction, -std::log1p(-alpha) / unit_distance_mm);
}

void validate(const TransferFunction& tf) {
  auto bad = [](const std::string& what) { throw InvalidArgument("transfer_function." + what); };
  auto finite = [](double x) { return std::isfinite(x); };
  if (tf.opacity.empty()) bad("opacity: needs at least one point");
  if (tf.color.empty()) bad("color: needs at least one point");
  if (tf.opacity.size() > 4096 || tf.color.size() > 4096) bad("points: at most 4096 per curve");
  for (std::size_t i = 0; i < tf.opacity.size(); ++i) {
    const auto& p = tf.opacity[i];
    if (!finite(p.value) || std::fabs(p.value) > 1e12) bad("opacity[" + std::to_string(i) + "].value: must be finite, |v| <= 1e12");
    if (!(p.alpha >= 0 && p.alpha <= 1)) bad("opacity[" + std::to_string(i) + "].alpha: must be in [0, 1]");
    if (i && p.value < tf.opacity[i - 1].value) bad("opacity: values must ascend");
  }
  for (std::size_t i = 0; i < tf.color.size(); ++i) {
    const auto& p = tf.color[i];
    if (!finite(p.value) || std::fabs(p.value) > 1e12) bad("color[" + std::to_string(i) + "].value: must be finite, |v| <= 1e12");
    for (int c = 0; c < 3; ++c)
      if (!(p.rgb[c] >= 0 && p.rgb[c] <= 1)) bad("color[" + std::to_string(i) + "].rgb: each in [0, 1]");
    if (i && p.value < tf.color[i - 1].value) bad("color: values must ascend");
  }
  if (!(tf.unit_distance_mm >= 1e-6 && tf.unit_distance_mm <= 1e6)) bad("unit_distance: must be in [1e-6, 1e6] mm");
  const Material& m = tf.material;
  for (double k : {m.ambient, m.diffuse, m.specular})
    if (!(k >= 0 && k <= 10)) bad("material: ambient, diffuse and specular must be in [0, 10]");
  if (!(m.shininess >= 0 && m.shininess <= 1024)) bad("material.shininess: must be in [0, 1024]");
  if (tf.window) {
    if (!(tf.window->width > 0 && finite(tf.window->width) && tf.window->width <= 1e12)) bad("window.width: must be > 0 and finite");
    if (!finite(tf.window->level) || std::fabs(tf.window->level) > 1e12) bad("window.level: must be finite");
  }
}

namespace {

struct RawPreset {
  const char* name;
  std::vector<double> opacity;  // value, alpha pairs
  std::vector<double> color;    // value, r, g, b
  Material material;
};

// Control points and material of 3D Slicer's presets.xml (Modules/Loadable/VolumeRendering).
const std::vector<RawPreset>& raw_presets() {
  static const std::vector<RawPreset> p = {
      {"CT-AAA",
       {-3024, 0, 143.556, 0, 166.222, 0.686275, 214.389, 0.696078, 419.736, 0.833333, 3071, 0.803922},
       {-3024, 0, 0, 0, 143.556, 0.615686, 0.356863, 0.184314, 166.222, 0.882353, 0.603922, 0.290196,
        214.389, 1, 1, 1, 419.736, 1, 0.937033, 0.954531, 3071, 0.827451, 0.658824, 1},
       {0.1, 0.9, 0.2, 10}},
      {"CT-Bone",
       {-3024, 0, -16.4458, 0, 641.385, 0.715686, 3071, 0.705882},
       {-3024, 0, 0, 0, -16.4458, 0.729412, 0.254902, 0.301961, 641.385, 0.905882, 0.815686,
        0.552941, 3071, 1, 1, 1},
       {0.1, 0.9, 0.2, 10}},
      {"CT-Cardiac",
       {-3024, 0, -77.6875, 0, 94.9518, 0.285714, 179.052, 0.553571, 260.439, 0.848214, 3071, 0.875},
       {-3024, 0, 0, 0, -77.6875, 0.54902, 0.25098, 0.14902, 94.9518, 0.882353, 0.603922, 0.290196,
        179.052, 1, 0.937033, 0.954531, 260.439, 0.615686, 0, 0, 3071, 0.827451, 0.658824, 1},
       {0.1, 0.9, 0.2, 10}},
      {"CT-Lung",
       {-1000, 0, -600, 0, -599, 0.15, -400, 0.15, -399, 0, 2952, 0},
       {-1000, 0.3, 0.3, 1, -600, 0, 0, 1, -530, 0.134704, 0.781726, 0.0724558, -460, 0.929244, 1,
        0.109473, -400, 0.888889, 0.254949, 0.0240258, 2952, 1, 0.3, 0.3},
       {0.2, 1, 0, 1}},
      {"CT-Muscle",
       {-3024, 0, -155.407, 0, 217.641, 0.676471, 419.736, 0.833333, 3071, 0.803922},
       {-3024, 0, 0, 0, -155.407, 0.54902, 0.25098, 0.14902, 217.641, 0.882353, 0.603922, 0.290196,
        419.736, 1, 0.937033, 0.954531, 3071, 0.827451, 0.658824, 1},
       {0.1, 0.9, 0.2, 10}},
      {"CT-Soft-Tissue",
       {-2048, 0, -167.01, 0, -160, 1, 240, 1, 3661, 1},
       {-2048, 0, 0, 0, -167.01, 0, 0, 0, -160, 0.0556356, 0.0556356, 0.0556356, 240, 1, 1, 1, 3661,
        1, 1, 1},
       {0.2, 1, 0, 1}},
      {"MR-Angio",
       {-2048, 0, 151.354, 0, 158.279, 0.4375, 190.112, 0.580357, 200.873, 0.732143, 3661, 0.741071},
       {-2048, 0, 0, 0, 151.354, 0, 0, 0, 158.279, 0.74902, 0.376471, 0, 190.112, 1, 0.866667,
        0.733333, 200.873, 0.937255, 0.937255, 0.937255, 3661, 1, 1, 1},
       {0.2, 1, 0, 1}},
      {"MR-Default",
       {0, 0, 20, 0, 40, 0.15, 120, 0.3, 220, 0.375, 1024, 0.5},
       {0, 0, 0, 0, 20, 0.168627, 0, 0, 40, 0.403922, 0.145098, 0.0784314, 120, 0.780392, 0.607843,
        0.380392, 220, 0.847059, 0.835294, 0.788235, 1024, 1, 1, 1},
       {0.2, 1, 0, 1}},
      {"MR-T2-Brain",
       {0, 0, 36.05, 0, 218.302, 0.171429, 412.406, 1, 641, 1},
       {0, 0, 0, 0, 98.7223, 0.956863, 0.839216, 0.192157, 412.406, 0, 0.592157, 0.807843, 641, 1, 1,
        1},
       {0.3, 0.6, 0.5, 40}},
  };
  return p;
}

}  // namespace

const std::vector<std::string>& preset_names() {
  static const std::vector<std::string> names = [] {
    std::vector<std::string> n;
    for (const auto& p : raw_presets()) n.push_back(p.name);
    n.push_back("MIP");
    n.push_back("MinIP");
    return n;
  }();
  return names;
}

TransferFunction make_preset(const std::string& name, double vmin, double vmax) {
  TransferFunction tf;
  tf.name = name;
  if (name == "MIP" || name == "MinIP") {
    if (!(vmax > vmin)) vmax = vmin + 1;
    tf.mode = name == "MIP" ? RenderMode::Mip : RenderMode::Minip;
    tf.opacity = {{vmin, 1.0}, {vmax, 1.0}};
    tf.color = {{vmin, {0, 0, 0}}, {vmax, {1, 1, 1}}};
    return tf;
  }
  for (const auto& p : raw_presets()) {
    if (name != p.name) continue;
    for (std::size_t i = 0; i + 1 < p.opacity.size(); i += 2) tf.opacity.push_back({p.opacity[i], p.opacity[i + 1]});
    for (std::size_t i = 0; i + 3 < p.color.size(); i += 4)
      tf.color.push_back({p.color[i], {p.color[i + 1], p.color[i + 2], p.color[i + 3]}});
    tf.material = p.material;
    return tf;
  }
  std::string known;
  for (const auto& n : preset_names()) known += (known.empty() ? "" : ", ") + n;
  throw InvalidArgument("unknown preset '" + name + "' (known: " + known + ")");
}

}  // namespace cutaway
