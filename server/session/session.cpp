// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/session/session.hpp"

#include "kernels/io/dicom.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "kernels/core/derived_cache.hpp"
#include "kernels/core/error.hpp"
#include "kernels/render/frame_setup.hpp"
#include "kernels/render/pick.hpp"
#include "kernels/render/progressive.hpp"
#include "protocol/json_checks.hpp"

namespace cutaway::server {

using nlohmann::json;
using H = api::FrameHeader;  // its flag bits

namespace {

constexpr double kPi = 3.14159265358979323846;

// Rotates v about the unit axis a by angle t (Rodrigues).
Vec3d rotate(const Vec3d& v, const Vec3d& a, double t) {
  const double c = std::cos(t), s = std::sin(t);
  return v * c + cross(a, v) * s + a * (dot(a, v) * (1 - c));
}

// Counts of voxel values in `bins` equal bins over the volume's range (for transfer-function
// editors), from at most about four million voxels evenly strided.
json histogram(const Volume& v, int bins) {
  std::vector<std::uint64_t> h(std::size_t(bins), 0);
  const auto& d = v.dims();
  const std::int64_t n = d[0] * d[1] * d[2];
  const std::int64_t stride = std::max<std::int64_t>(1, n / (std::int64_t(1) << 22));
  const double lo = v.min_value(), span = std::max(1e-300, v.max_value() - v.min_value());
  for (std::int64_t i = 0; i < n; i += stride) {
    const std::int64_t x = i % d[0], y = (i / d[0]) % d[1], z = i / (d[0] * d[1]);
    const int b = std::clamp(int((v.value(x, y, z) - lo) / span * bins), 0, bins - 1);
    ++h[std::size_t(b)];
  }
  return {{"bins", h}, {"lo", v.min_value()}, {"hi", v.max_value()}, {"stride", stride}};
}

// Once per volume while any session shows it (every open and restore of it shares it).
std::shared_ptr<const json> histogram_of(const Volume& v) {
  static DerivedCache<const json> cache;
  return cache.get(v.id(), [&] { return std::make_shared<const json>(histogram(v, 128)); });
}

// The screen's right, up and into-the-screen directions in patient space (LPS unit vectors).
json view_axes(const Camera& c) {
  const Vec3d forward = normalize(c.focal_point - c.position);
  const Vec3d right = normalize(cross(forward, c.view_up));
  const Vec3d up = cross(right, forward);
  auto v = [](const Vec3d& d) { return json{d.x, d.y, d.z}; };
  return {{"right", v(right)}, {"up", v(up)}, {"forward", v(forward)}};
}

// The labels a label map holds, ascending, with their names and colours from its table where it
// has one (a part list before any cut; a table lists labels the map may not hold: only those it
// holds are listed). At most kMaxListedLabels; `labels_total` counts them where there are more.
constexpr std::size_t kMaxListedLabels = 4096;

void add_labels(json& info, const Volume* labels, const io::LabelTable* table) {
  if (!labels) return;
  const auto partition = label_partition(*labels);
  json list = json::array();
  for (const LabelInfo& l : partition->labels) {
    if (list.size() == kMaxListedLabels) break;
    json e = {{"label", l.label}, {"voxels", l.voxels}};
    if (table) {
      const auto it = table->find(l.label);
      if (it != table->end()) {
        e["name"] = it->second.name;
        if (it->second.color) e["color"] = *it->second.color;
      }
    }
    list.push_back(std::move(e));
  }
  if (partition->labels.size() > list.size()) info["labels_total"] = partition->labels.size();
  info["labels"] = std::move(list);
}

// What a client needs to know of the volume it shows (open_volume's and set_scene's ack).
json volume_info(const Volume& v, const json& hist) {
  const auto& d = v.dims();
  const auto c = v.geometry().corners();
  Vec3d lo = c[0], hi = c[0];
  for (const Vec3d& p : c)
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
  return {{"dims", {d[0], d[1], d[2]}},
          {"range", {v.min_value(), v.max_value()}},
          {"units", v.units()},
          {"extent", {hi.x - lo.x, hi.y - lo.y, hi.z - lo.z}},
          {"center", {0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y), 0.5 * (lo.z + hi.z)}},
          {"histogram", hist}};
}

}  // namespace

