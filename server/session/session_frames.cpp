// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Session's frames: the scene a frame shows, when one is due (input, the idle wait before the
// still, progressive refinement, flow control), previews of slow stills, a failed frame's pause,
// and take_frame, which the scheduler calls. session.cpp holds a request's way in,
// session_requests.cpp the handlers.
#include "server/session/session.hpp"

#include <algorithm>
#include <cmath>

#include "kernels/core/error.hpp"
#include "kernels/render/frame_setup.hpp"
#include "kernels/render/progressive.hpp"

namespace cutaway::server {

using nlohmann::json;
using H = api::FrameHeader;  // its flag bits

// The scene as a document that restores it: with a live cut, the cut, its layout and each part's
// look (so a restored session can go on laying it out); otherwise the explicit parts.
json Session::scene_document(std::uint64_t now_us) {
  Scene s = current_scene(now_us);
  s.quality = still_;  // the quality a still renders at: what `quality` set last
  if (!view_) return cutaway::to_json(s, volume_name_, labels_name_);
  const std::vector<ScenePart> parts = std::move(s.parts);
  s.parts.clear();
  SceneDocument d = document_of(s, volume_name_, labels_name_);
  d.cut = view_->cut();
  d.layout = layout_;
  for (std::size_t i = 0; i < parts.size(); ++i) d.looks.push_back({int(i), 0, look_of(parts[i])});
  json doc = cutaway::to_json(d);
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
