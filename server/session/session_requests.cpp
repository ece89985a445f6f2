// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Session's handlers, one per request type (protocol/PROTOCOL.md's order): what each request
// does to the session's scene and what its ack says. session.cpp holds the rest: a request's way
// in (handle, reply_to, apply) and the frames (take_frame, the still, previews, failures).
#include "server/session/session.hpp"

#include <algorithm>
#include <cmath>

#include "kernels/core/error.hpp"
#include "kernels/render/frame_setup.hpp"
#include "kernels/render/pick.hpp"

namespace cutaway::server {

using nlohmann::json;

namespace {

constexpr double kPi = 3.14159265358979323846;

// Rotates v about the unit axis a by angle t (Rodrigues).
Vec3d rotate(const Vec3d& v, const Vec3d& a, double t) {
  const double c = std::cos(t), s = std::sin(t);
  return v * c + cross(a, v) * s + a * (dot(a, v) * (1 - c));
}

}  // namespace

// The handlers, one per request type (protocol/PROTOCOL.md's order).
void Session::on(const api::Hello& b, Call& call) {
  if (b.version != api::kProtocolVersion)
    throw ProtocolError("version",
                        "this server speaks version " + std::to_string(api::kProtocolVersion));
  scene_events_ = b.scene_events;
  call.result = json{{"version", api::kProtocolVersion},
                     {"capabilities", capabilities()},
                     {"max_in_flight", limits_.max_in_flight},
                     {"limits",
                      {{"max_frame_samples", limits_.max_frame_samples},
                       {"max_message_bytes", api::kMaxMessageBytes},
                       {"max_nesting", api::kMaxNesting},
                       {"max_parts", kMaxParts},
                       {"max_cut_candidates", kMaxCutCandidates},
                       {"max_export_pixels", std::floor(limits_.max_export_pixels)}}}};
  call.changes = false;
}

void Session::on(const api::ListVolumes& /*b*/, Call& call) {
  json list = json::array();
  for (const VolumeEntry& e : catalog_->list()) {
    json v = {{"name", e.name}, {"bytes", e.bytes}, {"kind", e.kind}};
    if (!e.modality.empty()) v["modality"] = e.modality;
    if (!e.description.empty()) v["description"] = e.description;
    if (e.slices > 0) v["slices"] = e.slices;
    if (!e.study_uid.empty())
      v["study"] = {{"uid", e.study_uid}, {"date", e.study_date}, {"description", e.study_description}};
    list.push_back(std::move(v));
  }
  call.result = json{{"volumes", list}};
  call.changes = false;
}

void Session::on(const api::OpenVolume& b, Call& call) {
  check_cost(volume(b.name).get(), interactive_, still_, width_, height_, dpr_, "name");
  open(b.name, b.labels);
  call.result = shown_volume_info();
}

void Session::on(const api::SetCamera& b, Call& call) {
  need_volume(call);
  scene_.camera = resolve(b.camera, scene_.volume->geometry(), aspect(), "camera");
  // With a cut, an orbit frames the parts where the layout puts them (as in a scene document).
  if (view_)
    scene_.camera = frame_parts(b.camera, scene_.camera, *scene_.volume, scene_.labels.get(),
                                view_->parts_at(1e300), aspect());
}

void Session::on(const api::Orbit& b, Call& call) {
  need_volume(call);
  Camera& c = scene_.camera;
  const Vec3d up = normalize(c.view_up);
  Vec3d off = rotate(c.position - c.focal_point, up, b.azimuth * kPi / 180);
  const Vec3d right = normalize(cross(c.focal_point - (c.focal_point + off), up));
  const Vec3d off2 = rotate(off, right, -b.elevation * kPi / 180);
  // Keep clear of the pole: no step that would flip the view over the top.
  if (length(cross(normalize(off2), up)) > 1e-3) off = off2;
  c.position = c.focal_point + off;
  c.view_up = normalize(cross(right, c.focal_point - c.position));
}

void Session::on(const api::Pan& b, Call& call) {
  need_volume(call);
  Camera& c = scene_.camera;
  const Vec3d f = c.focal_point - c.position;
  const Vec3d right = normalize(cross(f, c.view_up)), up = normalize(cross(right, f));
  const double h = c.projection == Projection::Orthographic
                       ? 2 * c.parallel_scale
                       : 2 * length(f) * std::tan(0.5 * c.fov_y_deg * kPi / 180);
  const Vec3d move = right * (-b.dx * h) + up * (-b.dy * h);  // the scene follows the pointer
  c.position = c.position + move;
  c.focal_point = c.focal_point + move;
}

void Session::on(const api::Zoom& b, Call& call) {
  need_volume(call);
  Camera& c = scene_.camera;
  if (c.projection == Projection::Orthographic)
    c.parallel_scale /= b.factor;
  else
    c.position = c.focal_point + (c.position - c.focal_point) / b.factor;
}

void Session::on(const api::SetTransferFunction& b, Call& call) {
  need_volume(call);
  scene_.transfer_function =
      resolve(b.transfer_function, scene_.volume->min_value(), scene_.volume->max_value(), "transfer_function");
}

void Session::on(const api::SetWindow& b, Call& call) {
  need_volume(call);
  scene_.transfer_function.window = WindowLevel{b.width, b.level};
}

void Session::on(const api::SetCut& b, Call& call) {
  need_volume(call);
  explicit_parts_.clear();
  if (!b.cut) {
    view_.reset();  // the whole volume: no parts
    call.result = json{{"parts", 0}};
  } else {
    // A selection is an index into the parts it was made among: a new cut's are others.
    layout_.selected = -1;
    auto v = std::make_unique<ExplodedView>(scene_.volume, scene_.labels, *b.cut, label_names(label_table_.get()));
    v->set_layout(layout_, scene_.camera.position, double(call.now_us) * 1e-6);
    view_ = std::move(v);
    call.result = json{{"parts", view_->parts().size()}};
  }
}

namespace {
// Distinct colours for parts the label table gives none: hues a golden-ratio turn apart
// (k = 1, 2, ...), saturation 0.6, value 0.95.
Vec3d palette_color(int k) {
  const double h = std::fmod(0.13 + 0.6180339887498949 * k, 1.0) * 6, s = 0.6, v = 0.95;
  const int i = int(h) % 6;
  const double f = h - std::floor(h), p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  const Vec3d c[6] = {{v, t, p}, {q, v, p}, {p, v, t}, {p, q, v}, {t, p, v}, {v, p, q}};
  return c[i];
}
}  // namespace

void Session::on(const api::SetParts& b, Call& call) {
  need_volume(call);
  if (b.colors) {
    if (!view_) throw ProtocolError("colors", "no cut (send cut first)");
    // The first of a part's labels the table colours; else a palette colour by label (by part
    // where it has no labels).
    const auto table_color = [&](const ScenePart& p, int index) -> Vec3d {
      if (label_table_)
        for (int l : p.labels)
          if (auto it = label_table_->find(l); it != label_table_->end() && it->second.color)
            return {(*it->second.color)[0], (*it->second.color)[1], (*it->second.color)[2]};
      return palette_color(p.labels.empty() ? index + 1 : p.labels.front());
    };
    std::vector<ScenePart>& parts = view_->parts();
    for (std::size_t i = 0; i < parts.size(); ++i)
      parts[i].color = *b.colors == "table" ? std::optional<Vec3d>(table_color(parts[i], int(i))) : std::nullopt;
  }
  if (b.parts) {
    if (!view_) throw ProtocolError("parts", "no cut (send cut first)");
    apply_part_looks(*b.parts, "parts", view_->parts(), *scene_.volume);
  }
  if (b.context_opacity) scene_.context_opacity = *b.context_opacity;
}

void Session::on(const api::SetLayout& b, Call& call) {
  need_volume(call);
  if (!view_) throw ProtocolError("layout", "no cut (send cut first)");
  ExplodeSpec ex = b.layout;
  resolve_selection(ex, b.select_label, view_->parts(), "layout");
  if (b.animation_s) view_->set_animation(*b.animation_s);
  view_->set_layout(ex, scene_.camera.position, double(call.now_us) * 1e-6);
  layout_ = ex;
}

void Session::on(const api::SetQuality& b, Call& /*call*/) {
  check_cost(scene_.volume.get(), b.interactive.value_or(interactive_), b.still.value_or(still_),
             width_, height_, dpr_, "");
  if (b.interactive) interactive_ = *b.interactive;
  if (b.still) still_ = *b.still;
  if (b.idle_s) limits_.idle_s = *b.idle_s;
}

void Session::on(const api::SetSize& b, Call& /*call*/) {
  check_cost(scene_.volume.get(), interactive_, still_, b.width, b.height, b.device_pixel_ratio, "");
  width_ = b.width;
  height_ = b.height;
  dpr_ = b.device_pixel_ratio;
}

void Session::on(const api::RenderStill& b, Call& call) {
  call.changes = false;
  if (b.exports) {
    need_volume(call);
    api::RenderStill e = b;
    if (!e.width) e.width = std::max(1, int(std::lround(width_ * dpr_))), e.height = std::max(1, int(std::lround(height_ * dpr_)));
    if (double(e.width) * e.height > limits_.max_export_pixels)
      throw ProtocolError(b.width ? "width" : "", "an export of " + std::to_string(e.width) + "x" + std::to_string(e.height) +
                                                      " pixels is over this server's limit of " +
                                                      std::to_string(std::int64_t(limits_.max_export_pixels)) +
                                                      " pixels (max_export_pixels): choose a smaller size");
    check_cost(scene_.volume.get(), still_, still_, e.width, e.height, 1, "");
    export_ = e;
    return;
  }
  still_rendered_ = false;
  preview_rendered_ = false;
  passes_sent_ = 0;
  still_now_ = true;  // no idle wait, whatever `idle` is
}

void Session::on(const api::GetScene& /*b*/, Call& call) {
  need_volume(call);
  call.result = json{{"scene", scene_document(call.now_us)}};
  call.changes = false;
}

void Session::on(const api::SetScene& b, Call& call) {
  // The session takes the document's size (at ratio 1) and quality (as the still quality) where
  // it gives them, and keeps its own where it does not.
  SceneDocument d = b.document;
  if (!d.has_size) {
    d.width = std::max(1, int(std::lround(width_ * dpr_)));
    d.height = std::max(1, int(std::lround(height_ * dpr_)));
  }
  if (!d.has_quality) d.quality = still_;
  // A view's size from a client, as the size request bounds it (a document may say more for
  // cutaway-render).
  if (d.has_size && (d.width > api::kMaxViewSide || d.height > api::kMaxViewSide)) {
    char text[200];
    std::snprintf(text, sizeof text,
                  "a server's view is at most %d pixels a side (as the size request's); %d is for rendering a "
                  "document locally (cutaway-render)",
                  api::kMaxViewSide, kMaxImageSide);
    throw ProtocolError("scene.size", text);
  }
  VolumePtr v = volume(d.volume);
  VolumePtr l = d.labels.empty() ? nullptr : volume(d.labels);
  check_cost(v.get(), interactive_, d.quality, d.width, d.height, 1, "scene");
  // A cut stays live (later cut, layout and parts requests work on it as after `cut`): the
  // session's view cuts and lays out, make_scene does the rest, so nothing runs twice.
  SceneDocument rest = d;
  rest.cut.reset();
  rest.looks.clear();  // looks of cut parts, applied below
  Scene s = make_scene(rest, v, l);
  std::unique_ptr<ExplodedView> view;
  ExplodeSpec ex;
  auto table = catalog_->label_table(d.labels);
  if (d.cut) {
    view = std::make_unique<ExplodedView>(v, l, *d.cut, label_names(table.get()));
    ex = d.layout;
    resolve_selection(ex, d.select_label, view->parts(), "scene.layout");
    apply_part_looks(d.looks, "scene.parts", view->parts(), *v);
    view->set_animation(0);  // restored where it was, not animated there
    view->set_layout(ex, s.camera.position, double(call.now_us) * 1e-6);
    s.camera = frame_parts(d.camera, s.camera, *v, l.get(), view->parts_at(1e300),
                           double(s.width) / s.height);
  }
  {
    Scene drawn = s;
    if (view) drawn.parts = view->parts_at(1e300);
    check_drawable(drawn, "scene.parts");
  }
  explicit_parts_ = std::move(s.parts);
  s.parts.clear();
  scene_ = std::move(s);
  volume_name_ = d.volume;
  labels_name_ = d.labels;
  label_table_ = std::move(table);
  view_ = std::move(view);
  layout_ = ex;
  width_ = scene_.width;
  height_ = scene_.height;
  dpr_ = 1;
  still_ = scene_.quality;
  call.result = shown_volume_info();
}

void Session::on(const api::AckFrame& b, Call& call) {
  if (b.frame > sent_)
    throw ProtocolError("frame", "frame " + std::to_string(b.frame) + " was never sent");
  acked_ = std::max<std::uint64_t>(acked_, b.frame);
  failed_.erase(failed_.begin(), std::upper_bound(failed_.begin(), failed_.end(), acked_));
  call.changes = false;
}

void Session::on(const api::Close& /*b*/, Call& call) {
  closed_ = true;
  call.changes = false;
}

void Session::on(const api::SearchPacs& b, Call& call) {
  call.result = search_pacs(*catalog_, b);
  call.changes = false;
}

void Session::on(const api::Pick& b, Call& call) {
  need_volume(call);
  call.changes = false;
  Scene cur = current_scene(call.now_us);
  // Without parts the whole volume is what is drawn: it is picked as one part (an empty region
  // is the whole volume), answered as part -1 with the opacity and point where the ray met it.
  const bool whole = cur.parts.empty();
  if (whole) cur.parts.emplace_back();
  const Pick p = pick_part(cur, b.x, b.y);
  call.result = json{{"part", whole ? -1 : p.part}, {"opacity", p.opacity}};
  if (p.part < 0) return;
  call.result["point"] = {p.point.x, p.point.y, p.point.z};
  if (whole) return;
  const ScenePart& part = cur.parts[std::size_t(p.part)];
  call.result["name"] = part.name;
  call.result["labels"] = part.labels;
}

}  // namespace cutaway::server