json search_pacs(const Catalog& catalog, const api::SearchPacs& q) {
  PacsSource* pacs = catalog.pacs();
  if (!pacs)
    throw PacsError("this server has no PACS (start it with --pacs-url URL)");
  json list = json::array();
  if (q.level == "series") {
    for (const PacsSeries& s : pacs->series(q.study))
      list.push_back({{"uid", s.uid},
                      {"modality", s.modality},
                      {"description", s.description},
                      {"instances", s.instances},
                      {"name", "pacs:" + q.study + "/" + s.uid}});
    return {{"series", list}};
  }
  for (const PacsStudy& s : pacs->studies({q.patient_id, q.date, q.modality}))
    list.push_back({{"uid", s.uid},
                    {"date", s.date},
                    {"description", s.description},
                    {"modalities", s.modalities},
                    {"series", s.series}});
  return {{"studies", list}};
}

double frame_samples(const Volume& v, const Quality& q, int width, int height, double dpr) {
  const VolumeGeometry& g = v.geometry();
  double diag2 = 0, smallest = 1e300;
  for (int a = 0; a < 3; ++a) {
    diag2 += std::pow(double(g.dims[a]) * g.spacing[a], 2);
    smallest = std::min(smallest, g.spacing[a]);
  }
  const double along = std::sqrt(diag2) / smallest / q.step_voxels;
  const double w = std::max(1.0, std::round(width * dpr * q.resolution_scale));
  const double h = std::max(1.0, std::round(height * dpr * q.resolution_scale));
  return w * h * along * (q.double_precision ? 8 : 1);
}

void Session::check_cost(const Volume* v, const Quality& interactive, const Quality& still,
                         int width, int height, double dpr, const std::string& field) const {
  if (!v) return;
  for (const Quality* q : {&interactive, &still}) {
    const double n = frame_samples(*v, *q, width, height, dpr);
    if (n <= limits_.max_frame_samples) continue;
    char text[400];
    std::snprintf(text, sizeof text,
                  "a %s frame would cost %.3g samples (%dx%d at device pixel ratio %g, resolution "
                  "scale %g, step %g "
                  "voxels%s), over this server's limit of %.3g per frame: choose a smaller size, a "
                  "larger step or a "
                  "lower resolution scale",
                  q == &interactive ? "interactive" : "still", n, width, height, dpr,
                  q->resolution_scale, q->step_voxels,
                  q->double_precision ? ", double precision counted 8x" : "",
                  limits_.max_frame_samples);
    throw ProtocolError(field, text);
  }
}

json Session::capabilities() const {
  json c = {"jpeg",         "parts", "labels",    "layout", "still",
            "flow_control", "pick",  "histogram", "scene_events", "dicom"};
  if (!dicom_supported()) c.erase(c.size() - 1);
  if (catalog_->pacs()) c.push_back("pacs");
  return c;
}

Session::Session(std::shared_ptr<Catalog> catalog, SessionLimits limits)
    : catalog_(std::move(catalog)), limits_(limits) {}

json Session::handle_text(std::string_view text, std::uint64_t now_us) {
  try {
    return handle(api::parse_request(text), now_us);
  } catch (const api::RequestError& e) {
    return api::error_reply(e.id(), e.field(), e.message());
  }
}

