// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// A scene document's values resolved against a loaded volume, and make_scene
// (kernels/parts/scene_document.hpp). Reading them from JSON is the protocol's
// (protocol/scene_json.cpp, protocol/scene_document.cpp).
#include "kernels/parts/scene_document.hpp"

#include <utility>

#include "kernels/parts/layout.hpp"

namespace cutaway {

TransferFunction resolve(const TransferFunctionSpec& s, double vmin, double vmax, const std::string& field) {
  TransferFunction tf;
  if (s.preset) tf = rethrow_as(field + ".preset", [&] { return make_preset(*s.preset, vmin, vmax); });
  if (s.name) tf.name = *s.name;
  if (s.mode) tf.mode = *s.mode;
  if (s.unit_distance_mm) tf.unit_distance_mm = *s.unit_distance_mm;
  if (s.opacity) tf.opacity = *s.opacity;
  if (s.color) tf.color = *s.color;
  if (s.ambient) tf.material.ambient = *s.ambient;
  if (s.diffuse) tf.material.diffuse = *s.diffuse;
  if (s.specular) tf.material.specular = *s.specular;
  if (s.shininess) tf.material.shininess = *s.shininess;
  if (s.window) tf.window = *s.window;
  rethrow_as(field, [&] {
    validate(tf);
    return 0;
  });
  return tf;
}

TransferFunctionSpec spec_of(const TransferFunction& tf) {
  TransferFunctionSpec s;
  s.name = tf.name;
  s.mode = tf.mode;
  s.unit_distance_mm = tf.unit_distance_mm;
  s.opacity = tf.opacity;
  s.color = tf.color;
  s.ambient = tf.material.ambient;
  s.diffuse = tf.material.diffuse;
  s.specular = tf.material.specular;
  s.shininess = tf.material.shininess;
  s.window = tf.window;
  return s;
}

Camera resolve(const CameraSpec& s, const VolumeGeometry& g, double aspect, const std::string& field) {
  Camera c;
  if (s.orbit) {
    c = orbit_camera(g, s.orbit->azimuth, s.orbit->elevation, aspect, s.projection, s.fov_y_deg);
  } else {
    c.projection = s.projection;
    c.fov_y_deg = s.fov_y_deg;
    c.position = s.position;
    c.focal_point = s.focal_point;
    c.view_up = s.view_up;
  }
  if (s.parallel_scale) c.parallel_scale = *s.parallel_scale;
  if (s.near_clip) c.near_clip = *s.near_clip;
  rethrow_as(field, [&] {
    validate(c);
    return 0;
  });
  return c;
}

CameraSpec spec_of(const Camera& c) {
  CameraSpec s;
  s.projection = c.projection;
  s.fov_y_deg = c.fov_y_deg;
  s.position = c.position;
  s.focal_point = c.focal_point;
  s.view_up = c.view_up;
  s.parallel_scale = c.parallel_scale;
  s.near_clip = c.near_clip;
  return s;
}

Camera frame_parts(const CameraSpec& spec, const Camera& c, const Volume& v, const Volume* labels,
                   const std::vector<ScenePart>& parts, double aspect) {
  if (parts.empty() || !spec.orbit) return c;
  Camera framed = orbit_camera(parts_extent(v, labels, parts), spec.orbit->azimuth, spec.orbit->elevation, aspect,
                               c.projection, c.fov_y_deg);
  framed.near_clip = c.near_clip;
  return framed;
}

void apply(const PartLook& look, ScenePart& p, const Volume& v, const std::string& field) {
  if (look.visible) p.visible = *look.visible;
  if (look.opacity) p.opacity = *look.opacity;
  if (look.color) p.color = *look.color;
  if (look.transfer_function)
    p.transfer_function = resolve(*look.transfer_function, v.min_value(), v.max_value(), field + ".transfer_function");
}

void apply_part_looks(const std::vector<PartLookEdit>& looks, const std::string& field, std::vector<ScenePart>& parts,
                      const Volume& v) {
  // Checked in full first, then applied: a bad entry changes nothing.
  std::vector<ScenePart> out = parts;
  for (std::size_t i = 0; i < looks.size(); ++i) {
    const PartLookEdit& e = looks[i];
    const std::string f = field + "[" + std::to_string(i) + "]";
    int at = -1;
    if (e.part >= 0) {
      if (std::size_t(e.part) >= out.size())
        throw FieldError(f + ".part", "must be an integer in [0, " + std::to_string(std::int64_t(out.size()) - 1) + "]");
      at = e.part;
    } else if (e.label >= 1) {
      at = part_with_label(out, e.label);
      if (at < 0) throw FieldError(f + ".label", "no part holds that label");
    } else {
      throw FieldError(f, "a part entry names its part (index) or label");
    }
    apply(e.look, out[std::size_t(at)], v, f);
  }
  parts = std::move(out);
}

void resolve_selection(ExplodeSpec& ex, int select_label, const std::vector<ScenePart>& parts, const std::string& field) {
  if (select_label > 0) {
    ex.selected = part_with_label(parts, select_label);
    if (ex.selected < 0) throw FieldError(field + ".select.label", "no part holds label " + std::to_string(select_label));
  }
  if (ex.selected >= int(parts.size()))
    throw FieldError(field + ".select.part", "there are only " + std::to_string(parts.size()) + " parts");
}

Scene make_scene(const SceneDocument& doc, VolumePtr volume, VolumePtr labels) {
  Scene s;
  s.volume = std::move(volume);
  s.labels = std::move(labels);
  if (!doc.labels.empty() && !s.labels) throw FieldError("scene.labels", "the label map '" + doc.labels + "' was not loaded");
  s.width = doc.width;
  s.height = doc.height;
  s.background = doc.background;
  s.quality = doc.quality;
  const Volume& v = *s.volume;
  s.transfer_function = resolve(doc.transfer_function, v.min_value(), v.max_value(), "scene.transfer_function");
  const double aspect = double(doc.width) / doc.height;
  s.camera = resolve(doc.camera, v.geometry(), aspect, "scene.camera");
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
    apply_part_looks(doc.looks, "scene.parts", s.parts, v);
  } else {
    for (std::size_t i = 0; i < doc.parts.size(); ++i) {
      ScenePart p = doc.parts[i].geometry;
      apply(doc.parts[i].look, p, v, "scene.parts[" + std::to_string(i) + "]");
      s.parts.push_back(std::move(p));
    }
  }
  s.context_opacity = doc.context_opacity;
  if (doc.context_transfer_function)
    s.context_transfer_function =
        resolve(*doc.context_transfer_function, v.min_value(), v.max_value(), "scene.context.transfer_function");
  s.camera = frame_parts(doc.camera, s.camera, v, s.labels.get(), s.parts, aspect);
  rethrow_as("scene", [&] {
    validate(s);
    return 0;
  });
  return s;
}

PartLook look_of(const ScenePart& p) {
  PartLook look;
  look.visible = p.visible;
  look.opacity = p.opacity;
  if (p.color) look.color = p.color;
  if (p.transfer_function) look.transfer_function = spec_of(*p.transfer_function);
  return look;
}

SceneDocument document_of(const Scene& s, const std::string& volume_name, const std::string& labels_name) {
  SceneDocument d;
  d.volume = volume_name;
  d.labels = labels_name;
  d.width = s.width;
  d.height = s.height;
  d.has_size = true;
  d.background = s.background;
  d.transfer_function = spec_of(s.transfer_function);
  d.camera = spec_of(s.camera);
  d.quality = s.quality;
  d.has_quality = true;
  for (const ScenePart& p : s.parts) {
    PartSpec spec{p, look_of(p)};
    spec.geometry.transfer_function.reset();
    d.parts.push_back(std::move(spec));
  }
  d.context_opacity = s.context_opacity;
  if (s.context_transfer_function) d.context_transfer_function = spec_of(*s.context_transfer_function);
  return d;
}

}  // namespace cutaway
