// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The scene document (protocol/SCENE.md) as JSON: parsing one into its typed values (the parts'
// looks, explicit parts) and writing one back. The values it is made of are scene_json.cpp;
// resolving it against a volume (make_scene) is kernels/parts/scene_document.cpp.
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
PartLook part_look_from_json(const json& j, const std::string& f) {
  PartLook look;
  if (j.contains("visible")) look.visible = boolean(j["visible"], f + ".visible");
  if (j.contains("opacity")) look.opacity = number(j["opacity"], f + ".opacity", 0, 10);
  if (j.contains("color")) {
    if (j["color"].is_null()) look.color.emplace();
    else look.color = vec3(j["color"], f + ".color", 0, 1);
  }
  if (j.contains("transfer_function") && !j["transfer_function"].is_null())
    look.transfer_function = transfer_function_spec_from_json(j["transfer_function"], f + ".transfer_function");
  return look;
}

void put_look(json& j, const PartLook& look) {
  if (look.visible) j["visible"] = *look.visible;
  if (look.opacity) j["opacity"] = *look.opacity;
  if (look.color) j["color"] = *look.color ? vec3_json(**look.color) : json(nullptr);
  if (look.transfer_function) j["transfer_function"] = to_json(*look.transfer_function);
}

PartSpec part_from_json(const json& j, const std::string& f) {
  only_keys(j, f, {"name", "region", "labels", "offset", "rotation", "pivot", "visible", "opacity", "transfer_function", "color"});
  PartSpec spec;
  ScenePart& p = spec.geometry;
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
  spec.look = part_look_from_json(j, f);
  return spec;
}

json to_json(const PartSpec& spec) {
  const ScenePart& p = spec.geometry;
  json q = {{"name", p.name}, {"offset", vec3_json(p.offset)}};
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
  put_look(q, spec.look);
  return q;
}

}  // namespace

std::vector<PartLookEdit> part_looks_from_json(const json& looks, const std::string& field) {
  if (!looks.is_array() || looks.size() > std::size_t(kMaxParts))
    bad(field, "must be an array of at most " + std::to_string(kMaxParts) + " entries");
  std::vector<PartLookEdit> out;
  for (std::size_t i = 0; i < looks.size(); ++i) {
    const json& o = looks[i];
    const std::string f = field + "[" + std::to_string(i) + "]";
    only_keys(o, f, {"part", "label", "visible", "opacity", "transfer_function", "color"});
    PartLookEdit e;
    if (o.contains("part") && o.contains("label")) bad(f, "names its part by index or by label, not both");
    if (o.contains("part")) e.part = int(integer(o["part"], f + ".part", 0, kMaxParts - 1));
    else if (o.contains("label")) e.label = int(integer(o["label"], f + ".label", 1, 65535));
    else bad(f, "a part entry names its part (index) or label");
    e.look = part_look_from_json(o, f);
    out.push_back(std::move(e));
  }
  return out;
}

json to_json(const std::vector<PartLookEdit>& looks) {
  json out = json::array();
  for (const PartLookEdit& e : looks) {
    json o = e.part >= 0 ? json{{"part", e.part}} : json{{"label", e.label}};
    put_look(o, e.look);
    out.push_back(std::move(o));
  }
  return out;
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
  if (j.contains("transfer_function"))
    d.transfer_function = transfer_function_spec_from_json(j["transfer_function"], "scene.transfer_function");
  if (j.contains("camera")) d.camera = camera_spec_from_json(j["camera"], "scene.camera");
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
    const json& p = j["parts"];
    if (!p.is_array() || p.size() > std::size_t(kMaxParts))
      bad("scene.parts", "must be an array of at most " + std::to_string(kMaxParts) + " parts");
    // With a cut, the looks of the parts it makes; without, the parts themselves.
    if (d.cut) d.looks = part_looks_from_json(p, "scene.parts");
    else
      for (std::size_t i = 0; i < p.size(); ++i) d.parts.push_back(part_from_json(p[i], "scene.parts[" + std::to_string(i) + "]"));
  }
  if (j.contains("context")) {
    const json& c = j["context"];
    only_keys(c, "scene.context", {"opacity", "transfer_function"});
    if (c.contains("opacity")) d.context_opacity = number(c["opacity"], "scene.context.opacity", 0, 10);
    if (c.contains("transfer_function") && !c["transfer_function"].is_null())
      d.context_transfer_function = transfer_function_spec_from_json(c["transfer_function"], "scene.context.transfer_function");
  }
  return d;
}

json to_json(const SceneDocument& d) {
  json j = {{"volume", d.volume},
            {"background", vec3_json(d.background)},
            {"transfer_function", to_json(d.transfer_function)},
            {"camera", to_json(d.camera)}};
  if (d.has_size) j["size"] = {d.width, d.height};
  if (d.has_quality) j["quality"] = to_json(d.quality);
  if (!d.labels.empty()) j["labels"] = d.labels;
  if (d.cut) {
    j["cut"] = to_json(*d.cut);
    j["layout"] = layout_to_json(d.layout, d.select_label);
    j["parts"] = to_json(d.looks);  // the looks of the cut's parts, [] for none
  } else if (!d.parts.empty()) {
    json parts = json::array();
    for (const PartSpec& p : d.parts) parts.push_back(to_json(p));
    j["parts"] = parts;
  }
  if (d.context_opacity > 0 || d.context_transfer_function) {
    j["context"] = {{"opacity", d.context_opacity}};
    if (d.context_transfer_function) j["context"]["transfer_function"] = to_json(*d.context_transfer_function);
  }
  return j;
}

json to_json(const Scene& s, const std::string& volume_name, const std::string& labels_name) {
  return to_json(document_of(s, volume_name, labels_name));
}

}  // namespace cutaway