namespace {

// The reply to request r: an ack of what `result` returns, or the error reply its exception
// maps to (the field for protocol errors; "volume", "pacs" or "internal" codes). Error texts name
// files relative to the catalog's data directory: a client learns nothing of the server's folders.
// The field, rooted at the request, that an error of the request as a whole names: its one
// subject where it has one (`name`, `factor`, `parts`), else "" (the request itself).
std::string subject_field(const api::Request& r) {
  static const std::map<std::string, std::string> subject = {
      {"open_volume", "name"}, {"camera", "camera"}, {"zoom", "factor"},
      {"transfer_function", "transfer_function"}, {"cut", "cut"}, {"parts", "parts"},
      {"layout", "layout"}, {"set_scene", "scene"}};
  const auto it = subject.find(r.type);
  return it == subject.end() ? std::string() : it->second;
}

// The field a volume's read errors name (most are the volume's; a label map's name its file).
std::string volume_field(const api::Request& r) {
  return r.type == "set_scene" ? "scene.volume" : subject_field(r);
}

// The kernels name the field their error is of first ("cut.labels: no label map given"). Where
// the request's subject holds that field (a cut's `cut`, set_scene's `scene`), the reply names it
// rooted at the request and the message loses the prefix; otherwise both stay as they are.
// A kernel error's leading field and the rest: {"cut.labels", "no label map given"}; {"", what}
// where the text names none first.
std::pair<std::string, std::string> leading_field(const std::string& what) {
  const std::size_t colon = what.find(": ");
  const std::string path = colon == std::string::npos ? std::string() : what.substr(0, colon);
  if (path.empty() || path.find_first_not_of("abcdefghijklmnopqrstuvwxyz_.[]0123456789") != std::string::npos)
    return {"", what};
  return {path, what.substr(colon + 2)};
}

std::pair<std::string, std::string> field_of(const std::string& field, const std::string& what) {
  const auto [path, rest] = leading_field(what);
  const std::string head = path.substr(0, path.find_first_of(".["));
  if (path.empty()) return {field, what};
  if (field == head) return {path, rest};
  if (field == "scene" || field == "scene.volume") return {head == "scene" ? path : "scene." + path, rest};
  return {field, what};
}

template <class F>
json reply_to(const Catalog& catalog, const api::Request& r, F&& result) {
  const auto text = [&](const char* what) { return catalog.for_client(what); };
  try {
    // Old field names the request used: those its parse met, and those of the documents it
    // carried that are read while it applies (a scene's camera and transfer function).
    json_checks::DeprecationNotes applying;
    json reply = api::ack(r.id, result());
    std::vector<std::string> old_names = r.deprecated;
    old_names.insert(old_names.end(), applying.notes.begin(), applying.notes.end());
    if (!old_names.empty()) reply["deprecated"] = old_names;
    return reply;
  } catch (const ProtocolError& e) {
    return api::error_reply(r.id, e.field(), catalog.for_client(e.message()));
  } catch (const InvalidArgument& e) {
    const auto [field, what] = field_of(volume_field(r), text(e.what()));
    return api::error_reply(r.id, field, what);
  } catch (const VolumeError& e) {
    return api::error_reply(r.id, volume_field(r), text(e.what()), "volume");
  } catch (const PacsError& e) {
    return api::error_reply(r.id, subject_field(r), text(e.what()), "pacs");
  } catch (const std::exception& e) {
    return api::error_reply(r.id, subject_field(r), text(e.what()), "internal");
  }
}

}  // namespace

json Session::handle(const api::Request& r, std::uint64_t now_us) {
  return reply_to(*catalog_, r, [&] {
    const std::uint64_t before = version_;
    json result = apply(r, now_us);
    // Frames report the last request that changed what they show (not acks or queries).
    if (version_ != before) {
      last_command_ = r.id;
      last_received_us_ = now_us;
    }
    return result;
  });
}

std::optional<json> Session::scene_event(std::uint64_t now_us, bool settled) {
  if (!scene_events_ || !scene_.volume || version_ == evented_version_) return std::nullopt;
  if (!settled && evented_us_ != 0 && now_us - evented_us_ < kSceneEventGapUs) return std::nullopt;
  evented_version_ = version_;
  evented_us_ = now_us;
  return api::event("scene", {{"revision", version_}, {"scene", scene_document(now_us)}});
}

json Session::handle_loaded(const api::Request& r, std::uint64_t now_us,
                            const std::map<std::string, VolumePtr>& loaded,
                            std::exception_ptr load_error) {
  if (load_error)
    return reply_to(*catalog_, r, [&]() -> json { std::rethrow_exception(load_error); });
  struct Reset {
    const std::map<std::string, VolumePtr>*& p;
    ~Reset() { p = nullptr; }
  } reset{preloaded_};
  preloaded_ = &loaded;
  return handle(r, now_us);
}

