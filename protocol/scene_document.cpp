// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The scene document (protocol/SCENE.md): parsing one, the parts' looks and explicit parts,
// make_scene (the document against a loaded volume: cut, layout, looks, camera framing) and the
// scene written back as a document. The values it is made of are scene_json.cpp.
#include <cmath>
#include <nlohmann/json.hpp>

#include "protocol/json_checks.hpp"
#include "protocol/scene_json.hpp"

namespace cutaway {

using nlohmann::json;
using namespace json_checks;

namespace {

HalfSpace half_space_from_json(const json& j, const std::string& f) {
  only_keys(j, f, {"normal", "offset", "strict"});
  if (!j.contains("normal") || !j.contains("offset")) bad(f, "needs normal and offset (the points x with normal . x <= offset)");
  HalfSpace h{vec3(j["normal"], f + ".normal"), number(j["offset"], f + ".offset", -1e9, 1e9)};
  if (!(length(h.normal) > 1e-12)) bad(f + ".normal", "must not be zero");
  if (j.contains("strict")) h.strict = boolean(j["strict"], f + ".strict");
  return h;
}

// The look of a part: visibility, opacity, transfer function, colour (null: the table's again).
void part_look_from_json(const json& j, const std::string& f, ScenePart& p, const Volume& v) {
  if (j.contains("visible")) p.visible = boolean(j["visible"], f + ".visible");
  if (j.contains("opacity")) p.opacity = number(j["opacity"], f + ".opacity", 0, 10);
  if (j.contains("color")) {
    if (j["color"].is_null()) p.color.reset();
    else p.color = vec3(j["color"], f + ".color", 0, 1);
  }
  if (j.contains("transfer_function") && !j["transfer_function"].is_null())
    p.transfer_function = transfer_function_from_json(j["transfer_function"], v.min_value(), v.max_value(), f + ".transfer_function");
}

ScenePart part_from_json(const json& j, const std::string& f, const Volume& v) {
  only_keys(j, f, {"name", "region", "labels", "offset", "rotation", "pivot", "visible", "opacity", "transfer_function", "color"});
  ScenePart p;
  if (j.contains("name")) p.name = string(j["name"], f + ".name");
  if (j.contains("region")) {
    const json& r = j["region"];
    if (!r.is_array() || r.size() > std::size_t(kMaxPartPlanes))
      bad(f + ".region", "must be an array of at most " + std::to_string(kMaxPartPlanes) + " half-spaces");
    for (std::size_t i = 0; i < r.size(); ++i) p.region.push_back(half_space_from_json(r[i], f + ".region[" + std::to_string(i) + "]"));
  }
  if (j.contains("labels")) p.labels = label_list(j["labels"], f + ".labels");
  if (j.contains("offset")) p.offset = vec3(j["offset"], f + ".offset", -1e6, 1e6);
  if (j.contains("rotation")) {
    const json& m = j["rotation"];
    if (!m.is_array() || m.size() != 3) bad(f + ".rotation", "must be 3 rows of 3 numbers");
    for (int r = 0; r < 3; ++r) {
      const Vec3d row = vec3(m[std::size_t(r)], f + ".rotation[" + std::to_string(r) + "]", -1, 1);
      for (int c = 0; c < 3; ++c) p.rotation.m[r][c] = row[c];
    }
  }
  if (j.contains("pivot")) p.pivot = vec3(j["pivot"], f + ".pivot");
  part_look_from_json(j, f, p, v);
  return p;
}

}  // namespace

void apply_part_looks(const json& looks, const std::string& field, std::vector<ScenePart>& parts, const Volume& v) {
  if (!looks.is_array()) bad(field, "must be an array");
  // Checked in full first, then applied: a bad entry changes nothing.
  std::vector<ScenePart> out = parts;
  for (std::size_t i = 0; i < looks.size(); ++i) {
    const json& o = looks[i];
    const std::string f = field + "[" + std::to_string(i) + "]";
    only_keys(o, f, {"part", "label", "visible", "opacity", "transfer_function", "color"});
    int at = -1;
    if (o.contains("part") && o.contains("label")) bad(f, "names its part by index or by label, not both");
    if (o.contains("part")) at = int(integer(o["part"], f + ".part", 0, double(out.size()) - 1));
    else if (o.contains("label")) at = part_with_label(out, int(integer(o["label"], f + ".label", 1, 65535)));
    else bad(f, "a part entry names its part (index) or label");
    if (at < 0) bad(f + ".label", "no part holds that label");
    part_look_from_json(o, f, out[std::size_t(at)], v);
  }
  parts = std::move(out);
}

SceneDocument scene_document_from_json(const json& j) {
  only_keys(j, "scene", {"volume", "size", "background", "transfer_function", "camera", "quality", "labels", "cut", "layout",
                         "parts", "context", "part_names"});  // part_names: informative (get_scene), ignored
  SceneDocument d;
  if (j.contains("volume")) d.volume = string(j["volume"], "scene.volume");
  if (j.contains("size")) {
    const json& s = j["size"];
    if (!s.is_array() || s.size() != 2) bad("scene.size", "must be [width, height]");
    d.width = int(integer(s[0], "scene.size[0]", 1, kMaxImageSide));
    d.height = int(integer(s[1], "scene.size[1]", 1, kMaxImageSide));
    d.has_size = true;
  }
  if (j.contains("background")) d.background = vec3(j["background"], "scene.background", 0, 1);
  d.transfer_function = j.contains("transfer_function") ? j["transfer_function"] : json{{"preset", "CT-Bone"}};
  d.camera = j.contains("camera") ? j["camera"] : json{{"orbit", {{"azimuth", 0}, {"elevation", 0}}}};
  d.has_quality = j.contains("quality");
  if (j.contains("quality")) d.quality = quality_from_json(j["quality"], "scene.quality");
  else d.quality = quality_preset("standard");
  if (j.contains("labels")) d.labels = string(j["labels"], "scene.labels");
  if (j.contains("cut")) d.cut = cut_from_json(j["cut"], "scene.cut");
  if (j.contains("layout")) {
    layout_from_json(j["layout"], "scene.layout", d.layout, d.select_label);
    if (!d.cut) bad("scene.layout", "needs a cut (the layout moves the parts a cut makes)");
  }
  if (j.contains("parts")) {
    if (!j["parts"].is_array() || j["parts"].size() > std::size_t(kMaxParts))
      bad("scene.parts", "must be an array of at most " + std::to_string(kMaxParts) + " parts");
    d.parts = j["parts"];
  }
  if (j.contains("context")) {
    const json& c = j["context"];
    only_keys(c, "scene.context", {"opacity", "transfer_function"});
    if (c.contains("opacity")) d.context_opacity = number(c["opacity"], "scene.context.opacity", 0, 10);
    if (c.contains("transfer_function")) d.context_transfer_function = c["transfer_function"];
  }
  return d;
}

void resolve_selection(ExplodeSpec& ex, int select_label, const std::vector<ScenePart>& parts, const std::string& field) {
  if (select_label > 0) {
    ex.selected = part_with_label(parts, select_label);
    if (ex.selected < 0) bad(field + ".select.label", "no part holds label " + std::to_string(select_label));
  }
  if (ex.selected >= int(parts.size())) bad(field + ".select.part", "there are only " + std::to_string(parts.size()) + " parts");
}

Camera frame_parts(const json& camera, const Camera& c, const Volume& v, const Volume* labels,
                   const std::vector<ScenePart>& parts, double aspect) {
  if (parts.empty() || !camera.is_object() || !camera.contains("orbit")) return c;
  const json& o = camera["orbit"];
  Camera framed = orbit_camera(parts_extent(v, labels, parts), o.value("azimuth", 0.0), o.value("elevation", 0.0), aspect,
                               c.projection, c.fov_y_deg);
  framed.near_clip = c.near_clip;
  return framed;
}

Scene make_scene(const SceneDocument& doc, VolumePtr volume, VolumePtr labels) {
  Scene s;
  s.volume = std::move(volume);
  s.labels = std::move(labels);
  if (!doc.labels.empty() && !s.labels) bad("scene.labels", "the label map '" + doc.labels + "' was not loaded");
  s.width = doc.width;
  s.height = doc.height;
  s.background = doc.background;
  s.quality = doc.quality;
  s.transfer_function = transfer_function_from_json(doc.transfer_function, s.volume->min_value(), s.volume->max_value(),
                                                    "scene.transfer_function");
  const double aspect = double(doc.width) / doc.height;
  s.camera = camera_from_json(doc.camera, s.volume->geometry(), aspect, "scene.camera");
  const Volume& v = *s.volume;
  if (doc.cut) {
    ExplodeSpec ex = doc.layout;
    rethrow_as("scene.cut", [&] {
      s.parts = cut_parts(v, s.labels.get(), *doc.cut);
      return 0;
    });
    resolve_selection(ex, doc.select_label, s.parts, "scene.layout");
    rethrow_as("scene.layout", [&] {
      layout_parts(v, s.parts, layout_bodies(v, s.labels.get(), s.parts), ex, s.camera.position);
      return 0;
    });
    if (doc.parts.is_array()) apply_part_looks(doc.parts, "scene.parts", s.parts, v);
  } else if (doc.parts.is_array()) {
    for (std::size_t i = 0; i < doc.parts.size(); ++i)
      s.parts.push_back(part_from_json(doc.parts[i], "scene.parts[" + std::to_string(i) + "]", v));
  }
  s.context_opacity = doc.context_opacity;
  if (!doc.context_transfer_function.is_null())
    s.context_transfer_function =
        transfer_function_from_json(doc.context_transfer_function, v.min_value(), v.max_value(), "scene.context.transfer_function");
  s.camera = frame_parts(doc.camera, s.camera, v, s.labels.get(), s.parts, aspect);
  rethrow_as("scene", [&] {
    validate(s);
    return 0;
  });
  return s;
}

json to_json(const Scene& s, const std::string& volume_name, const std::string& labels_name) {
  json j = {{"volume", volume_name},
            {"size", {s.width, s.height}},
            {"background", vec3_json(s.background)},
            {"transfer_function", to_json(s.transfer_function)},
            {"camera", to_json(s.camera)},
            {"quality", to_json(s.quality)}};
  if (!labels_name.empty()) j["labels"] = labels_name;
  if (!s.parts.empty()) {
    json parts = json::array();
    for (const ScenePart& p : s.parts) {
      json q = {{"name", p.name}, {"offset", vec3_json(p.offset)}, {"visible", p.visible}, {"opacity", p.opacity}};
      if (!p.region.empty()) {
        json r = json::array();
        for (const HalfSpace& h : p.region) r.push_back({{"normal", vec3_json(h.normal)}, {"offset", h.offset}, {"strict", h.strict}});
        q["region"] = r;
      }
      if (!p.labels.empty()) q["labels"] = p.labels;
      bool rotated = false;
      for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) rotated |= p.rotation.m[r][c] != (r == c ? 1.0 : 0.0);
      if (rotated) {
        q["rotation"] = json::array();
        for (int r = 0; r < 3; ++r) q["rotation"].push_back({p.rotation.m[r][0], p.rotation.m[r][1], p.rotation.m[r][2]});
        q["pivot"] = vec3_json(p.pivot);
      }
      if (p.transfer_function) q["transfer_function"] = to_json(*p.transfer_function);
      if (p.color) q["color"] = vec3_json(*p.color);
      parts.push_back(q);
    }
    j["parts"] = parts;
  }
  if (s.context_opacity > 0 || s.context_transfer_function) {
    j["context"] = {{"opacity", s.context_opacity}};
    if (s.context_transfer_function) j["context"]["transfer_function"] = to_json(*s.context_transfer_function);
  }
  return j;
}

}  // namespace cutaway
