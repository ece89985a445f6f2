// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// One client's session, apart from any socket: requests in, replies out, and the frames it is
// owed. Latest wins (requests that arrive while a frame renders are folded into the next one),
// at most `max_in_flight` frames go unacknowledged, and after `idle` seconds without input one
// still frame at full quality follows the interactive ones. The WebSocket server (issue 4) drives
// it; the tests drive it directly.

#include <cstdint>
#include <exception>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "kernels/parts/exploded.hpp"
#include "protocol/messages.hpp"
#include "server/session/catalog.hpp"

namespace cutaway::server {

struct SessionLimits {
  int max_in_flight = 2;
  double idle_s = 0.3;
  int jpeg_interactive = 75, jpeg_still = 92;
  // The most a frame may cost, in nominal samples (frame_samples): a request that would make the
  // session's interactive or still frames cost more is refused at receipt, naming the limit, so
  // no frame can hold a render thread for long (--max-frame-samples).
  double max_frame_samples = 4e9;
  // The most pixels an export (`render_still` with a size or format) may have: its PNG, at worst its
  // raw RGB, must fit in three quarters of the replies a connection may leave unread
  // (max_queued_bytes / 4: 2048x2048 at the default 16 MiB).
  double max_export_pixels = double(std::uint64_t(16) << 20) / 4;
};

// A frame's nominal cost: the internal image's pixels times the samples of a ray through the
// whole volume (its diagonal over the step), eight times over in double precision. An upper
// bound for a whole volume (empty space skipped and early termination only make it cheaper); an
// exploded view's rays cross at most about as much.
double frame_samples(const Volume& v, const Quality& q, int width, int height, double device_pixel_ratio);

// What to render next and what its frame header says.
struct FrameJob {
  Scene scene;
  api::FrameHeader header;  // frame, last_command, received_us, flags, quality fields
  // A progressive still's passes (flag bit 0, header.pass): the still's frame number, which
  // every refinement of it carries (the renderer's accumulator follows one still at a time). A
  // refinement (flag bit 5) renders passes scene.pass to header.pass - 1, header.pass being the
  // count its mean is sent at.
  std::uint64_t still_frame = 0;
  // The still's first pass, with more to follow: its image starts the accumulator.
  bool refine_later() const { return header.pass == 1 && scene.quality.passes > 1; }
};

// A search_pacs request's ack result: {"studies": [...]} or {"series": [...]} from the catalog's
// PACS (ProtocolError where it has none, Error where the PACS fails). Slow (the network): the
// server runs it outside every session lock.
nlohmann::json search_pacs(const Catalog& catalog, const api::SearchPacs& q);
// The whole reply to a search_pacs request: its ack, or its error ("pacs" where the PACS failed).
nlohmann::json answer_pacs_search(const Catalog& catalog, const api::Request& r);

class Session {
 public:
  explicit Session(std::shared_ptr<Catalog> catalog, SessionLimits limits = {});

  // One text message in, its reply out. Never throws; a rejected request changes nothing.
  nlohmann::json handle_text(std::string_view text, std::uint64_t now_us);
  nlohmann::json handle(const api::Request& r, std::uint64_t now_us);
  // A request whose volumes were read beforehand (the server reads open_volume's and set_scene's
  // off the connection's thread): `loaded` holds them by name and is used instead of the catalog;
  // `load_error`, the first read's failure, is then the reply (a file is not read twice, and the
  // error told is the read's).
  nlohmann::json handle_loaded(const api::Request& r, std::uint64_t now_us, const std::map<std::string, VolumePtr>& loaded,
                               std::exception_ptr load_error);
  // What hello's ack lists: "dicom" where this build reads DICOM, "pacs" where a PACS is set.
  nlohmann::json capabilities() const;

  bool frame_due(std::uint64_t now_us) const;
  // The next frame (call when frame_due): its number follows the last, its scene has every
  // request so far applied.
  FrameJob take_frame(std::uint64_t now_us);

