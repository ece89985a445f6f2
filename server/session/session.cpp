// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Session: a request's way in (handle_text, handle, reply_to with its error fields, apply), the
// frame cost check, opening volumes and what the ack of an open says of them. The handlers are
// in session_requests.cpp, the frames in session_frames.cpp.
#include "server/session/session.hpp"

#include "kernels/io/dicom.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "kernels/core/derived_cache.hpp"
#include "kernels/core/error.hpp"
#include "kernels/render/frame_setup.hpp"

namespace cutaway::server {

using nlohmann::json;

namespace {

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
    return api::error_reply(e);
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
json answer(const Catalog& catalog, const api::Request& r, F&& result) {
  const auto text = [&](const char* what) { return catalog.for_client(what); };
  try {
    return api::ack(r.id, result());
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

template <class F>
json reply_to(const Catalog& catalog, const api::Request& r, F&& result) {
  json reply = answer(catalog, r, std::forward<F>(result));
  // Old names the request used (its parse met them all, a scene document's included), on an ack
  // or an error alike: a script that fails learns the new names too.
  if (!r.deprecated.empty()) reply["deprecated"] = r.deprecated;
  return reply;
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

}  // namespace cutaway::server