VolumePtr Session::volume(const std::string& name) {
  if (preloaded_)
    if (auto it = preloaded_->find(name); it != preloaded_->end()) return it->second;
  return catalog_->open(name);
}

json answer_pacs_search(const Catalog& catalog, const api::Request& r) {
  return reply_to(catalog, r,
                  [&] { return search_pacs(catalog, std::get<api::SearchPacs>(r.body)); });
}

void Session::open(const std::string& name, const std::string& labels) {
  VolumePtr v = volume(name);
  VolumePtr l = labels.empty() ? nullptr : volume(labels);
  if (l) check_aligned(v->geometry(), l->geometry(), 1e-3);
  Scene s;
  s.volume = v;
  s.labels = l;
  s.transfer_function =
      make_preset(v->units() == "HU" ? "CT-AAA" : "MR-Default", v->min_value(), v->max_value());
  s.camera = orbit_camera(v->geometry(), 0, 0, aspect());
  scene_ = std::move(s);
  volume_name_ = name;
  labels_name_ = labels;
  view_.reset();
  explicit_parts_.clear();
  layout_.selected = -1;  // the old volume's part: a later cut must not fail on it
  label_table_ = catalog_->label_table(labels);
}

void Session::check_drawable(const Scene& s, const std::string& field) {
  try {
    (void)scene_tables(s);
  } catch (const InvalidArgument& e) {
    // "scene.parts: at most 8 ...": the field is the request's, the text the rest.
    throw ProtocolError(field, leading_field(e.what()).second);
  }
}

// One request's handling: what its handler fills in.
json Session::apply(const api::Request& r, std::uint64_t now_us) {
  Call c{r, now_us};
  // Requests that change looks in place are checked on the scene they make, and undone where it
  // could not be drawn (the others build their scene anew and check it before they commit).
  // Camera moves likewise: a zoom or pan repeated until the camera leaves the range a camera may
  // have (1e9 mm, a focal distance above 1e-9 mm) is refused, not failed at render. A move backs
  // up the camera alone (it comes at pointer rate); a look change the scene and the parts.
  const bool looks = std::holds_alternative<api::SetTransferFunction>(r.body) ||
                     std::holds_alternative<api::SetWindow>(r.body) ||
                     std::holds_alternative<api::SetParts>(r.body);
  const bool moves = std::holds_alternative<api::Orbit>(r.body) ||
                     std::holds_alternative<api::Pan>(r.body) ||
                     std::holds_alternative<api::Zoom>(r.body) ||
                     std::holds_alternative<api::SetCamera>(r.body);
  const auto handle = [&] { std::visit([&](const auto& b) { on(b, c); }, r.body); };
  if (moves && scene_.volume) {
    const Camera before = scene_.camera;
    handle();
    try {
      validate(scene_.camera);
    } catch (const InvalidArgument& e) {
      scene_.camera = before;
      throw ProtocolError(subject_field(r), std::string("would leave the camera out of range (") + e.what() + ")");
    }
  } else if (looks && scene_.volume) {
    const Scene before = scene_;
    const std::vector<ScenePart> parts_before = view_ ? view_->parts() : std::vector<ScenePart>{};
    try {
      handle();
      check_drawable(current_scene(now_us), subject_field(r));
    } catch (...) {
      scene_ = before;
      if (view_) view_->parts() = parts_before;
      throw;
    }
  } else {
    handle();
  }
  // Requests that move the camera say where the view now faces, so that clients can label the
  // patient's directions (L/R, A/P, S/I) on the screen's edges.
  if (scene_.volume && (moves || std::holds_alternative<api::OpenVolume>(r.body) ||
                        std::holds_alternative<api::SetScene>(r.body)))
    c.result["view"] = view_axes(scene_.camera);
  if (c.changes) {
    ++version_;
    passes_sent_ = 0;
    still_rendered_ = false;
    preview_rendered_ = false;
    still_now_ = false;
    last_input_us_ = now_us;
  }
  return c.result;
}

json Session::shown_volume_info() {
  histogram_ = histogram_of(*scene_.volume);
  json info = volume_info(*scene_.volume, *histogram_);
  add_labels(info, scene_.labels.get(), label_table_.get());
  return info;
}