  // Frame `frame` failed to render or encode: it never reaches the client, which cannot
  // acknowledge it, so it stops counting against max_in_flight. Without this, max_in_flight
  // failures in a row (a GPU out of memory for a moment) stalled the session for good. `cause`
  // (the error text; empty for a frame cancelled on purpose) pauses the session: no frame
  // follows until a request changes what frames show, so a failure that would recur (an
  // animation, a still after it) is not retried at frame rate. Returns whether the client should
  // hear of it: once per cause until a frame is delivered again.
  bool frame_failed(std::uint64_t frame, const std::string& cause = {});
  // A frame reached the client: the next failure is news again.
  void frame_delivered() { told_cause_.clear(); }
  // Frame `job` took `seconds` to render (and, where the device encodes, to encode). With the
  // interactive quality's target_fps, the next interactive frame's resolution scale follows from
  // it: the scale at which a frame takes kFrameBudget of the frame period, between
  // kMinAdaptiveScale and the quality's resolution_scale. A still's time, per pixel, predicts
  // the next still's: one predicted to take longer than kPreviewAfter seconds is preceded by a
  // preview (a frame at the `standard` preset, flag bit 4), so that a sharp image follows the
  // input within about that long and the still refines it.
  void frame_rendered(const FrameJob& job, double seconds);
  // A pass of still `still_frame` changed no 8-bit level of the mean: its passes stop (a
  // refinement none of whose passes changed it is not sent: fail the frame with no cause).
  // Nothing where another still has begun since.
  void still_converged(std::uint64_t still_frame);
  static constexpr double kFrameBudget = 0.85;
  static constexpr double kPreviewAfter = 2.0;
  // The selected part's tint in the image: its colours mixed this far toward this colour.
  static constexpr double kHighlightMix = 1.0 / 3;
  static constexpr Vec3d kHighlightColor{1.0, 0.78, 0.25};
  // The resolution scale the next interactive frame renders at.
  double interactive_scale() const;

  // Scene events (hello's `scene_events`): a `scene` event, the scene document and its revision
  // (version()), where the scene changed since the last one: at once after a change, then at most
  // every kSceneEventGapUs while changes stream in, and once `settled` (its still frame went out),
  // so a client's panel follows the server's scene without asking for it. Nothing otherwise.
  static constexpr std::uint64_t kSceneEventGapUs = 250'000;
  std::optional<nlohmann::json> scene_event(std::uint64_t now_us, bool settled);

  bool closed() const { return closed_; }
  bool has_volume() const { return bool(scene_.volume); }
  // Frames taken and neither acknowledged nor failed.
  int in_flight() const { return int(sent_ - acked_ - failed_.size()); }
  std::uint64_t frames() const { return sent_; }
  // Bumped by every request that changes what frames show.
  std::uint64_t version() const { return version_; }
  const Scene& scene() const { return scene_; }

