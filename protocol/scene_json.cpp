// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Scene values as JSON (protocol/scene_json.hpp): transfer functions, cameras, qualities, cuts and
// layouts, each parsed with field-level errors and written back. The scene document (parts, the
// whole scene and make_scene) is scene_document.cpp.
#include "protocol/scene_json.hpp"

#include <cmath>
#include <nlohmann/json.hpp>
#include <set>

#include "protocol/json_checks.hpp"

namespace cutaway {

using nlohmann::json;
using namespace json_checks;

TransferFunctionSpec transfer_function_spec_from_json(const json& j, const std::string& field) {
  only_keys(j, field, {"preset", "name", "mode", "unit_distance_mm", "unit_distance", "opacity", "color", "material", "window"});
  TransferFunctionSpec tf;
  if (j.contains("preset")) {
    tf.preset = string(j["preset"], field + ".preset");
    // Named here, made once the volume's range is known (resolve): an unknown name fails now.
    rethrow_as(field + ".preset", [&] { return make_preset(*tf.preset, 0, 1).opacity.size(); });
  } else if (!j.contains("opacity") || !j.contains("color")) {
    bad(field, "needs \"preset\" or both \"opacity\" and \"color\"");
  }
  if (j.contains("name")) tf.name = string(j["name"], field + ".name");
  if (j.contains("mode")) {
    const std::string m = string(j["mode"], field + ".mode");
    if (m == "composite") tf.mode = RenderMode::Composite;
    else if (m == "mip") tf.mode = RenderMode::Mip;
    else if (m == "minip") tf.mode = RenderMode::Minip;
    else bad(field + ".mode", "must be composite, mip or minip");
  }
  if (const Named u = renamed(j, field, "unit_distance_mm", "unit_distance"))
    tf.unit_distance_mm = number(*u, field + "." + u.key, 1e-6, 1e6);
  if (j.contains("opacity")) {
    const json& o = j["opacity"];
    const std::string f = field + ".opacity";
    if (!o.is_array() || o.empty() || o.size() > 4096) bad(f, "must be an array of 1 to 4096 [value, alpha] pairs");
    std::vector<OpacityPoint>& points = tf.opacity.emplace();
    for (std::size_t i = 0; i < o.size(); ++i) {
      const std::string fi = f + "[" + std::to_string(i) + "]";
      if (!o[i].is_array() || o[i].size() != 2) bad(fi, "must be [value, alpha]");
      points.push_back({number(o[i][0], fi + "[0]", -1e12, 1e12), number(o[i][1], fi + "[1]", 0, 1)});
      if (i && points[i].value < points[i - 1].value) bad(fi, "values must ascend");
    }
  }
  if (j.contains("color")) {
    const json& c = j["color"];
    const std::string f = field + ".color";
    if (!c.is_array() || c.empty() || c.size() > 4096) bad(f, "must be an array of 1 to 4096 [value, r, g, b] entries");
    std::vector<ColorPoint>& points = tf.color.emplace();
    for (std::size_t i = 0; i < c.size(); ++i) {
      const std::string fi = f + "[" + std::to_string(i) + "]";
      if (!c[i].is_array() || c[i].size() != 4) bad(fi, "must be [value, r, g, b]");
      points.push_back({number(c[i][0], fi + "[0]", -1e12, 1e12),
                        {number(c[i][1], fi + "[1]", 0, 1), number(c[i][2], fi + "[2]", 0, 1), number(c[i][3], fi + "[3]", 0, 1)}});
      if (i && points[i].value < points[i - 1].value) bad(fi, "values must ascend");
    }
  }
  if (j.contains("material")) {
    const json& m = j["material"];
    const std::string f = field + ".material";
    only_keys(m, f, {"ambient", "diffuse", "specular", "shininess"});
    if (m.contains("ambient")) tf.ambient = number(m["ambient"], f + ".ambient", 0, 10);
    if (m.contains("diffuse")) tf.diffuse = number(m["diffuse"], f + ".diffuse", 0, 10);
    if (m.contains("specular")) tf.specular = number(m["specular"], f + ".specular", 0, 10);
    if (m.contains("shininess")) tf.shininess = number(m["shininess"], f + ".shininess", 0, 1024);
  }
  if (j.contains("window")) {
    const json& w = j["window"];
    if (w.is_null()) {
      tf.window.emplace();  // given as none
    } else {
      const std::string f = field + ".window";
      only_keys(w, f, {"width", "level"});
      if (!w.contains("width") || !w.contains("level")) bad(f, "needs width and level");
      tf.window = WindowLevel{number(w["width"], f + ".width", 1e-9, 1e12), number(w["level"], f + ".level", -1e12, 1e12)};
    }
  }
  return tf;
}

TransferFunction transfer_function_from_json(const json& j, double vmin, double vmax, const std::string& field) {
  return resolve(transfer_function_spec_from_json(j, field), vmin, vmax, field);
}

json to_json(const TransferFunctionSpec& tf) {
  json j = json::object();
  if (tf.preset) j["preset"] = *tf.preset;
  if (tf.name) j["name"] = *tf.name;
  if (tf.mode) j["mode"] = to_string(*tf.mode);
  if (tf.unit_distance_mm) j["unit_distance_mm"] = *tf.unit_distance_mm;
  if (tf.opacity) {
    j["opacity"] = json::array();
    for (const auto& p : *tf.opacity) j["opacity"].push_back({p.value, p.alpha});
  }
  if (tf.color) {
    j["color"] = json::array();
    for (const auto& p : *tf.color) j["color"].push_back({p.value, p.rgb.x, p.rgb.y, p.rgb.z});
  }
  json m = json::object();
  for (const auto& [key, v] : {std::pair<const char*, const std::optional<double>*>{"ambient", &tf.ambient},
                               {"diffuse", &tf.diffuse}, {"specular", &tf.specular}, {"shininess", &tf.shininess}})
    if (*v) m[key] = **v;
  if (!m.empty()) j["material"] = m;
  if (tf.window) j["window"] = *tf.window ? json{{"width", (*tf.window)->width}, {"level", (*tf.window)->level}} : json(nullptr);
  return j;
}

json to_json(const TransferFunction& tf) { return to_json(spec_of(tf)); }

CameraSpec camera_spec_from_json(const json& j, const std::string& field) {
  only_keys(j, field,
            {"orbit", "projection", "position", "focal_point", "view_up", "fov_y_deg", "fov_y", "parallel_scale", "near_clip"});
  CameraSpec c;
  if (j.contains("projection")) {
    const std::string p = string(j["projection"], field + ".projection");
    if (p == "perspective") c.projection = Projection::Perspective;
    else if (p == "orthographic") c.projection = Projection::Orthographic;
    else bad(field + ".projection", "must be perspective or orthographic");
  }
  if (const Named fov = renamed(j, field, "fov_y_deg", "fov_y")) c.fov_y_deg = number(*fov, field + "." + fov.key, 1e-3, 170);
  if (j.contains("orbit")) {
    if (j.contains("position") || j.contains("focal_point")) bad(field, "give either orbit or position/focal_point, not both");
    const json& o = j["orbit"];
    only_keys(o, field + ".orbit", {"azimuth", "elevation"});
    CameraSpec::Orbit& orbit = c.orbit.emplace();
    if (o.contains("azimuth")) orbit.azimuth = number(o["azimuth"], field + ".orbit.azimuth", -1e6, 1e6);
    if (o.contains("elevation")) orbit.elevation = number(o["elevation"], field + ".orbit.elevation", -90, 90);
  } else {
    if (!j.contains("position") || !j.contains("focal_point")) bad(field, "needs orbit, or position and focal_point");
    c.position = vec3(j["position"], field + ".position");
    c.focal_point = vec3(j["focal_point"], field + ".focal_point");
    if (j.contains("view_up")) c.view_up = vec3(j["view_up"], field + ".view_up");
  }
  if (j.contains("parallel_scale")) c.parallel_scale = number(j["parallel_scale"], field + ".parallel_scale", 1e-9, 1e9);
  if (j.contains("near_clip")) c.near_clip = number(j["near_clip"], field + ".near_clip", 0, 1e9);
  return c;
}

Camera camera_from_json(const json& j, const VolumeGeometry& g, double aspect, const std::string& field) {
  return resolve(camera_spec_from_json(j, field), g, aspect, field);
}

json to_json(const CameraSpec& c) {
  json j = {{"projection", c.projection == Projection::Perspective ? "perspective" : "orthographic"}, {"fov_y_deg", c.fov_y_deg}};
  if (c.orbit) {
    j["orbit"] = {{"azimuth", c.orbit->azimuth}, {"elevation", c.orbit->elevation}};
  } else {
    j["position"] = vec3_json(c.position);
    j["focal_point"] = vec3_json(c.focal_point);
    j["view_up"] = vec3_json(c.view_up);
  }
  if (c.parallel_scale) j["parallel_scale"] = *c.parallel_scale;
  if (c.near_clip) j["near_clip"] = *c.near_clip;
  return j;
}

json to_json(const Camera& c) { return to_json(spec_of(c)); }

Quality quality_from_json(const json& j, const std::string& field) {
  only_keys(j, field, {"preset", "step_voxels", "step", "resolution_scale", "shading", "jitter", "interpolation", "termination",
                       "empty_space_skipping", "lut_size", "classification", "passes", "target_fps"});
  Quality q = quality_preset("standard");
  if (j.contains("preset")) {
    const std::string name = string(j["preset"], field + ".preset");
    q = rethrow_as(field + ".preset", [&] { return quality_preset(name); });
  }
  if (const Named s = renamed(j, field, "step_voxels", "step")) q.step_voxels = number(*s, field + "." + s.key, 1e-3, 16);
  if (j.contains("resolution_scale")) q.resolution_scale = number(j["resolution_scale"], field + ".resolution_scale", 1.0 / 64, 1);
  if (j.contains("shading")) q.shading = boolean(j["shading"], field + ".shading");
  if (j.contains("jitter")) q.jitter = boolean(j["jitter"], field + ".jitter");
  if (j.contains("interpolation")) {
    const std::string s = string(j["interpolation"], field + ".interpolation");
    if (s == "hardware") q.interpolation = Interpolation::Hardware;
    else if (s == "software") q.interpolation = Interpolation::Software;
    else bad(field + ".interpolation", "must be hardware or software");
  }
  if (j.contains("termination")) q.termination_opacity = number(j["termination"], field + ".termination", 0.5, 1);
  if (j.contains("empty_space_skipping")) q.empty_space_skipping = boolean(j["empty_space_skipping"], field + ".empty_space_skipping");
  if (j.contains("lut_size")) q.lut_size = int(integer(j["lut_size"], field + ".lut_size", 2, 65536));
  if (j.contains("classification")) {
    const std::string c = string(j["classification"], field + ".classification");
    if (c != "post" && c != "pre-integrated" && c != "auto") bad(field + ".classification", "must be post, pre-integrated or auto");
    q.classification = classification_from_name(c);
  }
  if (j.contains("passes")) q.passes = int(integer(j["passes"], field + ".passes", 1, kMaxPasses));
  if (j.contains("target_fps")) q.target_fps = number(j["target_fps"], field + ".target_fps", 0, 240);
  return q;
}

json to_json(const Quality& q) {
  json j = {{"preset", q.name},
          {"step_voxels", q.step_voxels},
          {"resolution_scale", q.resolution_scale},
          {"shading", q.shading},
          {"jitter", q.jitter},
          {"interpolation", q.interpolation == Interpolation::Hardware ? "hardware" : "software"},
          {"termination", q.termination_opacity},
          {"empty_space_skipping", q.empty_space_skipping},
          {"lut_size", q.lut_size},
          {"classification", classification_name(q.classification)},
          {"passes", q.passes}};
  if (q.target_fps > 0) j["target_fps"] = q.target_fps;  // absent when off: documents stay as they were
  return j;
}

namespace {

int axis_of(const json& j, const std::string& field) {
  const std::string a = string(j, field);
  if (a == "x") return 0;
  if (a == "y") return 1;
  if (a == "z") return 2;
  bad(field, "must be x, y or z (patient axes: x toward the left, y posterior, z superior)");
}

}  // namespace

CutSpec cut_from_json(const json& j, const std::string& field) {
  only_keys(j, field, {"planes", "slabs", "labels", "box", "block"});
  CutSpec c;
  if (j.contains("box")) {
    const json& b = j["box"];
    const std::string f = field + ".box";
    only_keys(b, f, {"center", "size", "axes"});
    if (!b.contains("center") || !b.contains("size")) bad(f, "needs center and size");
    c.box_center = vec3(b["center"], f + ".center");
    c.box_half = vec3(b["size"], f + ".size", 1e-6, 1e9) * 0.5;
    if (b.contains("axes")) {
      const json& a = b["axes"];
      if (!a.is_array() || a.size() != 3) bad(f + ".axes", "must be three orthonormal vectors");
      Vec3d ax[3];
      for (int i = 0; i < 3; ++i) ax[i] = vec3(a[i], f + ".axes[" + std::to_string(i) + "]", -1, 1);
      for (int i = 0; i < 3; ++i) {
        if (std::abs(length(ax[i]) - 1) > 1e-6) bad(f + ".axes[" + std::to_string(i) + "]", "must be a unit vector");
        for (int k = i + 1; k < 3; ++k)
          if (std::abs(dot(ax[i], ax[k])) > 1e-6) bad(f + ".axes", "must be orthogonal");
      }
      c.box_axes = Mat3d::from_columns(ax[0], ax[1], ax[2]);
    }
  }
  if (j.contains("block")) {
    const json& b = j["block"];
    const std::string f = field + ".block";
    only_keys(b, f, {"start", "size"});
    if (!b.contains("start") || !b.contains("size")) bad(f, "needs start and size (voxels)");
    const Vec3d st = vec3(b["start"], f + ".start", 0, 65535), sz = vec3(b["size"], f + ".size", 1, 65535);
    for (int a = 0; a < 3; ++a) {
      if (st[a] != std::floor(st[a]) || sz[a] != std::floor(sz[a])) bad(f, "start and size are whole voxels");
      c.block_start[std::size_t(a)] = std::int64_t(st[a]);
      c.block_size[std::size_t(a)] = std::int64_t(sz[a]);
    }
  }
  if (j.contains("planes")) {
    const json& p = j["planes"];
    if (!p.is_array() || p.empty() || p.size() > 12) bad(field + ".planes", "must be an array of 1 to 12 planes");
    for (std::size_t i = 0; i < p.size(); ++i) {
      const std::string f = field + ".planes[" + std::to_string(i) + "]";
      only_keys(p[i], f, {"point", "normal"});
      if (!p[i].contains("point") || !p[i].contains("normal")) bad(f, "needs point and normal");
      const Vec3d n = vec3(p[i]["normal"], f + ".normal");
      if (!(length(n) > 1e-12)) bad(f + ".normal", "must not be zero");
      c.planes.push_back({vec3(p[i]["point"], f + ".point"), n});
    }
  }
  if (j.contains("slabs")) {
    const json& s = j["slabs"];
    only_keys(s, field + ".slabs", {"axis", "count"});
    if (!s.contains("axis") || !s.contains("count")) bad(field + ".slabs", "needs axis and count");
    c.slab_axis = axis_of(s["axis"], field + ".slabs.axis");
    c.slabs = int(integer(s["count"], field + ".slabs.count", 1, 256));
  }
  if (j.contains("labels")) {
    const json& l = j["labels"];
    if (l.is_boolean()) {
      c.by_label = l.get<bool>();
    } else {
      if (!l.is_array() || l.empty()) bad(field + ".labels", "must be true or an array of label groups");
      c.by_label = true;
      for (std::size_t i = 0; i < l.size(); ++i) c.label_groups.push_back(label_list(l[i], field + ".labels[" + std::to_string(i) + "]"));
    }
  }
  return c;
}

void layout_from_json(const json& l, const std::string& field, ExplodeSpec& ex, int& select_label) {
    only_keys(l, field, {"distance", "explode", "view", "spacing", "return", "progress", "factor", "select", "constraints"});
    if (l.contains("constraints")) {
      const json& cs = l["constraints"];
      if (!cs.is_array() || cs.size() > std::size_t(kMaxParts)) bad(field + ".constraints", "must be an array");
      for (std::size_t i = 0; i < cs.size(); ++i) {
        const std::string f = field + ".constraints[" + std::to_string(i) + "]";
        only_keys(cs[i], f, {"part", "pin", "axis", "plane"});
        if (!cs[i].contains("part")) bad(f, "needs part (an index)");
        PartConstraint c;
        c.part = int(integer(cs[i]["part"], f + ".part", 0, kMaxParts - 1));
        const int kinds = int(cs[i].contains("pin")) + int(cs[i].contains("axis")) + int(cs[i].contains("plane"));
        if (kinds != 1) bad(f, "give exactly one of pin, axis (move along it) or plane (its normal: move across it)");
        if (cs[i].contains("pin")) {
          c.kind = boolean(cs[i]["pin"], f + ".pin") ? Constraint::Pinned : Constraint::None;
        } else {
          const char* key = cs[i].contains("axis") ? "axis" : "plane";
          c.kind = cs[i].contains("axis") ? Constraint::Axis : Constraint::Plane;
          c.direction = vec3(cs[i][key], f + "." + key);
          if (!(length(c.direction) > 1e-12)) bad(f + "." + key, "must not be zero");
        }
        ex.constraints.push_back(c);
      }
    }
    LayoutCoefficients& k = ex.k;
    // distance and progress were explode and factor: "explode": 1 read as a force left every part
    // at rest for a reader who meant the explosion itself (issue 24).
    if (const Named d = renamed(l, field, "distance", "explode", "how far a part moves; the explosion's progress is progress"))
      k.distance = number(*d, field + "." + d.key, 0, 2);
    if (l.contains("view")) k.view = number(l["view"], field + ".view", 0, 10);
    if (l.contains("spacing")) k.spacing = number(l["spacing"], field + ".spacing", 0, 10);
    if (l.contains("return")) k.ret = number(l["return"], field + ".return", 0.25, 10);
    if (const Named f = renamed(l, field, "progress", "factor")) k.progress = number(*f, field + "." + f.key, 0, 1);
    if (l.contains("select") && !l["select"].is_null()) {
      const json& sel = l["select"];
      only_keys(sel, field + ".select", {"part", "label"});
      if (sel.contains("part") && sel.contains("label")) bad(field + ".select", "names a part or a label, not both");
      if (sel.contains("part")) ex.selected = int(integer(sel["part"], field + ".select.part", 0, kMaxParts - 1));
      else if (sel.contains("label")) select_label = int(integer(sel["label"], field + ".select.label", 1, 65535));
      else bad(field + ".select", "needs part or label");
    }
}

json to_json(const CutSpec& cut) {
  json c = json::object();
  if (!cut.planes.empty()) {
    c["planes"] = json::array();
    for (const auto& [p, n] : cut.planes) c["planes"].push_back({{"point", vec3_json(p)}, {"normal", vec3_json(n)}});
  }
  if (cut.slab_axis >= 0) c["slabs"] = {{"axis", std::string(1, "xyz"[cut.slab_axis])}, {"count", cut.slabs}};
  if (cut.by_label) c["labels"] = cut.label_groups.empty() ? json(true) : json(cut.label_groups);
  if (cut.box_half.x > 0 && cut.box_half.y > 0 && cut.box_half.z > 0) {
    c["box"] = {{"center", vec3_json(cut.box_center)}, {"size", vec3_json(cut.box_half * 2.0)},
                {"axes", {vec3_json(cut.box_axes.column(0)), vec3_json(cut.box_axes.column(1)), vec3_json(cut.box_axes.column(2))}}};
  }
  if (cut.block_size[0] > 0 && cut.block_size[1] > 0 && cut.block_size[2] > 0)
    c["block"] = {{"start", cut.block_start}, {"size", cut.block_size}};
  return c;
}

json layout_to_json(const ExplodeSpec& ex, int select_label) {
  const LayoutCoefficients& k = ex.k;
  json l = {{"distance", k.distance}, {"view", k.view}, {"spacing", k.spacing}, {"return", k.ret}, {"progress", k.progress}};
  if (ex.selected >= 0) l["select"] = {{"part", ex.selected}};
  else if (select_label > 0) l["select"] = {{"label", select_label}};
  if (!ex.constraints.empty()) {
    l["constraints"] = json::array();
    for (const PartConstraint& c : ex.constraints) {
      json e = {{"part", c.part}};
      if (c.kind == Constraint::Pinned || c.kind == Constraint::None) e["pin"] = c.kind == Constraint::Pinned;
      else e[c.kind == Constraint::Axis ? "axis" : "plane"] = vec3_json(c.direction);
      l["constraints"].push_back(e);
    }
  }
  return l;
}

}  // namespace cutaway