LabelNames Session::label_names(const io::LabelTable* table) {
  if (!table) return {};
  return [table](int l) {
    const auto it = table->find(l);
    return it == table->end() ? std::string() : it->second.name;
  };
}

void Session::need_volume(const Call& /*c*/) const {
  if (!scene_.volume) throw ProtocolError("", "no volume open (send open_volume first)");
}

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
  scene_.camera = camera_from_json(b.camera, scene_.volume->geometry(), aspect(), "camera");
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
  scene_.transfer_function = transfer_function_from_json(
      b.transfer_function, scene_.volume->min_value(), scene_.volume->max_value(),
      "transfer_function");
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
  if (!b.parts.is_null()) {
    if (!view_) throw ProtocolError("parts", "no cut (send cut first)");
    apply_part_looks(b.parts, "parts", view_->parts(), *scene_.volume);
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
  if (d.cut) rest.parts = nullptr;  // looks of cut parts, applied below
  Scene s = make_scene(rest, v, l);
  std::unique_ptr<ExplodedView> view;
  ExplodeSpec ex;
  auto table = catalog_->label_table(d.labels);
  if (d.cut) {
    view = std::make_unique<ExplodedView>(v, l, *d.cut, label_names(table.get()));
    ex = d.layout;
    resolve_selection(ex, d.select_label, view->parts(), "scene.layout");
    if (!d.parts.is_null()) apply_part_looks(d.parts, "scene.parts", view->parts(), *v);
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

// The scene as a document that restores it: with a live cut, the cut, its layout and each part's
// look (so a restored session can go on laying it out); otherwise the explicit parts.
json Session::scene_document(std::uint64_t now_us) {
  Scene s = current_scene(now_us);
  s.quality = still_;  // the quality a still renders at: what `quality` set last
  if (!view_) return cutaway::to_json(s, volume_name_, labels_name_);
  const std::vector<ScenePart> parts = std::move(s.parts);
  s.parts.clear();
  json doc = cutaway::to_json(s, volume_name_, labels_name_);
  doc["cut"] = cutaway::to_json(view_->cut());
  doc["layout"] = layout_to_json(layout_);
  json looks = json::array();
  for (std::size_t i = 0; i < parts.size(); ++i) {
    json look = {{"part", i}, {"visible", parts[i].visible}, {"opacity", parts[i].opacity}};
    if (parts[i].transfer_function)
      look["transfer_function"] = cutaway::to_json(*parts[i].transfer_function);
    if (parts[i].color) look["color"] = json_checks::vec3_json(*parts[i].color);
    looks.push_back(look);
  }
  doc["parts"] = looks;
  // Names and labels for clients' part lists (not read back: the cut makes them again).
  json names = json::array();
  for (const ScenePart& p : parts) names.push_back({{"name", p.name}, {"labels", p.labels}});
  doc["part_names"] = names;
  if (!doc.contains("context")) doc["context"] = {{"opacity", s.context_opacity}};
  return doc;
}

Scene Session::current_scene(std::uint64_t now_us) {
  Scene s = scene_;
  if (view_)
    s.parts = view_->parts_at(double(now_us) * 1e-6);
  else
    s.parts = explicit_parts_;
  s.width = std::max(1, int(std::lround(width_ * dpr_)));
  s.height = std::max(1, int(std::lround(height_ * dpr_)));
  return s;
}

Scene Session::frame_scene(std::uint64_t now_us) {
  Scene s = current_scene(now_us);
  // The selected part is drawn tinted, its colours a third of the way to amber, so the image
  // shows what the panel selects. Where the scene already draws with kMaxTables different
  // transfer functions (a scene is checked against that at receipt) the tint could be one too
  // many: it is left out.
  // A part with its own colour is tinted in that colour (no table more).
  if (!view_ || layout_.selected < 0 || std::size_t(layout_.selected) >= s.parts.size()) return s;
  ScenePart& p = s.parts[std::size_t(layout_.selected)];
  if (p.color) {
    *p.color = *p.color * (1 - kHighlightMix) + kHighlightColor * kHighlightMix;
  } else if (scene_tables(s).size() < std::size_t(kMaxTables)) {
    TransferFunction tf = p.transfer_function.value_or(s.transfer_function);
    for (ColorPoint& c : tf.color) c.rgb = c.rgb * (1 - kHighlightMix) + kHighlightColor * kHighlightMix;
    p.transfer_function = std::move(tf);
  }
  return s;
}

bool Session::idle_done(std::uint64_t now_us) const {
  return still_now_ || double(now_us - std::min(now_us, last_input_us_)) * 1e-6 >= limits_.idle_s;
}

bool Session::frame_due(std::uint64_t now_us) const {
  if (closed_ || !scene_.volume || in_flight() >= limits_.max_in_flight) return false;
  if (export_) return true;
  if (paused_version_ == version_) return false;  // its last frame failed: wait for new input
  if (version_ != rendered_version_) return true;
  if (view_ && view_->animating(double(now_us) * 1e-6)) return true;
  return (!still_rendered_ && idle_done(now_us)) || refining(now_us);
}

bool Session::refining(std::uint64_t now_us) const {
  return still_rendered_ && passes_sent_ > 0 && passes_sent_ < still_.passes && version_ == rendered_version_ &&
         !(view_ && view_->animating(double(now_us) * 1e-6));
}

void Session::still_converged(std::uint64_t still_frame) {
  if (still_frame == still_frame_ && passes_sent_ > 0) passes_sent_ = still_.passes;
}

bool Session::frame_failed(std::uint64_t frame, const std::string& cause) {
  if (frame <= acked_ || frame > sent_) return false;
  const auto at = std::lower_bound(failed_.begin(), failed_.end(), frame);
  if (at != failed_.end() && *at == frame) return false;
  failed_.insert(at, frame);
  // Failures right after the acknowledged frames are as good as acknowledged: the list keeps only
  // those behind a frame still owed an acknowledgement, and stays short (frames are taken only
  // while fewer than max_in_flight are owed). A client that never acknowledges could still grow
  // it one failure per request: past 64 the oldest count as acknowledged.
  while (!failed_.empty() && (failed_.front() == acked_ + 1 || failed_.size() > 64)) {
    acked_ = failed_.front();
    failed_.erase(failed_.begin());
  }
  if (cause.empty()) return false;
  // New input since the frame was taken renders anyway; otherwise wait for it.
  if (rendered_version_ == version_) paused_version_ = version_;
  if (cause == told_cause_) return false;
  told_cause_ = cause;
  return true;
}

double Session::interactive_scale() const {
  if (interactive_.target_fps <= 0 || adaptive_scale_ <= 0) return interactive_.resolution_scale;
  return std::clamp(adaptive_scale_, std::min(kMinAdaptiveScale, interactive_.resolution_scale),
                    interactive_.resolution_scale);
}

namespace {
// The pixels a frame of scene s renders (its rays).
double rendered_pixels(const Scene& s) {
  const double k = s.quality.resolution_scale;
  return std::max(1.0, double(s.width) * k) * std::max(1.0, double(s.height) * k);
}
}  // namespace

// The preview's quality: the standard preset (the still's resolution scale is set per frame).
static const Quality& preview_quality() {
  static const Quality q = quality_preset("standard");
  return q;
}

bool Session::wants_preview(const Scene& s) const {
  if (still_s_per_pixel_ <= 0 || still_s_per_pixel_ * rendered_pixels(s) <= kPreviewAfter) return false;
  const Quality& p = preview_quality();
  return still_.step_voxels < p.step_voxels || (still_.shading && !p.shading) || still_.double_precision ||
         still_.lut_size > p.lut_size;
}

void Session::frame_rendered(const FrameJob& job, double seconds) {
  if (!(seconds > 0)) return;
  const std::uint16_t flags = job.header.flags;
  if (flags & H::kExport) return;  // another size, and not the view's
  if (flags & H::kRefined) return;  // several passes of the still, not one still's time
  if (flags & H::kStill) {
    still_s_per_pixel_ = seconds / rendered_pixels(job.scene);
    return;
  }
  if (flags & H::kPreview || interactive_.target_fps <= 0) return;  // a preview is not what the drag renders
  const Quality& q = job.scene.quality;
  // A frame's time grows about as its rays, the scale squared, plus a part that does not
  // (upscaling, the layout, encoding): the square root of the budget's ratio to the time, damped
  // (the exponent 0.4, not 0.5) and at most halving or growing a fifth a frame, settles in a few
  // frames without overshoot, whatever that fixed part is.
  // The scale it renders at is interactive_scale()'s clamp of this.
  const double budget = kFrameBudget / interactive_.target_fps;
  adaptive_scale_ = q.resolution_scale * std::clamp(std::pow(budget / seconds, 0.4), 0.5, 1.2);
}

FrameJob Session::take_frame(std::uint64_t now_us) {
  FrameJob job;
  job.scene = frame_scene(now_us);
  api::FrameHeader& h = job.header;
  if (export_) {
    // The scene as it is now, at the still quality and the export's size; the view's frames
    // (what is owed, the still) are as they were.
    job.scene.quality = still_;
    job.scene.width = export_->width;
    job.scene.height = export_->height;
    // It averages as many of the still's passes as fit in one frame's cost (never cancelled, it
    // holds a render thread for one frame's worth): max_frame_samples over a pass's samples;
    // where that cuts them short, a power of two of them (the regular grid of phases).
    const double pass_samples = std::max(1.0, frame_samples(*job.scene.volume, still_, export_->width, export_->height, 1));
    const int passes = int(std::clamp(std::floor(limits_.max_frame_samples / pass_samples), 1.0, double(still_.passes)));
    job.scene.quality.passes = passes < still_.passes ? whole_grid_passes(passes) : passes;
    h.flags = std::uint16_t(H::kStill | H::kApplied | H::kExport | (export_->png ? H::kPng : 0));
    h.jpeg_quality = std::uint8_t(export_->png ? 0 : limits_.jpeg_still);
    export_.reset();
  } else if (refining(now_us)) {
    // The still's next passes, up to the next count sent (2, 4, 8, ...: next_sent_passes), each
    // with its sample grid shifted (Scene::pass: the first of them), averaged by the render
    // thread into the image sent. New input cancels them (flag bit 0) like the still.
    job.scene.quality = still_;
    job.scene.pass = std::uint32_t(passes_sent_);
    passes_sent_ = next_sent_passes(passes_sent_, still_.passes);
    h.flags = std::uint16_t(H::kStill | H::kApplied | H::kRefined);
    h.pass = std::uint8_t(passes_sent_);
    h.jpeg_quality = std::uint8_t(limits_.jpeg_still);
    job.still_frame = still_frame_;
  } else {
    const bool animating = view_ && view_->animating(double(now_us) * 1e-6);
    bool still = version_ == rendered_version_ && !animating && idle_done(now_us);
    job.scene.quality = still ? still_ : interactive_;
    if (!still) job.scene.quality.resolution_scale = interactive_scale();
    // A still predicted slow comes after a preview at the standard preset (full resolution, the
    // still's JPEG quality), a draft frame: the still stays owed.
    const bool preview = still && !preview_rendered_ && wants_preview(job.scene);
    preview_rendered_ = preview_rendered_ || still;
    if (preview) {
      job.scene.quality = preview_quality();
      job.scene.quality.resolution_scale = still_.resolution_scale;
      still = false;
    }
    h.flags = std::uint16_t((still ? H::kStill : 0) | H::kApplied | (preview ? H::kPreview : 0));
    h.jpeg_quality = std::uint8_t(still || preview ? limits_.jpeg_still : limits_.jpeg_interactive);
    rendered_version_ = version_;
    passes_sent_ = still ? 1 : 0;
    if (still) {
      still_rendered_ = true, still_now_ = false;
      h.pass = 1;
      job.still_frame = still_frame_ = sent_ + 1;
    }
  }
  h.frame = ++sent_;
  h.last_command = last_command_;
  h.received_us = last_received_us_;
  h.resolution_percent = std::uint8_t(std::lround(job.scene.quality.resolution_scale * 100));
  h.width = std::uint16_t(job.scene.width);
  h.height = std::uint16_t(job.scene.height);
  return job;
}

}  // namespace cutaway::server