 private:
  nlohmann::json apply(const api::Request& r, std::uint64_t now_us);
  // One request being handled: its handler fills in the result and says whether it changed
  // what frames show (changes: true unless the handler says otherwise).
  struct Call {
    const api::Request& r;
    std::uint64_t now_us;
    nlohmann::json result = nlohmann::json::object();
    bool changes = true;
  };
  void need_volume(const Call& c) const;  // throws ProtocolError where no volume is open
  // The names of a label map's table for cut_parts (empty without a table).
  static LabelNames label_names(const io::LabelTable* table);
  // The ack of open_volume and set_scene: the shown volume (its histogram, kept) and its labels.
  nlohmann::json shown_volume_info();
  void on(const api::Hello&, Call& c);
  void on(const api::ListVolumes&, Call& c);
  void on(const api::OpenVolume&, Call& c);
  void on(const api::SetCamera&, Call& c);
  void on(const api::Orbit&, Call& c);
  void on(const api::Pan&, Call& c);
  void on(const api::Zoom&, Call& c);
  void on(const api::SetTransferFunction&, Call& c);
  void on(const api::SetWindow&, Call& c);
  void on(const api::SetCut&, Call& c);
  void on(const api::SetParts&, Call& c);
  void on(const api::SetLayout&, Call& c);
  void on(const api::SetQuality&, Call& c);
  void on(const api::SetSize&, Call& c);
  void on(const api::RenderStill&, Call& c);
  void on(const api::GetScene&, Call& c);
  void on(const api::SetScene&, Call& c);
  void on(const api::AckFrame&, Call& c);
  void on(const api::Close&, Call& c);
  void on(const api::SearchPacs&, Call& c);
  void on(const api::Pick&, Call& c);
  void open(const std::string& name, const std::string& labels);
  VolumePtr volume(const std::string& name);  // the preloaded one, else the catalog's
  Scene current_scene(std::uint64_t now_us);
  // What a frame draws: the current scene with the selected part tinted (kHighlightColor).
  Scene frame_scene(std::uint64_t now_us);
  // Throws ProtocolError(field) where a frame of volume v at this size and these qualities
  // would cost more than limits_.max_frame_samples.
  void check_cost(const Volume* v, const Quality& interactive, const Quality& still, int width, int height, double dpr,
                  const std::string& field) const;
  nlohmann::json scene_document(std::uint64_t now_us);
  // Throws ProtocolError(field) where scene s could not be drawn for a reason known now (more
  // different transfer functions than a frame holds): refused at receipt, never at render time.
  static void check_drawable(const Scene& s, const std::string& field);
  bool idle_done(std::uint64_t now_us) const;  // a still is due by now (idle long enough, or asked for)
  bool wants_preview(const Scene& s) const;    // the still owed is predicted slow, and a preview is cheaper
  double aspect() const { return double(width_) / double(height_); }

  std::shared_ptr<Catalog> catalog_;
  const std::map<std::string, VolumePtr>* preloaded_ = nullptr;  // during handle_loaded
  SessionLimits limits_;
  Scene scene_;  // volume, transfer function, camera, labels, context; parts come from view_
  std::string volume_name_, labels_name_;
  std::shared_ptr<const io::LabelTable> label_table_;  // the label map's names, where it has a table
  std::shared_ptr<const nlohmann::json> histogram_;  // the volume's, shared with other sessions
  std::unique_ptr<ExplodedView> view_;
  ExplodeSpec layout_;
  std::vector<ScenePart> explicit_parts_;  // set_scene with explicit parts (no cut)
  Quality interactive_ = quality_preset("interactive"), still_ = quality_preset("standard");
  double adaptive_scale_ = 0;  // target_fps's choice for the next interactive frame (0: none measured)
  int width_ = 512, height_ = 512;
  double dpr_ = 1;
  bool closed_ = false;
  // Change tracking: every applied request bumps `version_`; a frame renders one version.
  std::uint64_t version_ = 0, rendered_version_ = 0;
  bool scene_events_ = false;                            // hello asked for them
  std::uint64_t evented_version_ = 0, evented_us_ = 0;  // the last scene event's
  bool still_rendered_ = true;
  bool preview_rendered_ = false;  // the still owed has had its preview (or needs none)
  // Progressive stills: the passes of the still last sent (0: none owed), and its frame number.
  int passes_sent_ = 0;
  std::uint64_t still_frame_ = 0;
  bool refining(std::uint64_t now_us) const;  // a pass of the still is owed now
  double still_s_per_pixel_ = 0;   // the last still's render time per pixel rendered (0: none yet)
  bool still_now_ = false;  // a `render_still` request: the still frame is due without the idle wait
  // A `render_still` with a size or format: one export frame owed (the latest request's), rendered
  // before anything else, that leaves the view's frames as they were.
  std::optional<api::RenderStill> export_;
  std::uint64_t paused_version_ = ~std::uint64_t(0);  // a failed frame's version: none until new input
  std::string told_cause_;                            // the last failure the client heard of
  std::int64_t last_command_ = -1;
  std::uint64_t last_input_us_ = 0, last_received_us_ = 0;
  std::uint64_t sent_ = 0, acked_ = 0;
  std::vector<std::uint64_t> failed_;  // failed frames above acked_, ascending
};

}  // namespace cutaway::server
