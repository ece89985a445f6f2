// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// A session without a socket: requests, replies, latest-wins frames, flow control, the still
// frame after idle, bad input that changes nothing, data-directory confinement.

#include <gtest/gtest.h>
#include <zlib.h>
#include <unistd.h>
#include <cstring>
#include <chrono>

#include <array>
#include <cmath>
#include <atomic>
#include <thread>

#include <algorithm>
#include <filesystem>
#include <map>
#include <fstream>

#include "server/session/session.hpp"
#include "tests/test_util.hpp"

namespace cutaway::server {
namespace {

using nlohmann::json;

std::string msg(json j) { return j.dump(); }

struct Fixture {
  std::shared_ptr<Catalog> catalog = std::make_shared<Catalog>("");
  Session s{catalog};
  std::uint64_t now = 1'000'000;
  json send(json j) { return s.handle_text(msg(std::move(j)), now += 1000); }
  void open() { ASSERT_EQ(send({{"id", 1}, {"type", "open_volume"}, {"name", "phantom:32"}})["type"], "ack"); }
};

// A request that fails still says which old names it used: a script learns the new ones from
// its first error, whether the parse refused it or the session could not apply it.
TEST(Session, ErrorRepliesListTheOldNamesTooLikeAcks) {
  Fixture f;
  // Applied and refused (no volume yet): the camera's fov_y was read first.
  json e = f.send({{"id", 2}, {"type", "camera"}, {"camera", {{"orbit", {{"azimuth", 5}}}, {"fov_y", 20}}}});
  ASSERT_EQ(e["type"], "error") << e;
  EXPECT_EQ(e["field"], "");
  EXPECT_EQ(e["deprecated"], json::array({"camera.fov_y is deprecated: use fov_y_deg"})) << e;
  // Refused by the parse: the old type's note, and the old field's met before the bad one.
  e = f.send({{"id", 3}, {"type", "still"}, {"format", "gif"}});
  ASSERT_EQ(e["type"], "error");
  EXPECT_EQ(e["field"], "format");
  EXPECT_EQ(e["deprecated"], json::array({"type still is deprecated: use render_still"})) << e;
  e = f.send({{"id", 4}, {"type", "quality"}, {"idle", 0.5}, {"still", {{"step", -1}}}});
  ASSERT_EQ(e["type"], "error");
  EXPECT_EQ(e["field"], "still.step");
  EXPECT_EQ(e["deprecated"], json::array({"still.step is deprecated: use step_voxels"})) << e;  // idle is read after still
  // No old names: no list.
  e = f.send({{"id", 5}, {"type", "render_still"}, {"format", "gif"}});
  EXPECT_FALSE(e.contains("deprecated")) << e;
}

// Fields renamed to carry their units still work under their old names, and the ack says which
// it met; the scene as the server tells it uses the new names only; both spellings are an error.
TEST(Session, OldFieldNamesStillApplyAndTheAckListsThem) {
  Fixture f;
  f.open();
  json a = f.send({{"id", 2}, {"type", "quality"}, {"idle", 0.7}, {"still", {{"preset", "high"}, {"step", 0.3}}}});
  ASSERT_EQ(a["type"], "ack") << a;
  EXPECT_EQ(a["deprecated"], json::array({"still.step is deprecated: use step_voxels", "idle is deprecated: use idle_s"}));
  EXPECT_EQ(f.send({{"id", 2}, {"type", "get_scene"}})["result"]["scene"]["quality"]["step_voxels"], 0.3);  // the still's
  a = f.send({{"id", 3},
              {"type", "set_scene"},
              {"scene",
               {{"volume", "phantom:32"},
                {"camera", {{"orbit", {{"azimuth", 20}}}, {"fov_y", 40}}},
                {"transfer_function", {{"preset", "CT-Bone"}, {"unit_distance", 2.5}}}}}});
  ASSERT_EQ(a["type"], "ack") << a;
  EXPECT_EQ(a["deprecated"], json::array({"scene.transfer_function.unit_distance is deprecated: use unit_distance_mm",
                                          "scene.camera.fov_y is deprecated: use fov_y_deg"}));
  const json scene = f.send({{"id", 4}, {"type", "get_scene"}})["result"]["scene"];
  EXPECT_EQ(scene["camera"]["fov_y_deg"], 40);
  EXPECT_FALSE(scene["camera"].contains("fov_y"));
  EXPECT_EQ(scene["transfer_function"]["unit_distance_mm"], 2.5);
  EXPECT_FALSE(scene["transfer_function"].contains("unit_distance"));
  // The new names: no notes.
  a = f.send({{"id", 5}, {"type", "quality"}, {"idle_s", 0.7}});
  EXPECT_EQ(a["type"], "ack");
  EXPECT_FALSE(a.contains("deprecated"));
  a = f.send({{"id", 6}, {"type", "layout"}, {"layout", {{"progress", 0}}}, {"animation", 0}, {"animation_s", 0}});
  EXPECT_EQ(a["type"], "error");
  EXPECT_EQ(a["field"], "animation");
  // The layout's progress and distance were factor and explode; "explode" was never the explosion
  // itself, and its note says so.
  ASSERT_EQ(f.send({{"id", 7}, {"type", "cut"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", 3}}}}}})["type"], "ack");
  a = f.send({{"id", 8}, {"type", "layout"}, {"layout", {{"explode", 1.5}, {"factor", 0.25}}}, {"animation_s", 0}});
  ASSERT_EQ(a["type"], "ack") << a;
  EXPECT_EQ(a["deprecated"],
            json::array({"layout.explode is deprecated: use distance (how far a part moves; the explosion's progress is progress)",
                         "layout.factor is deprecated: use progress"}));
  const json l = f.send({{"id", 9}, {"type", "get_scene"}})["result"]["scene"]["layout"];
  EXPECT_EQ(l["distance"], 1.5);
  EXPECT_EQ(l["progress"], 0.25);
  EXPECT_FALSE(l.contains("explode") || l.contains("factor")) << l;
  // The context's look as a scene document has it; context_opacity was the opacity alone.
  a = f.send({{"id", 10}, {"type", "parts"}, {"context_opacity", 0.3}});
  ASSERT_EQ(a["type"], "ack") << a;
  EXPECT_EQ(a["deprecated"], json::array({"context_opacity is deprecated: use context (as in a scene document: {\"opacity\": x})"}));
  EXPECT_EQ(f.send({{"id", 11}, {"type", "get_scene"}})["result"]["scene"]["context"]["opacity"], 0.3);
  a = f.send({{"id", 12}, {"type", "parts"}, {"context", {{"opacity", 0.15}}}});
  ASSERT_EQ(a["type"], "ack") << a;
  EXPECT_FALSE(a.contains("deprecated"));
  EXPECT_EQ(f.send({{"id", 13}, {"type", "get_scene"}})["result"]["scene"]["context"]["opacity"], 0.15);
  a = f.send({{"id", 14}, {"type", "parts"}, {"context", {{"opacity", 0.15}, {"colour", 1}}}});
  EXPECT_EQ(a["field"], "context.colour") << a;
  // Renamed request types (still, frame_ack, pacs_search): the old name does what the new one does.
  // Idle far off, every frame owed so far taken and acknowledged: then only a still request owes one.
  ASSERT_EQ(f.send({{"id", 15}, {"type", "quality"}, {"still", {{"passes", 1}}}, {"idle_s", 3600}})["type"], "ack");
  for (int i = 0; i < 4 && f.s.frame_due(f.now); ++i)
    f.send({{"id", 16 + i}, {"type", "ack_frame"}, {"frame", f.s.take_frame(f.now).header.frame}});
  ASSERT_FALSE(f.s.frame_due(f.now));
  a = f.send({{"id", 20}, {"type", "still"}});
  ASSERT_EQ(a["type"], "ack") << a;
  EXPECT_EQ(a["deprecated"], json::array({"type still is deprecated: use render_still"}));
  ASSERT_TRUE(f.s.frame_due(f.now)) << "the old still request owes the still frame as render_still does";
  const FrameJob still = f.s.take_frame(f.now);
  EXPECT_EQ(still.header.flags & 1, 1);
  a = f.send({{"id", 21}, {"type", "frame_ack"}, {"frame", still.header.frame}});
  EXPECT_EQ(a["deprecated"], json::array({"type frame_ack is deprecated: use ack_frame"})) << a;
  EXPECT_FALSE(f.s.frame_due(f.now + 1000));
}

// One limit for every image side a client sends (issue 24): a set_scene document's size took
// 16384 where the size request took 8192.
TEST(Session, ASceneSizeFromAClientHasTheSizeRequestsLimit) {
  Fixture f;
  f.open();
  json a = f.send({{"id", 2}, {"type", "set_scene"}, {"scene", {{"volume", "phantom:32"}, {"size", {9000, 64}}}}});
  ASSERT_EQ(a["type"], "error") << a;
  EXPECT_EQ(a["field"], "scene.size");
  EXPECT_NE(a["message"].get<std::string>().find("at most 8192"), std::string::npos) << a;
  a = f.send({{"id", 3}, {"type", "size"}, {"width", 9000}, {"height", 64}});
  EXPECT_EQ(a["field"], "width") << a;
  a = f.send({{"id", 4}, {"type", "set_scene"}, {"scene", {{"volume", "phantom:32"}, {"size", {8192, 64}}}}});
  EXPECT_EQ(a["type"], "ack") << a;
}

TEST(Session, HelloAnnouncesVersionAndCapabilities) {
  Fixture f;
  const json a = f.send({{"id", 0}, {"type", "hello"}, {"version", 1}});
  EXPECT_EQ(a["type"], "ack");
  EXPECT_EQ(a["result"]["version"], 1);
  EXPECT_FALSE(a["result"]["capabilities"].empty());
  const json e = f.send({{"id", 1}, {"type", "hello"}, {"version", 2}});
  EXPECT_EQ(e["type"], "error");
  EXPECT_EQ(e["field"], "version");
}

TEST(Session, LatestWinsAndFramesCarryTheLastCommand) {
  Fixture f;
  EXPECT_FALSE(f.s.frame_due(f.now));  // nothing open
  f.open();
  ASSERT_TRUE(f.s.frame_due(f.now));
  FrameJob j1 = f.s.take_frame(f.now);
  EXPECT_EQ(j1.header.frame, 1u);
  EXPECT_EQ(j1.header.last_command, 1);
  EXPECT_EQ(j1.scene.quality.name, "interactive");
  f.send({{"id", 2}, {"type", "ack_frame"}, {"frame", 1}});
  for (int i = 0; i < 5; ++i) f.send({{"id", 10 + i}, {"type", "orbit"}, {"azimuth", 3}});
  ASSERT_TRUE(f.s.frame_due(f.now));
  const FrameJob j2 = f.s.take_frame(f.now);
  EXPECT_EQ(j2.header.frame, 2u);
  EXPECT_EQ(j2.header.last_command, 14);  // the five orbits in one frame
  EXPECT_FALSE(f.s.frame_due(f.now));     // nothing new
}

TEST(Session, FlowControlHoldsFramesUntilAcknowledged) {
  Fixture f;
  f.open();
  f.s.take_frame(f.now);
  f.send({{"id", 2}, {"type", "orbit"}, {"azimuth", 1}});
  f.s.take_frame(f.now);
  f.send({{"id", 3}, {"type", "orbit"}, {"azimuth", 1}});
  EXPECT_EQ(f.s.in_flight(), 2);
  EXPECT_FALSE(f.s.frame_due(f.now));  // two unacknowledged: wait
  EXPECT_EQ(f.send({{"id", 4}, {"type", "ack_frame"}, {"frame", 9}})["field"], "frame");  // never sent
  f.send({{"id", 5}, {"type", "ack_frame"}, {"frame", 1}});
  ASSERT_TRUE(f.s.frame_due(f.now));
  EXPECT_EQ(f.s.take_frame(f.now).header.last_command, 3);
}

// A frame that failed to render never reaches the client, which cannot acknowledge it: it must
// not hold the window. (On an H100 with its memory exhausted, a session's first frame and then
// its still frame failed, and with both counted as owed it never rendered again.)
TEST(Session, FailedFramesDoNotHoldTheFlowControlWindow) {
  Fixture f;
  f.open();
  const std::uint64_t a = f.s.take_frame(f.now).header.frame;
  f.send({{"id", 2}, {"type", "orbit"}, {"azimuth", 1}});
  const std::uint64_t b = f.s.take_frame(f.now).header.frame;
  EXPECT_FALSE(f.s.frame_due(f.now));
  f.s.frame_failed(b);  // the second failed; the first is still owed an acknowledgement
  EXPECT_EQ(f.s.in_flight(), 1);
  f.s.frame_failed(b);  // told twice: counted once
  f.s.frame_failed(99);  // never taken: ignored
  EXPECT_EQ(f.s.in_flight(), 1);
  f.send({{"id", 3}, {"type", "orbit"}, {"azimuth", 1}});
  ASSERT_TRUE(f.s.frame_due(f.now));
  const std::uint64_t c = f.s.take_frame(f.now).header.frame;
  EXPECT_EQ(f.s.in_flight(), 2);  // a and c
  f.send({{"id", 4}, {"type", "ack_frame"}, {"frame", c}});  // cumulative: a too
  EXPECT_EQ(f.s.in_flight(), 0);
  // Every frame failing: the window never fills.
  for (int i = 0; i < 200; ++i) {
    f.send({{"id", 10 + i}, {"type", "orbit"}, {"azimuth", 1}});
    ASSERT_TRUE(f.s.frame_due(f.now)) << "after " << i << " failures";
    f.s.frame_failed(f.s.take_frame(f.now).header.frame);
  }
  EXPECT_EQ(f.s.in_flight(), 0);
  (void)a;
}

TEST(Session, AStillFrameFollowsIdleInput) {
  Fixture f;
  f.open();
  f.send({{"id", 2}, {"type", "quality"}, {"still", {{"preset", "high"}}}, {"idle_s", 0.25}});
  f.s.take_frame(f.now);
  f.send({{"id", 3}, {"type", "ack_frame"}, {"frame", 1}});
  EXPECT_FALSE(f.s.frame_due(f.now + 100'000));  // 0.1 s: not idle yet
  ASSERT_TRUE(f.s.frame_due(f.now + 300'000));
  const FrameJob still = f.s.take_frame(f.now + 300'000);
  EXPECT_EQ(still.header.flags & 1, 1);
  EXPECT_EQ(still.scene.quality.name, "high");
  EXPECT_EQ(still.header.pass, 1);
  f.send({{"id", 4}, {"type", "ack_frame"}, {"frame", 2}});
  // Then its refinements (high: 8 passes in all), each rendering the passes up to the next
  // count sent (pass 1 to the mean of 2, passes 2-3 to 4, 4-7 to 8), and nothing more: one
  // still, not a stream.
  for (const auto& [first, k] : std::vector<std::pair<int, int>>{{1, 2}, {2, 4}, {4, 8}}) {
    ASSERT_TRUE(f.s.frame_due(f.now + 10'000'000)) << "pass " << k;
    const FrameJob p = f.s.take_frame(f.now + 10'000'000);
    EXPECT_EQ(p.header.flags, 1 | 2 | 32);
    EXPECT_EQ(p.header.pass, k);
    EXPECT_EQ(p.scene.pass, std::uint32_t(first));
    EXPECT_EQ(p.still_frame, still.header.frame);
    f.send({{"id", 4}, {"type", "ack_frame"}, {"frame", p.header.frame}});
  }
  EXPECT_FALSE(f.s.frame_due(f.now + 10'000'000));
  f.send({{"id", 5}, {"type", "render_still"}});
  EXPECT_TRUE(f.s.frame_due(f.now));
}

// Progressive stills: a pass that changed nothing ends the still's passes; new input ends them
// at once (the next frame is the input's, unshifted); a still of one pass has none; a `render_still`
// request starts them over; a converged report of an older still changes nothing.
TEST(Session, AStillsPassesStopWhenConvergedOrInterrupted) {
  Fixture f;
  f.open();
  f.send({{"id", 2}, {"type", "quality"}, {"idle_s", 0}});  // the still: standard, 8 passes
  f.s.take_frame(f.now);
  f.send({{"id", 3}, {"type", "ack_frame"}, {"frame", 1}});
  const FrameJob still = f.s.take_frame(f.now);
  ASSERT_EQ(still.header.flags & 1, 1);
  EXPECT_TRUE(still.refine_later());
  EXPECT_EQ(still.scene.pass, 0u);
  const FrameJob p2 = f.s.take_frame(f.now);
  EXPECT_EQ(p2.header.pass, 2);
  f.s.still_converged(still.header.frame);
  f.s.frame_failed(p2.header.frame);  // not sent
  f.send({{"id", 4}, {"type", "ack_frame"}, {"frame", still.header.frame}});
  EXPECT_FALSE(f.s.frame_due(f.now)) << "converged: no more passes";

  f.send({{"id", 5}, {"type", "render_still"}});
  const FrameJob again = f.s.take_frame(f.now);
  EXPECT_EQ(again.header.pass, 1);
  f.s.still_converged(still.header.frame);  // the older still's: ignored
  const FrameJob a2 = f.s.take_frame(f.now);
  EXPECT_EQ(a2.header.pass, 2);
  EXPECT_EQ(a2.still_frame, again.header.frame);
  f.send({{"id", 6}, {"type", "ack_frame"}, {"frame", a2.header.frame}});
  f.send({{"id", 7}, {"type", "orbit"}, {"azimuth", 5}});
  const FrameJob moved = f.s.take_frame(f.now);
  EXPECT_EQ(moved.header.flags & (1 | 32), 0) << "input: the passes end, the next frame is the input's";
  EXPECT_EQ(moved.scene.pass, 0u);
  EXPECT_EQ(moved.header.pass, 0);
  f.send({{"id", 8}, {"type", "ack_frame"}, {"frame", moved.header.frame}});

  f.send({{"id", 9}, {"type", "quality"}, {"still", {{"preset", "standard"}, {"passes", 1}}}});
  const FrameJob one = f.s.take_frame(f.now);
  f.send({{"id", 10}, {"type", "ack_frame"}, {"frame", one.header.frame}});
  const FrameJob only = f.s.take_frame(f.now);
  EXPECT_EQ(only.header.flags & 1, 1);
  EXPECT_FALSE(only.refine_later());
  f.send({{"id", 11}, {"type", "ack_frame"}, {"frame", only.header.frame}});
  EXPECT_FALSE(f.s.frame_due(f.now)) << "one pass: the still alone";
  EXPECT_EQ(f.send({{"id", 12}, {"type", "quality"}, {"still", {{"passes", 65}}}})["field"], "still.passes");
}

// target_fps against a frame whose time is a fixed part plus a part growing with the rays (the
// scale squared), as a ray caster's: the scale settles where a frame takes kFrameBudget of the
// period, within the floor and the quality's own scale; the still is never scaled.
TEST(Session, TargetFpsChoosesTheScaleThatHoldsTheFrameRate) {
  Fixture f;
  f.open();
  ASSERT_EQ(f.send({{"id", 2}, {"type", "quality"}, {"interactive", {{"preset", "interactive"}, {"target_fps", 10}}},
                    {"still", {{"preset", "high"}}}, {"idle_s", 0.3}})["type"], "ack");
  const auto frame_time = [](double scale, double fixed, double full) { return fixed + full * scale * scale; };
  // Settles at sqrt((0.085 - 0.005) / 1.0) = 0.283 from the preset's 0.5, and stays.
  const auto settle = [&](double fixed, double full, int frames) {
    double scale = 0;
    for (int i = 0; i < frames; ++i) {
      f.send({{"id", 100 + i}, {"type", "orbit"}, {"azimuth", 1}});
      const FrameJob j = f.s.take_frame(f.now);
      EXPECT_EQ(j.header.flags & 1, 0);
      EXPECT_EQ(j.header.resolution_percent, std::lround(j.scene.quality.resolution_scale * 100));
      scale = j.scene.quality.resolution_scale;
      f.s.frame_rendered(j, frame_time(scale, fixed, full));
      f.send({{"id", 99}, {"type", "ack_frame"}, {"frame", j.header.frame}});
    }
    return scale;
  };
  const double budget = Session::kFrameBudget / 10;
  EXPECT_NEAR(settle(0.005, 1.0, 12), std::sqrt((budget - 0.005) / 1.0), 0.01);
  // A lighter scene: back up to the quality's own scale, never past it.
  EXPECT_DOUBLE_EQ(settle(0.002, 0.01, 20), 0.5);
  // A scene too heavy for the rate: the floor.
  EXPECT_DOUBLE_EQ(settle(0.01, 1000, 8), kMinAdaptiveScale);
  // The still renders at its own scale, and its time moves nothing.
  const FrameJob still = f.s.take_frame(f.now + 400'000);
  ASSERT_EQ(still.header.flags & 1, 1);
  EXPECT_DOUBLE_EQ(still.scene.quality.resolution_scale, 1.0);
  f.s.frame_rendered(still, 100.0);
  EXPECT_DOUBLE_EQ(f.s.interactive_scale(), kMinAdaptiveScale);
  // Off: the quality's own scale, whatever the frames took.
  f.send({{"id", 3}, {"type", "quality"}, {"interactive", {{"preset", "interactive"}}}});
  EXPECT_DOUBLE_EQ(f.s.interactive_scale(), 0.5);
  const json bad = f.send({{"id", 4}, {"type", "quality"}, {"interactive", {{"target_fps", 500}}}});
  EXPECT_EQ(bad["type"], "error");
  EXPECT_EQ(bad["field"], "interactive.target_fps");
}

// A still that took long (per pixel) is preceded next time by a preview at the standard preset,
// at the still's resolution and JPEG quality, not flagged still: the still stays owed and follows
// at once. A fast still, or a still at the standard preset however slow, has none.
TEST(Session, ASlowStillIsPrecededByAPreview) {
  Fixture f;
  f.open();
  f.send({{"id", 2}, {"type", "quality"}, {"still", {{"preset", "high"}, {"passes", 1}}}, {"idle_s", 0.25}});
  f.send({{"id", 3}, {"type", "size"}, {"width", 200}, {"height", 100}});
  std::int64_t id = 10;
  // Input, its draft frame, then idle: the frames taken until none is due, each acknowledged.
  const auto frames_after_input = [&](double still_seconds) {
    f.send({{"id", id++}, {"type", "orbit"}, {"azimuth", 1}});
    std::vector<FrameJob> out;
    for (int i = 0; i < 5; ++i) {
      if (!f.s.frame_due(f.now)) f.now += 300'000;  // idle
      if (!f.s.frame_due(f.now)) break;
      FrameJob j = f.s.take_frame(f.now);
      f.s.frame_rendered(j, (j.header.flags & 1) ? still_seconds : 0.01);
      f.send({{"id", id++}, {"type", "ack_frame"}, {"frame", j.header.frame}});
      out.push_back(std::move(j));
    }
    return out;
  };
  // No still measured yet: draft, still.
  auto fr = frames_after_input(5.0);
  ASSERT_EQ(fr.size(), 2u);
  EXPECT_EQ(fr[1].header.flags & (1 | 16), 1);
  // That still took 5 s (20,000 pixels): the next one is predicted slow.
  fr = frames_after_input(0.1);
  ASSERT_EQ(fr.size(), 3u);
  EXPECT_EQ(fr[0].header.flags & (1 | 16), 0);  // the drag's draft
  const FrameJob& preview = fr[1];
  EXPECT_EQ(preview.header.flags & (1 | 16), 16);
  EXPECT_EQ(preview.scene.quality.name, "standard");
  EXPECT_EQ(preview.header.resolution_percent, 100);
  EXPECT_EQ(preview.header.jpeg_quality, fr[2].header.jpeg_quality);
  EXPECT_EQ(fr[2].header.flags & (1 | 16), 1);
  EXPECT_EQ(fr[2].scene.quality.name, "high");
  // That still took 0.1 s: none.
  fr = frames_after_input(10.0);
  ASSERT_EQ(fr.size(), 2u);
  EXPECT_EQ(fr[1].header.flags & (1 | 16), 1);
  // 10 s, but the still is the standard preset: a preview would cost as much.
  f.send({{"id", id++}, {"type", "quality"}, {"still", {{"preset", "standard"}, {"passes", 1}}}});
  fr = frames_after_input(10.0);
  ASSERT_EQ(fr.size(), 2u);
  EXPECT_EQ(fr[1].header.flags & (1 | 16), 1);
  // New input after a preview: the still and its preview start again.
  f.send({{"id", id++}, {"type", "quality"}, {"still", {{"preset", "high"}, {"passes", 1}}}});
  frames_after_input(10.0);  // measures the high still: slow
  f.send({{"id", id++}, {"type", "orbit"}, {"azimuth", 1}});
  const FrameJob draft = f.s.take_frame(f.now);
  f.send({{"id", id++}, {"type", "ack_frame"}, {"frame", draft.header.frame}});
  f.now += 300'000;
  ASSERT_TRUE(f.s.frame_due(f.now));
  const FrameJob p1 = f.s.take_frame(f.now);
  EXPECT_EQ(p1.header.flags & 16, 16);
  f.send({{"id", id++}, {"type", "ack_frame"}, {"frame", p1.header.frame}});
  fr = frames_after_input(10.0);
  ASSERT_EQ(fr.size(), 3u);
  EXPECT_EQ(fr[1].header.flags & (1 | 16), 16);
  EXPECT_EQ(fr[2].header.flags & (1 | 16), 1);
}

// An export renders before anything owed and leaves the view's frames as they were: the still
// the view is owed is still owed after it, at the view's size.
TEST(Session, AnExportLeavesTheViewsFramesAsTheyWere) {
  Fixture f;
  EXPECT_EQ(f.send({{"id", 1}, {"type", "render_still"}, {"format", "png"}})["type"], "error");  // nothing open
  f.open();
  f.send({{"id", 2}, {"type", "size"}, {"width", 80}, {"height", 60}, {"device_pixel_ratio", 2}});
  const FrameJob draft = f.s.take_frame(f.now);
  EXPECT_EQ(draft.header.flags & 1, 0);
  f.send({{"id", 3}, {"type", "ack_frame"}, {"frame", draft.header.frame}});
  ASSERT_EQ(f.send({{"id", 4}, {"type", "render_still"}, {"format", "png"}})["type"], "ack");
  ASSERT_TRUE(f.s.frame_due(f.now));
  const FrameJob e = f.s.take_frame(f.now);
  EXPECT_EQ(e.header.flags & 15, 1 | 2 | 4 | 8);
  EXPECT_EQ(e.scene.width, 160);  // the view's size times its ratio
  EXPECT_EQ(e.scene.height, 120);
  EXPECT_EQ(e.scene.quality.name, "standard");
  f.send({{"id", 5}, {"type", "ack_frame"}, {"frame", e.header.frame}});
  EXPECT_FALSE(f.s.frame_due(f.now + 1000));  // one export, once
  ASSERT_TRUE(f.s.frame_due(f.now + 400'000));  // and the view's still is still owed
  const FrameJob still = f.s.take_frame(f.now + 400'000);
  EXPECT_EQ(still.header.flags & 15, 1 | 2);
  EXPECT_EQ(still.scene.width, 160);
}

TEST(Session, BadRequestsChangeNothing) {
  Fixture f;
  f.open();
  f.s.take_frame(f.now);
  f.send({{"id", 2}, {"type", "ack_frame"}, {"frame", 1}});
  const Camera before = f.s.scene().camera;
  const std::vector<json> bad = {
      {{"id", 3}, {"type", "camera"}, {"camera", {{"orbit", {{"azimuth", "left"}}}}}},
      {{"id", 4}, {"type", "transfer_function"}, {"transfer_function", {{"preset", "Nope"}}}},
      {{"id", 5}, {"type", "layout"}, {"layout", {{"progress", 1}}}},  // no cut yet
      {{"id", 6}, {"type", "zoom"}, {"factor", -2}},
      {{"id", 7}, {"type", "open_volume"}, {"name", "../../etc/passwd"}},
      {{"id", 8}, {"type", "set_scene"}, {"scene", {{"volume", "/etc/passwd"}}}},
  };
  for (const json& b : bad) EXPECT_EQ(f.send(b)["type"], "error") << b.dump();
  EXPECT_EQ(f.s.handle_text("{not json", f.now)["id"], nullptr);
  EXPECT_DOUBLE_EQ(f.s.scene().camera.position.y, before.position.y);
  EXPECT_FALSE(f.s.frame_due(f.now));  // no change, no frame
}

TEST(Session, CameraMovesAreExact) {
  Fixture f;
  f.open();
  const Camera c0 = f.s.scene().camera;
  const double d0 = length(c0.position - c0.focal_point);
  for (int i = 0; i < 4; ++i) f.send({{"id", 2 + i}, {"type", "orbit"}, {"azimuth", 90}});
  const Camera c1 = f.s.scene().camera;
  EXPECT_NEAR(length(c1.position - c0.position), 0, 1e-9 * d0);
  f.send({{"id", 6}, {"type", "orbit"}, {"azimuth", 90}});
  // Azimuth +90 from the front swings the camera to the patient's left (+x in LPS).
  EXPECT_NEAR(f.s.scene().camera.position.x - c0.focal_point.x, d0, 1e-6 * d0);
  f.send({{"id", 7}, {"type", "zoom"}, {"factor", 2}});
  const Camera c2 = f.s.scene().camera;
  EXPECT_NEAR(length(c2.position - c2.focal_point), d0 / 2, 1e-9 * d0);
  f.send({{"id", 8}, {"type", "pan"}, {"dx", 0.5}});
  EXPECT_NEAR(length(f.s.scene().camera.position - c2.position), length(f.s.scene().camera.focal_point - c2.focal_point), 1e-9);
}

// Camera moves report the view's axes in patient space (LPS): from the front (the start view) the
// screen's right is the patient's left (+x), up is superior (+z) and the view looks posterior
// (+y); after an orbit of 90 degrees (camera at the patient's left, looking right) the screen's
// right is posterior (+y) and its left anterior, as in a left lateral view.
TEST(Session, CameraMovesReportTheViewAxes) {
  Fixture f;
  const json open = f.send({{"id", 1}, {"type", "open_volume"}, {"name", "phantom:32"}});
  auto near = [](const json& v, std::array<double, 3> want) {
    for (int a = 0; a < 3; ++a)
      if (std::abs(v[a].get<double>() - want[a]) > 1e-9) return false;
    return true;
  };
  const json& v0 = open["result"]["view"];
  EXPECT_TRUE(near(v0["right"], {1, 0, 0})) << v0;
  EXPECT_TRUE(near(v0["up"], {0, 0, 1})) << v0;
  EXPECT_TRUE(near(v0["forward"], {0, 1, 0})) << v0;
  const json v1 = f.send({{"id", 2}, {"type", "orbit"}, {"azimuth", 90}})["result"]["view"];
  EXPECT_TRUE(near(v1["right"], {0, 1, 0})) << v1;
  EXPECT_TRUE(near(v1["forward"], {-1, 0, 0})) << v1;
  // Requests that do not move the camera say nothing of it.
  EXPECT_FALSE(f.send({{"id", 3}, {"type", "window"}, {"width", 400}, {"level", 40}})["result"].contains("view"));
}

TEST(Session, CutsLayoutAndPartsAnimateAndSaveRestore) {
  Fixture f;
  f.open();
  EXPECT_EQ(f.send({{"id", 2}, {"type", "cut"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", 4}}}}}})["result"]["parts"], 4);
  f.send({{"id", 3}, {"type", "layout"}, {"layout", {{"progress", 1}}}, {"animation_s", 0.5}});
  f.send({{"id", 4}, {"type", "parts"}, {"parts", {{{"part", 0}, {"visible", false}}}}});
  EXPECT_EQ(f.send({{"id", 5}, {"type", "parts"}, {"parts", {{{"part", 9}}}}})["field"], "parts[0].part");
  const FrameJob a = f.s.take_frame(f.now);
  ASSERT_EQ(a.scene.parts.size(), 4u);
  EXPECT_FALSE(a.scene.parts[0].visible);
  f.send({{"id", 6}, {"type", "ack_frame"}, {"frame", 1}});
  EXPECT_TRUE(f.s.frame_due(f.now + 100'000));  // still animating
  const FrameJob b = f.s.take_frame(f.now + 250'000);
  const FrameJob end = f.s.take_frame(f.now + 2'000'000);
  EXPECT_LT(std::abs(b.scene.parts[3].offset.z), std::abs(end.scene.parts[3].offset.z));
  // Save (once the animation is over) and restore into another session: the same parts.
  f.now += 5'000'000;
  const json saved = f.send({{"id", 7}, {"type", "get_scene"}})["result"]["scene"];
  Session other(f.catalog);
  EXPECT_EQ(other.handle_text(msg({{"id", 1}, {"type", "set_scene"}, {"scene", saved}}), f.now)["type"], "ack");
  const FrameJob r = other.take_frame(f.now);
  ASSERT_EQ(r.scene.parts.size(), 4u);
  EXPECT_NEAR(r.scene.parts[3].offset.z, end.scene.parts[3].offset.z, 1e-9);
  EXPECT_FALSE(r.scene.parts[0].visible);
  EXPECT_EQ(f.catalog->loads(), 1u);  // one volume for both sessions
}

// What the web client does on a click: pick the part under the pointer, then select it.
TEST(Session, PickThenSelectThePartUnderThePointer) {
  Fixture f;
  const json opened = f.send({{"id", 1}, {"type", "open_volume"}, {"name", "phantom:32"}});
  const json& hist = opened["result"]["histogram"];
  ASSERT_EQ(hist["bins"].size(), 128u);
  std::uint64_t total = 0;
  for (const auto& b : hist["bins"]) total += b.get<std::uint64_t>();
  EXPECT_GT(total, 0u);
  // Without parts the whole volume is picked (part -1, with the ray's opacity and the point where
  // it met the phantom, inside the volume's box); with slabs the view's centre is on one of them.
  const json whole = f.send({{"id", 2}, {"type", "pick"}, {"x", 0.5}, {"y", 0.5}})["result"];
  EXPECT_EQ(whole["part"], -1);
  EXPECT_GT(whole["opacity"].get<double>(), 0.5) << whole.dump();  // issue 20: it was 0 on an opaque pixel
  ASSERT_TRUE(whole.contains("point")) << whole.dump();
  const auto corners = f.s.scene().volume->geometry().corners();
  for (int a = 0; a < 3; ++a) {
    double lo = 1e300, hi = -1e300;
    for (const Vec3d& c : corners) lo = std::min(lo, c[a]), hi = std::max(hi, c[a]);
    EXPECT_GE(whole["point"][a].get<double>(), lo - 1e-6) << whole.dump();
    EXPECT_LE(whole["point"][a].get<double>(), hi + 1e-6) << whole.dump();
  }
  EXPECT_EQ(f.send({{"id", 8}, {"type", "pick"}, {"x", 0.0}, {"y", 0.0}})["result"]["opacity"], 0.0);
  f.send({{"id", 3}, {"type", "cut"}, {"cut", {{"slabs", {{"axis", "x"}, {"count", 3}}}}}});
  const json p = f.send({{"id", 4}, {"type", "pick"}, {"x", 0.5}, {"y", 0.5}})["result"];
  ASSERT_GE(p["part"].get<int>(), 0) << p.dump();
  EXPECT_EQ(p["name"].get<std::string>().empty(), false);
  // The corner of the view shows background.
  EXPECT_EQ(f.send({{"id", 5}, {"type", "pick"}, {"x", 0.0}, {"y", 0.0}})["result"]["part"], -1);
  EXPECT_EQ(f.send({{"id", 6}, {"type", "pick"}, {"x", 2}, {"y", 0}})["field"], "x");
  EXPECT_EQ(f.send({{"id", 7}, {"type", "layout"}, {"layout", {{"progress", 1}, {"select", {{"part", p["part"]}}}}}})["type"], "ack");
}

// A box cut-away: the box is part 0, its outside six more; hiding the box opens the view.
TEST(Session, BoxAndBlockCutsFromJson) {
  Fixture f;
  f.open();  // phantom:32, about 32 mm across, centred on the origin
  EXPECT_EQ(f.send({{"id", 2}, {"type", "cut"}, {"cut", {{"box", {{"center", {0, 0, 0}}, {"size", {10, 10, 10}}}}}}})["result"]["parts"], 7);
  const json scene = f.send({{"id", 3}, {"type", "get_scene"}})["result"]["scene"];
  // Saved as the live cut (the box first), and restorable with the cut live.
  EXPECT_EQ(scene["cut"]["box"]["size"], json({10.0, 10.0, 10.0}));
  EXPECT_EQ(scene["part_names"][0]["name"], "box 1");
  EXPECT_EQ(scene["parts"].size(), 7u);
  Session other(f.catalog);
  ASSERT_EQ(other.handle_text(msg({{"id", 1}, {"type", "set_scene"}, {"scene", scene}}), f.now)["type"], "ack");
  EXPECT_EQ(other.handle_text(msg({{"id", 2}, {"type", "layout"}, {"layout", {{"progress", 1}}}}), f.now)["type"], "ack");
  EXPECT_EQ(other.take_frame(f.now).scene.parts.size(), 7u);
  EXPECT_EQ(f.send({{"id", 4}, {"type", "cut"}, {"cut", {{"block", {{"start", {0, 0, 0}}, {"size", {8, 8, 8}}}}}}})["result"]["parts"].get<int>() >= 2, true);
  const json tilted = f.send({{"id", 5}, {"type", "cut"}, {"cut", {{"box", {{"center", {0, 0, 0}}, {"size", {10, 10, 10}},
                                                                      {"axes", {{0.6, 0.8, 0}, {-0.8, 0.6, 0}, {0, 0, 1}}}}}}}});
  EXPECT_EQ(tilted["result"]["parts"], 7);
  EXPECT_EQ(f.send({{"id", 6}, {"type", "cut"}, {"cut", {{"box", {{"center", {0, 0, 0}}, {"size", {10, -1, 10}}}}}}})["field"], "cut.box.size[1]");
  EXPECT_EQ(f.send({{"id", 7}, {"type", "cut"}, {"cut", {{"box", {{"center", {0, 0, 0}}, {"size", {1, 1, 1}},
                                                                   {"axes", {{1, 0, 0}, {1, 0, 0}, {0, 0, 1}}}}}}}})["field"], "cut.box.axes");
  EXPECT_EQ(f.send({{"id", 8}, {"type", "cut"}, {"cut", {{"block", {{"start", {0.5, 0, 0}}, {"size", {8, 8, 8}}}}}}})["field"], "cut.block");
}

// A restored scene with a cut stays live: the layout and parts requests work on it.
TEST(Session, ASceneWithACutCanBeLaidOutAfterSetScene) {
  Fixture f;
  const json doc = {{"volume", "phantom:32"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", 3}}}}},
                    {"layout", {{"progress", 1}}}, {"parts", {{{"part", 1}, {"visible", false}}}}};
  ASSERT_EQ(f.send({{"id", 1}, {"type", "set_scene"}, {"scene", doc}})["type"], "ack");
  const FrameJob a = f.s.take_frame(f.now);
  ASSERT_EQ(a.scene.parts.size(), 3u);
  EXPECT_FALSE(a.scene.parts[1].visible);
  EXPECT_GT(std::abs(a.scene.parts[2].offset.z), 1.0);  // laid out at once, not animated from rest
  EXPECT_EQ(f.send({{"id", 2}, {"type", "layout"}, {"layout", {{"progress", 0}}}})["type"], "ack");
  EXPECT_EQ(f.send({{"id", 3}, {"type", "parts"}, {"parts", {{{"part", 1}, {"visible", true}}}}})["type"], "ack");
}

// Sessions opening one file at once share one load and one resident copy; a load that fails
// fails for every waiter, and a later open tries again.
TEST(Catalog, ConcurrentOpensOfOneFileLoadItOnce) {
  const std::string dir = test::kMricron;
  CUTAWAY_REQUIRE_FILE(dir + "ch2better.nii.gz", "mricron-data");
  Catalog c(dir);
  std::vector<VolumePtr> got(6);
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < got.size(); ++i) threads.emplace_back([&, i] { got[i] = c.open("ch2better.nii.gz"); });
  for (auto& t : threads) t.join();
  for (const auto& v : got) EXPECT_EQ(v.get(), got[0].get());
  EXPECT_EQ(c.loads(), 1u);
  EXPECT_EQ(c.resident_bytes(), got[0]->bytes());

  namespace fs = std::filesystem;
  const fs::path bad = fs::temp_directory_path() / "cutaway-catalog-bad";
  fs::create_directories(bad);
  std::ofstream(bad / "broken.nii") << std::string(400, 'x');
  Catalog b(bad.string());
  std::atomic<int> errors{0};
  threads.clear();
  for (int i = 0; i < 4; ++i) threads.emplace_back([&] {
    try {
      b.open("broken.nii");
    } catch (const std::exception&) {
      ++errors;
    }
  });
  for (auto& t : threads) t.join();
  EXPECT_EQ(errors.load(), 4);
  EXPECT_THROW(b.open("broken.nii"), std::exception);  // not stuck as "loading"
  fs::remove_all(bad);
}

TEST(Catalog, AnOpenPastTheMemoryBudgetIsRefused) {
  // phantom:64 is 64^3 i16 = 0.5 MiB, and makes it through two float fields: 2.5 MiB at its
  // peak. A budget of 3.4 MiB holds one held volume and a read beside it, not two and a read.
  Catalog c("", std::uint64_t(3.4 * (1 << 20)));
  VolumePtr a = c.open("phantom:64");
  VolumePtr b = c.open("phantom:65");
  EXPECT_THROW(c.open("phantom:66"), VolumeError);
  a.reset();  // one let go: room again
  EXPECT_NO_THROW(c.open("phantom:66"));
}

// Reads at once count their peaks together: of eight concurrent phantom reads under a budget
// that holds two peaks, the reserved memory never passes the budget (the refused ones say so).
TEST(Catalog, ConcurrentReadsReserveTheirPeaksWithinTheBudget) {
  const std::uint64_t peak = 5 * (std::uint64_t(48 * 48 * 48) * 2);  // phantom:48's result and its float fields
  Catalog c("", 2 * peak + peak / 2);
  std::atomic<int> ok{0}, refused{0};
  std::vector<std::thread> t;
  for (int i = 0; i < 8; ++i)
    t.emplace_back([&, i] {
      try {
        VolumePtr v = c.open("phantom:48x48x" + std::to_string(48 - i));
        ++ok;
        std::this_thread::sleep_for(std::chrono::milliseconds(50));  // held a moment
      } catch (const VolumeError& e) {
        EXPECT_NE(std::string(e.what()).find("over this server's budget"), std::string::npos) << e.what();
        ++refused;
      }
    });
  for (auto& th : t) th.join();
  EXPECT_EQ(ok + refused, 8);
  EXPECT_GE(ok, 1);
  EXPECT_GE(refused, 1) << "eight peaks cannot fit a budget of two and a half";
}

// A decompression bomb: a few hundred KiB of .nii.gz whose header declares 256 MiB of voxels (all
// there, zeros). A server with a 16 MiB budget refuses it from the header, before allocating or
// inflating, and quickly; a phantom past the budget likewise.
TEST(Catalog, AVolumeLargerThanTheBudgetIsRefusedBeforeItIsRead) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("cutaway-bomb-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  {
    std::vector<char> head(352, 0);
    const std::int32_t sz = 348;
    std::memcpy(&head[0], &sz, 4);
    const std::int16_t dim[8] = {3, 1024, 1024, 256, 1, 1, 1, 1}, type = 2, bits = 8;  // u8
    std::memcpy(&head[40], dim, 16);
    std::memcpy(&head[70], &type, 2);
    std::memcpy(&head[72], &bits, 2);
    const float pixdim[8] = {1, 1, 1, 1, 1, 1, 1, 1}, vox = 352;
    std::memcpy(&head[76], pixdim, 32);
    std::memcpy(&head[108], &vox, 4);
    std::memcpy(&head[344], "n+1\0", 4);
    gzFile f = gzopen((dir / "bomb.nii.gz").c_str(), "wb9");
    gzwrite(f, head.data(), unsigned(head.size()));
    const std::vector<char> zeros(1 << 20, 0);
    for (int i = 0; i < 256; ++i) gzwrite(f, zeros.data(), unsigned(zeros.size()));
    gzclose(f);
  }
  EXPECT_LT(fs::file_size(dir / "bomb.nii.gz"), std::uintmax_t(2) << 20);
  Catalog c(dir.string(), std::uint64_t(16) << 20);
  const auto t0 = std::chrono::steady_clock::now();
  try {
    c.open("bomb.nii.gz");
    ADD_FAILURE() << "the bomb was loaded";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("limit"), std::string::npos) << e.what();
  }
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(500));
  EXPECT_EQ(c.resident_bytes(), 0u);
  EXPECT_THROW(c.open("phantom:1024"), VolumeError);  // 2 GiB of i16: refused as a file would be
  EXPECT_NO_THROW(c.open("phantom:64"));
  fs::remove_all(dir);
}

// A kept volume is the file's only while the file is as it was read: a data file replaced
// (renamed over), rewritten (a later modification time) or removed since is read again on the
// next open (removed: not found), while a session holding the old copy keeps it; an unchanged
// file is not read again.
TEST(Catalog, AKeptVolumeWhoseFilesChangedIsReadAgain) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("cutaway-catalog-stale-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const auto raw = [&](char value, const fs::path& p) { std::ofstream(p, std::ios::binary) << std::string(64, value); };
  std::ofstream(dir / "a.mhd") << "ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = a.raw\n";
  raw(1, dir / "a.raw");
  Catalog c(dir.string());
  const VolumePtr v1 = c.open("a.mhd");
  EXPECT_EQ(v1->value(3, 3, 3), 1);
  EXPECT_EQ(c.open("a.mhd").get(), v1.get());
  EXPECT_EQ(c.loads(), 1u);

  raw(2, dir / "a.raw.new");
  fs::rename(dir / "a.raw.new", dir / "a.raw");  // replaced
  const VolumePtr v2 = c.open("a.mhd");
  EXPECT_EQ(c.loads(), 2u);
  EXPECT_EQ(v2->value(3, 3, 3), 2);
  EXPECT_EQ(v1->value(3, 3, 3), 1);  // the holder's copy is untouched

  raw(3, dir / "a.raw");  // rewritten in place, same size; its time set later, as a later write's
  fs::last_write_time(dir / "a.raw", fs::last_write_time(dir / "a.raw") + std::chrono::seconds(2));
  EXPECT_EQ(c.open("a.mhd")->value(0, 0, 0), 3);
  EXPECT_EQ(c.loads(), 3u);
  EXPECT_EQ(c.open("a.mhd")->value(0, 0, 0), 3);
  EXPECT_EQ(c.loads(), 3u);  // unchanged since: not read again

  fs::remove(dir / "a.raw");
  try {
    c.open("a.mhd");
    ADD_FAILURE() << "a volume whose data file was removed still opened";
  } catch (const VolumeError& e) {
    EXPECT_EQ(e.kind(), VolumeError::Kind::NotFound) << e.what();
  }
  EXPECT_EQ(v2->value(3, 3, 3), 2);
  fs::remove_all(dir);
}

// Error texts name files as clients name them (relative to the data directory), never by the
// server's own folders.
TEST(Session, ErrorsNameFilesRelativeToTheDataDirectory) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("cutaway-session-names-" + std::to_string(::getpid()));
  fs::create_directories(dir / "sub");
  std::ofstream(dir / "sub" / "broken.nii") << std::string(400, 'x');
  std::ofstream(dir / "a.mhd") << "NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = gone.raw\n";
  Session s(std::make_shared<Catalog>(dir.string()));
  for (const char* name : {"sub/broken.nii", "a.mhd"}) {
    const json e = s.handle_text(json{{"id", 1}, {"type", "open_volume"}, {"name", name}}.dump(), 1000);
    ASSERT_EQ(e["type"], "error") << e.dump();
    const std::string m = e["message"];
    EXPECT_EQ(m.find(fs::canonical(dir).string()), std::string::npos) << m;
    EXPECT_EQ(m.find(fs::temp_directory_path().string()), std::string::npos) << m;
  }
  const json e = s.handle_text(json{{"id", 2}, {"type", "open_volume"}, {"name", "a.mhd"}}.dump(), 2000);
  EXPECT_EQ(e["message"].get<std::string>().rfind("a.mhd: gone.raw: file not found", 0), 0u) << e.dump();
  fs::remove_all(dir);
}

TEST(Catalog, NamesResolveOnlyInsideTheDataDirectory) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / "cutaway-catalog-test";
  fs::create_directories(dir / "sub");
  std::ofstream(dir / "sub" / "a.nii") << "x";
  std::ofstream(dir / "notes.txt") << "x";
  Catalog c(dir.string());
  EXPECT_NO_THROW(c.resolve("sub/a.nii"));
  EXPECT_THROW(c.resolve("../a.nii"), InvalidArgument);
  EXPECT_THROW(c.resolve("sub/../../etc/passwd.nii"), InvalidArgument);
  EXPECT_THROW(c.resolve("/etc/hosts.nii"), InvalidArgument);
  EXPECT_THROW(c.resolve("notes.txt"), InvalidArgument);
  const auto list = c.list();
  ASSERT_GE(list.size(), 3u);
  EXPECT_EQ(list[0].name, "sub/a.nii");
  EXPECT_THROW(c.open("sub/a.nii"), Error);  // not a real NIfTI: a clear error, no crash
  fs::remove_all(dir);
}


// Issue 20: a scene no frame could draw is refused when the request arrives, never at render
// time. Nine parts with nine different transfer functions (a frame holds eight) is refused with a
// field error and changes nothing; eight are accepted.
TEST(Session, MoreTransferFunctionsThanAFrameHoldsAreRefusedAtReceipt) {
  Fixture f;
  f.open();
  ASSERT_EQ(f.send({{"id", 2}, {"type", "cut"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", 9}}}}}})["result"]["parts"], 9);
  auto looks = [](int n) {
    json parts = json::array();
    for (int i = 0; i < n; ++i)
      parts.push_back({{"part", i}, {"transfer_function", {{"preset", "MIP"}, {"window", {{"width", 10 + i}, {"level", 5}}}}}});
    return parts;
  };
  const std::uint64_t before = f.s.version();
  const json e = f.send({{"id", 3}, {"type", "parts"}, {"parts", looks(9)}});
  ASSERT_EQ(e["type"], "error") << e.dump();
  EXPECT_EQ(e["field"], "parts");
  EXPECT_NE(e["message"].get<std::string>().find("at most 8"), std::string::npos) << e.dump();
  EXPECT_EQ(f.s.version(), before);  // nothing changed
  for (const ScenePart& p : f.s.scene().parts) EXPECT_FALSE(p.transfer_function);
  // Seven parts' own tables plus the scene's: eight, drawable.
  ASSERT_EQ(f.send({{"id", 4}, {"type", "parts"}, {"parts", looks(7)}})["type"], "ack");
  // A scene-wide change that would make a ninth table is refused too, and undone.
  const json scene_tf = f.send({{"id", 5}, {"type", "parts"}, {"parts", json::array({{{"part", 7}, {"transfer_function", {{"preset", "MinIP"}}}}})}});
  ASSERT_EQ(scene_tf["type"], "error") << scene_tf.dump();
  EXPECT_EQ(f.send({{"id", 6}, {"type", "parts"}, {"parts", json::array({{{"part", 7}, {"visible", false}}})}})["type"], "ack");
  // The scene document too: set_scene with nine is refused before anything is replaced.
  json doc = {{"volume", "phantom:32"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", 9}}}}}, {"parts", looks(9)}};
  const json s = f.send({{"id", 7}, {"type", "set_scene"}, {"scene", doc}});
  ASSERT_EQ(s["type"], "error") << s.dump();
  EXPECT_EQ(s["field"], "scene.parts");
}

// A frame that fails for a reason not knowable at receipt is told once per cause, and the session
// renders nothing more until new input (the storm: an animation re-failing every frame).
TEST(Session, AFailedFramePausesTheSessionAndItsCauseIsToldOnce) {
  Fixture f;
  f.open();
  EXPECT_TRUE(f.s.frame_failed(f.s.take_frame(f.now).header.frame, "out of memory"));  // told
  EXPECT_FALSE(f.s.frame_due(f.now + 10'000'000));  // not retried, not even as a still
  f.send({{"id", 2}, {"type", "orbit"}, {"azimuth", 1}});
  ASSERT_TRUE(f.s.frame_due(f.now));  // new input: tried again
  EXPECT_FALSE(f.s.frame_failed(f.s.take_frame(f.now).header.frame, "out of memory"));  // same cause: not told again
  EXPECT_FALSE(f.s.frame_due(f.now));
  f.send({{"id", 3}, {"type", "orbit"}, {"azimuth", 1}});
  EXPECT_TRUE(f.s.frame_failed(f.s.take_frame(f.now).header.frame, "device lost"));  // a new cause is news
  f.send({{"id", 4}, {"type", "orbit"}, {"azimuth", 1}});
  f.s.take_frame(f.now);
  f.s.frame_delivered();  // a good frame in between: the old cause is news again
  f.send({{"id", 5}, {"type", "ack_frame"}, {"frame", 4}});
  f.send({{"id", 6}, {"type", "orbit"}, {"azimuth", 1}});
  EXPECT_TRUE(f.s.frame_failed(f.s.take_frame(f.now).header.frame, "device lost"));
  // A cancelled frame (cause empty) is neither told nor a pause.
  f.send({{"id", 7}, {"type", "orbit"}, {"azimuth", 1}});
  EXPECT_FALSE(f.s.frame_failed(f.s.take_frame(f.now).header.frame));
  f.send({{"id", 8}, {"type", "render_still"}});
  EXPECT_TRUE(f.s.frame_due(f.now));
}

// `render_still` is honoured whatever `idle` is (3600 s is the documented top): it used to wait until
// the steady clock itself passed `idle`, so 2200 s on a machine up for 36 minutes sent nothing.
TEST(Session, StillWorksForEveryIdle) {
  for (const double idle : {0.0, 0.3, 2200.0, 3600.0}) {
    Fixture f;
    f.open();
    ASSERT_EQ(f.send({{"id", 2}, {"type", "quality"}, {"still", {{"passes", 1}}}, {"idle_s", idle}})["type"], "ack");
    f.s.take_frame(f.now);
    f.send({{"id", 3}, {"type", "ack_frame"}, {"frame", 1}});
    f.send({{"id", 4}, {"type", "render_still"}});
    ASSERT_TRUE(f.s.frame_due(f.now)) << "idle " << idle;
    const FrameJob still = f.s.take_frame(f.now);
    EXPECT_EQ(still.header.flags & 1, 1) << "idle " << idle;
    EXPECT_EQ(still.scene.quality.name, "standard");
    f.send({{"id", 5}, {"type", "ack_frame"}, {"frame", 2}});
    EXPECT_FALSE(f.s.frame_due(f.now + 1000)) << "one still, idle " << idle;
  }
}

// Found by the chaos test: zooming out by 100x again and again took the camera past 1e9 mm, and
// every frame then failed. A move that would leave the camera's range is refused and undone.
TEST(Session, AMoveThatWouldLeaveTheCamerasRangeIsRefused) {
  Fixture f;
  f.open();
  int refused = 0;
  for (int i = 0; i < 12; ++i) {
    const json r = f.send({{"id", 10 + i}, {"type", "zoom"}, {"factor", 0.01}});
    if (r["type"] == "error") {
      ++refused;
      EXPECT_EQ(r["field"], "factor") << r.dump();
    }
  }
  EXPECT_GT(refused, 0);
  EXPECT_NO_THROW(validate(f.s.scene().camera));
  for (int i = 0; i < 12; ++i) f.send({{"id", 30 + i}, {"type", "zoom"}, {"factor", 1000}});
  EXPECT_NO_THROW(validate(f.s.scene().camera)) << "nor so close that focal point and position meet";
  for (int i = 0; i < 30; ++i) f.send({{"id", 50 + i}, {"type", "pan"}, {"dx", 100}});
  EXPECT_NO_THROW(validate(f.s.scene().camera));
  EXPECT_NO_THROW(f.s.take_frame(f.now));
}

// Issue 20: a `cut` at rest (no explode factor) streamed identical frames for the animation's
// length; a layout that moves nothing is no animation: one frame, then the still.
TEST(Session, ACutAtRestIsOneFrameNotABurst) {
  Fixture f;
  f.open();
  f.s.take_frame(f.now);
  f.send({{"id", 2}, {"type", "ack_frame"}, {"frame", 1}});
  ASSERT_EQ(f.send({{"id", 3}, {"type", "cut"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", 4}}}}}})["type"], "ack");
  ASSERT_TRUE(f.s.frame_due(f.now));
  f.s.take_frame(f.now);
  f.send({{"id", 4}, {"type", "ack_frame"}, {"frame", 2}});
  EXPECT_FALSE(f.s.frame_due(f.now + 50'000)) << "no burst of identical frames";
  // A layout that moves the parts does animate.
  ASSERT_EQ(f.send({{"id", 5}, {"type", "layout"}, {"layout", {{"progress", 1}}}, {"animation_s", 0.5}})["type"], "ack");
  f.s.take_frame(f.now);
  f.send({{"id", 6}, {"type", "ack_frame"}, {"frame", 3}});
  EXPECT_TRUE(f.s.frame_due(f.now + 50'000)) << "moving parts stream frames";
}

// Field paths are rooted at the request (issue 20): the parser's, the session's and the kernels'
// errors alike, with the kernels' "cut.labels: " prefix moved from the text into the field.
TEST(Session, ErrorFieldsAreRootedAtTheRequest) {
  Fixture f;
  const json none = f.send({{"id", 1}, {"type", "orbit"}, {"azimuth", 5}});
  EXPECT_EQ(none["field"], "") << none.dump();  // no volume: the request as a whole
  f.open();
  const auto field = [&](json j) { return f.send(std::move(j)); };
  json e = field({{"id", 2}, {"type", "zoom"}, {"factor", 0}});
  EXPECT_EQ(e["field"], "factor");
  e = field({{"id", 3}, {"type", "cut"}, {"cut", {{"labels", true}}}});
  EXPECT_EQ(e["field"], "cut.labels") << e.dump();
  EXPECT_EQ(e["message"], "no label map given");
  e = field({{"id", 4}, {"type", "set_scene"}, {"scene", {{"volume", "phantom:32"}, {"cut", {{"labels", true}}}}}});
  EXPECT_EQ(e["field"], "scene.cut.labels") << e.dump();
  EXPECT_EQ(e["message"], "no label map given");
  e = field({{"id", 5}, {"type", "set_scene"}, {"scene", {{"volume", "phantom:0"}}}});
  EXPECT_EQ(e["field"], "scene.volume") << e.dump();
  ASSERT_EQ(field({{"id", 6}, {"type", "cut"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", 2}}}}}})["type"], "ack");
  e = field({{"id", 7}, {"type", "parts"},
             {"parts", {{{"part", 1}, {"transfer_function", {{"opacity", {{0, 0}, {1, 2}}}, {"color", {{0, 1, 1, 1}}}}}}}}});
  EXPECT_EQ(e["field"], "parts[0].transfer_function.opacity[1][1]") << e.dump();
  e = field({{"id", 8}, {"type", "layout"}, {"layout", {{"select", {{"part", 9}}}}}});
  EXPECT_EQ(e["field"].get<std::string>().rfind("layout", 0), 0u) << e.dump();
  for (const json& r : {none, e})
    EXPECT_EQ(r["message"].get<std::string>().find("layout.layout"), std::string::npos) << r.dump();
}

// The selected part is drawn tinted (its colours a third of the way to amber) in the frames, and
// only there: the scene document keeps the look the client set; deselecting drops the tint.
TEST(Session, TheSelectedPartIsTintedInTheFramesOnly) {
  Fixture f;
  f.open();
  ASSERT_EQ(f.send({{"id", 2}, {"type", "cut"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", 3}}}}}})["result"]["parts"], 3);
  ASSERT_EQ(f.send({{"id", 3}, {"type", "layout"}, {"layout", {{"progress", 1}, {"select", {{"part", 1}}}}}, {"animation_s", 0}})["type"], "ack");
  const FrameJob j = f.s.take_frame(f.now);
  ASSERT_EQ(j.scene.parts.size(), 3u);
  EXPECT_FALSE(j.scene.parts[0].transfer_function);
  EXPECT_FALSE(j.scene.parts[2].transfer_function);
  ASSERT_TRUE(j.scene.parts[1].transfer_function);
  const TransferFunction& base = j.scene.transfer_function;
  const TransferFunction& tinted = *j.scene.parts[1].transfer_function;
  ASSERT_EQ(tinted.color.size(), base.color.size());
  for (std::size_t i = 0; i < base.color.size(); ++i) {
    const Vec3d want = base.color[i].rgb * (2.0 / 3) + Vec3d{1.0, 0.78, 0.25} * (1.0 / 3);
    EXPECT_NEAR(tinted.color[i].rgb.x, want.x, 1e-12);
    EXPECT_NEAR(tinted.color[i].rgb.z, want.z, 1e-12);
  }
  EXPECT_EQ(tinted.opacity.size(), base.opacity.size());  // the same opacity: only the colour
  const json doc = f.send({{"id", 4}, {"type", "get_scene"}})["result"]["scene"];
  EXPECT_EQ(doc.dump().find("(selected)"), std::string::npos) << doc["parts"].dump();
  f.send({{"id", 5}, {"type", "ack_frame"}, {"frame", j.header.frame}});
  ASSERT_EQ(f.send({{"id", 6}, {"type", "layout"}, {"layout", {{"progress", 1}}}, {"animation_s", 0}})["type"], "ack");
  const FrameJob k = f.s.take_frame(f.now);
  for (const ScenePart& p : k.scene.parts) EXPECT_FALSE(p.transfer_function);
}

// Issue 21: a selection made among one cut's parts (or another volume's) never fails a later
// cut ("layout.select: no part 7 (there are 4)").
TEST(Session, AStaleSelectionNeverFailsACut) {
  Fixture f;
  f.open();
  const auto slabs = [&](int id, int n) {
    return f.send({{"id", id}, {"type", "cut"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", n}}}}}});
  };
  ASSERT_EQ(slabs(2, 8)["result"]["parts"], 8);
  ASSERT_EQ(f.send({{"id", 3}, {"type", "layout"}, {"layout", {{"select", {{"part", 7}}}}}})["type"], "ack");
  const json fewer = slabs(4, 4);
  ASSERT_EQ(fewer["type"], "ack") << fewer.dump();
  EXPECT_FALSE(f.send({{"id", 5}, {"type", "get_scene"}})["result"]["scene"]["layout"].contains("select"));
  ASSERT_EQ(slabs(6, 8)["type"], "ack");
  ASSERT_EQ(f.send({{"id", 7}, {"type", "layout"}, {"layout", {{"select", {{"part", 6}}}}}})["type"], "ack");
  ASSERT_EQ(f.send({{"id", 8}, {"type", "open_volume"}, {"name", "phantom:24"}})["type"], "ack");
  const json after = slabs(9, 2);
  EXPECT_EQ(after["type"], "ack") << after.dump();
}

// Issue 21: list_volumes tells label maps from images: mricron's atlases by their NIfTI intent
// (NIFTI_INTENT_LABEL, also HarvardOxford's with no table beside it), any file by a table beside
// it (an NRRD here), the MRI templates and the phantoms as volumes.
TEST(Session, ListVolumesTellsLabelMapsFromImages) {
  namespace fs = std::filesystem;
  const std::string dir = test::kMricron;
  CUTAWAY_REQUIRE_FILE(dir + "HarvardOxford-cort-maxprob-thr0-1mm.nii.gz", "mricron-data");
  Session s{std::make_shared<Catalog>(dir)};
  const json list = s.handle_text(msg({{"id", 1}, {"type", "list_volumes"}}), 1000)["result"]["volumes"];
  std::map<std::string, std::string> kind;
  for (const json& v : list) kind[v["name"]] = v["kind"];
  for (const char* atlas : {"aal.nii.gz", "AICHAmc.nii.gz", "brodmann.nii.gz", "HarvardOxford-cort-maxprob-thr0-1mm.nii.gz",
                            "JHU-WhiteMatter-labels-1mm.nii.gz", "inia19-NeuroMaps.nii.gz", "jhu189.nii.gz"})
    EXPECT_EQ(kind[atlas], "labels") << atlas;
  for (const char* image : {"ch2.nii.gz", "ch2better.nii.gz", "inia19-t1-brain.nii.gz", "phantom:128"})
    EXPECT_EQ(kind[image], "volume") << image;

  const fs::path dir2 = fs::temp_directory_path() / ("cutaway-kinds-" + std::to_string(::getpid()));
  fs::remove_all(dir2);
  fs::create_directories(dir2);
  const std::string nrrd = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n\n" + std::string(8, '\1');
  for (const char* name : {"seg.nrrd", "mri.nrrd"}) std::ofstream(dir2 / name, std::ios::binary) << nrrd;
  std::ofstream(dir2 / "seg.txt") << "1 Liver 200 100 50 255\n";
  Session t{std::make_shared<Catalog>(dir2.string())};
  kind.clear();
  const json listed2 = t.handle_text(msg({{"id", 1}, {"type", "list_volumes"}}), 1000);
  for (const json& v : listed2["result"]["volumes"]) kind[v["name"]] = v["kind"];
  EXPECT_EQ(kind["seg.nrrd"], "labels") << listed2.dump();
  EXPECT_EQ(kind["mri.nrrd"], "volume");
  fs::remove_all(dir2);
}

// Issue 21: a label map's table names its parts (aal.nii.txt beside aal.nii.gz): in the scene's
// part names and in pick; slabs of them keep their suffix.
TEST(Session, AnAtlasTableNamesTheLabelParts) {
  const std::string dir = test::kMricron;
  CUTAWAY_REQUIRE_FILE(dir + "aal.nii.txt", "mricron-data");
  Session s{std::make_shared<Catalog>(dir)};
  std::uint64_t now = 1'000'000;
  const auto send = [&](json j) { return s.handle_text(msg(std::move(j)), now += 1000); };
  const json opened = send({{"id", 1}, {"type", "open_volume"}, {"name", "ch2.nii.gz"}, {"labels", "aal.nii.gz"}});
  ASSERT_EQ(opened["type"], "ack") << opened.dump();
  // The ack lists the map's labels with the table's names before any cut (AAL: 116 regions,
  // 1 Precentral_L ... 116 Vermis_10; its table has no colours).
  const json& listed = opened["result"]["labels"];
  ASSERT_EQ(listed.size(), 116u);
  EXPECT_EQ(listed[0]["label"], 1);
  EXPECT_EQ(listed[0]["name"], "Precentral_L");
  EXPECT_EQ(listed[115]["label"], 116);
  EXPECT_EQ(listed[115]["name"], "Vermis_10");
  for (const json& l : listed) {
    EXPECT_GT(l["voxels"].get<long>(), 0) << l.dump();
    EXPECT_FALSE(l.contains("color")) << l.dump();
  }
  EXPECT_FALSE(opened["result"].contains("labels_total"));
  ASSERT_EQ(send({{"id", 2}, {"type", "cut"}, {"cut", {{"labels", {{1, 2}, {116}}}}}})["result"]["parts"], 2);
  json names = send({{"id", 3}, {"type", "get_scene"}})["result"]["scene"]["part_names"];
  ASSERT_EQ(names.size(), 2u) << names.dump();
  EXPECT_EQ(names[0]["name"], "Precentral_L, Precentral_R");
  EXPECT_EQ(names[1]["name"], "Vermis_10");
  ASSERT_EQ(send({{"id", 4}, {"type", "cut"}, {"cut", {{"labels", true}, {"slabs", {{"axis", "z"}, {"count", 2}}}}}})["type"], "ack");
  names = send({{"id", 5}, {"type", "get_scene"}})["result"]["scene"]["part_names"];
  bool slab = false;
  for (const json& n : names) {
    EXPECT_EQ(n["name"].get<std::string>().find("label "), std::string::npos) << n.dump();
    slab = slab || n["name"].get<std::string>().find("Precentral_L / slab") == 0;
  }
  EXPECT_TRUE(slab) << names.dump();
  // A volume opened without that label map lists no labels.
  const json plain = send({{"id", 6}, {"type", "open_volume"}, {"name", "ch2.nii.gz"}});
  ASSERT_EQ(plain["type"], "ack");
  EXPECT_FALSE(plain["result"].contains("labels")) << plain["result"].dump().substr(0, 300);
}

// A Slicer colour table beside a label map: the ack lists the labels the map holds (not the
// table's others) with their voxel counts, names and colours; set_scene's ack lists them too.
TEST(Session, TheOpenAckListsTheLabelMapsLabelsWithTheirTableColours) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("cutaway-label-list-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string header = "ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = ";
  std::ofstream(dir / "d.mhd") << header << "d.raw\n";
  std::ofstream(dir / "d.raw", std::ios::binary) << std::string(64, char(40));
  std::string lab(64, char(0));
  for (int i = 0; i < 10; ++i) lab[i] = 3;   // 10 voxels of label 3
  for (int i = 20; i < 26; ++i) lab[i] = 7;  // 6 of label 7
  std::ofstream(dir / "lab.mhd") << header << "lab.raw\n";
  std::ofstream(dir / "lab.raw", std::ios::binary) << lab;
  std::ofstream(dir / "lab.ctbl") << "# Slicer colour table\n0 background 0 0 0 0\n3 Liver 255 0 0 255\n7 Spleen 0 51 255 255\n9 Absent 1 2 3 255\n";
  Session s{std::make_shared<Catalog>(dir.string())};
  std::uint64_t now = 1'000'000;
  const auto send = [&](json j) { return s.handle_text(msg(std::move(j)), now += 1000); };
  for (const json& r : {send({{"id", 1}, {"type", "open_volume"}, {"name", "d.mhd"}, {"labels", "lab.mhd"}}),
                        send({{"id", 2}, {"type", "set_scene"}, {"scene", {{"volume", "d.mhd"}, {"labels", "lab.mhd"}}}})}) {
    ASSERT_EQ(r["type"], "ack") << r.dump();
    const json& l = r["result"]["labels"];
    ASSERT_EQ(l.size(), 2u) << l.dump();
    EXPECT_EQ(l[0], json::parse(R"({"label": 3, "voxels": 10, "name": "Liver", "color": [1.0, 0.0, 0.0]})"));
    EXPECT_EQ(l[1]["label"], 7);
    EXPECT_EQ(l[1]["voxels"], 6);
    EXPECT_EQ(l[1]["name"], "Spleen");
    ASSERT_EQ(l[1]["color"].size(), 3u);
    EXPECT_NEAR(l[1]["color"][1].get<double>(), 0.2, 1e-12);
  }
  // The parts take the table's colours (colors: "table"), one its own, then the tables' again.
  EXPECT_EQ(send({{"id", 3}, {"type", "parts"}, {"colors", "table"}})["field"], "colors");  // no cut yet
  ASSERT_EQ(send({{"id", 4}, {"type", "cut"}, {"cut", {{"labels", true}}}})["type"], "ack");
  const auto part_colors = [&] {
    std::map<std::string, json> out;
    const json sc = send({{"id", 5}, {"type", "get_scene"}})["result"]["scene"];
    for (std::size_t i = 0; i < sc["parts"].size(); ++i)
      out[sc["part_names"][i]["name"].get<std::string>()] = sc["parts"][i].value("color", json());
    return out;
  };
  ASSERT_EQ(send({{"id", 6}, {"type", "parts"}, {"colors", "table"}})["type"], "ack");
  auto c = part_colors();
  ASSERT_EQ(c.size(), 2u);
  EXPECT_EQ(c["Liver"], json::parse("[1.0, 0.0, 0.0]"));
  ASSERT_EQ(c["Spleen"].size(), 3u);
  EXPECT_NEAR(c["Spleen"][1].get<double>(), 0.2, 1e-12);
  // The selected part's frames tint its own colour (the scene keeps it).
  ASSERT_EQ(send({{"id", 7}, {"type", "layout"}, {"layout", {{"select", {{"label", 3}}}}}})["type"], "ack");
  const Scene framed = s.take_frame(now).scene;
  for (const ScenePart& p : framed.parts)
    if (p.name == "Liver") {
      ASSERT_TRUE(p.color);
      EXPECT_NEAR(p.color->x, 1.0, 1e-12);
      EXPECT_NEAR(p.color->y, Session::kHighlightMix * Session::kHighlightColor.y, 1e-12);
      EXPECT_FALSE(p.transfer_function) << "no table more for the tint";
    }
  EXPECT_EQ(part_colors()["Liver"], json::parse("[1.0, 0.0, 0.0]"));
  ASSERT_EQ(send({{"id", 8}, {"type", "parts"}, {"parts", {{{"label", 7}, {"color", {0.0, 1.0, 0.0}}}}}})["type"], "ack");
  EXPECT_EQ(part_colors()["Spleen"], json::parse("[0.0, 1.0, 0.0]"));
  EXPECT_EQ(send({{"id", 9}, {"type", "parts"}, {"parts", {{{"label", 7}, {"color", {2.0, 0.0, 0.0}}}}}})["field"], "parts[0].color[0]");
  EXPECT_EQ(send({{"id", 10}, {"type", "parts"}, {"colors", "rainbow"}})["field"], "colors");
  ASSERT_EQ(send({{"id", 11}, {"type", "parts"}, {"parts", {{{"label", 7}, {"color", nullptr}}}}})["type"], "ack");
  EXPECT_TRUE(part_colors()["Spleen"].is_null());
  ASSERT_EQ(send({{"id", 12}, {"type", "parts"}, {"colors", "none"}})["type"], "ack");
  EXPECT_TRUE(part_colors()["Liver"].is_null());
  fs::remove_all(dir);
}

// A label the table gives no colour (or a map without a table) takes a palette colour, distinct
// from its neighbours', the same every time.
TEST(Session, PartsWithoutATableColourTakeAPaletteColour) {
  Fixture f;
  ASSERT_EQ(f.send({{"id", 1}, {"type", "open_volume"}, {"name", "phantom:32"}})["type"], "ack");
  ASSERT_EQ(f.send({{"id", 2}, {"type", "cut"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", 3}}}}}})["type"], "ack");
  ASSERT_EQ(f.send({{"id", 3}, {"type", "parts"}, {"colors", "table"}})["type"], "ack");
  const json parts = f.send({{"id", 4}, {"type", "get_scene"}})["result"]["scene"]["parts"];
  ASSERT_EQ(parts.size(), 3u);
  std::vector<Vec3d> c;
  for (const json& p : parts) {
    ASSERT_EQ(p["color"].size(), 3u) << p.dump();
    c.push_back({p["color"][0].get<double>(), p["color"][1].get<double>(), p["color"][2].get<double>()});
    for (int k = 0; k < 3; ++k) EXPECT_TRUE(c.back()[k] >= 0 && c.back()[k] <= 1);
  }
  EXPECT_GT(length(c[0] - c[1]), 0.2);
  EXPECT_GT(length(c[1] - c[2]), 0.2);
  ASSERT_EQ(f.send({{"id", 5}, {"type", "parts"}, {"colors", "table"}})["type"], "ack");
  EXPECT_EQ(f.send({{"id", 6}, {"type", "get_scene"}})["result"]["scene"]["parts"], parts);
}

}  // namespace
}  // namespace cutaway::server

namespace cutaway::server {
namespace {

// Scene events: only for a session that asked; at once after a change, then not again within
// 250 ms of changes unless the scene settled; each holds the scene get_scene returns then, and a
// revision that grows with the changes; none where nothing changed.
TEST(Session, SceneEventsFollowChangesAtMostFourTimesASecondAndOnceSettled) {
  Fixture quiet;
  quiet.open();
  ASSERT_EQ(quiet.send({{"id", 2}, {"type", "orbit"}, {"azimuth", 10}})["type"], "ack");
  EXPECT_FALSE(quiet.s.scene_event(quiet.now, true)) << "a session that did not ask hears none";

  Fixture f;
  const json hello = f.send({{"id", 0}, {"type", "hello"}, {"version", 1}, {"scene_events", true}});
  ASSERT_EQ(hello["type"], "ack");
  EXPECT_NE(std::find(hello["result"]["capabilities"].begin(), hello["result"]["capabilities"].end(), "scene_events"),
            hello["result"]["capabilities"].end());
  EXPECT_FALSE(f.s.scene_event(f.now, true)) << "no volume: no scene";
  f.open();
  const auto e1 = f.s.scene_event(f.now, false);
  ASSERT_TRUE(e1);
  EXPECT_EQ((*e1)["type"], "event");
  EXPECT_EQ((*e1)["event"], "scene");
  const std::uint64_t r1 = (*e1)["body"]["revision"];
  EXPECT_EQ((*e1)["body"]["scene"], f.send({{"id", 9}, {"type", "get_scene"}})["result"]["scene"]);
  EXPECT_FALSE(f.s.scene_event(f.now, true)) << "nothing changed since (get_scene changes nothing)";
  // A drag: changes every millisecond; one event per 250 ms, and the settled one at the end.
  int events = 0;
  std::uint64_t last = r1;
  for (int i = 0; i < 600; ++i) {  // 600 orbits over 0.6 s
    ASSERT_EQ(f.send({{"id", 10 + i}, {"type", "orbit"}, {"azimuth", 1}})["type"], "ack");
    if (const auto e = f.s.scene_event(f.now, false)) {
      ++events;
      EXPECT_GT((*e)["body"]["revision"].get<std::uint64_t>(), last);
      last = (*e)["body"]["revision"];
    }
  }
  EXPECT_GE(events, 2);
  EXPECT_LE(events, 3);  // 0.6 s at one per 250 ms
  const auto settled = f.s.scene_event(f.now + 5000, true);
  ASSERT_TRUE(settled) << "the last changes are always told once settled";
  EXPECT_EQ((*settled)["body"]["revision"], f.s.version());
  EXPECT_EQ((*settled)["body"]["scene"]["camera"], f.send({{"id", 999}, {"type", "get_scene"}})["result"]["scene"]["camera"]);
  EXPECT_FALSE(f.s.scene_event(f.now + 10'000'000, true));
}

// Every capability hello announces is one the schema knows (a client validating the ack would
// refuse it otherwise; the chaos test found "scene_events" missing from the schema's list).
TEST(Session, HellosCapabilitiesAreTheSchemas) {
  std::ifstream in(std::string(CUTAWAY_SOURCE_DIR) + "/protocol/cutaway-protocol.schema.json");
  ASSERT_TRUE(in);
  const json known = json::parse(in)["$defs"]["result_hello"]["properties"]["capabilities"]["items"]["enum"];
  ASSERT_TRUE(known.is_array());
  Fixture f;
  const json caps = f.send({{"id", 0}, {"type", "hello"}, {"version", 1}})["result"]["capabilities"];
  ASSERT_FALSE(caps.empty());
  for (const json& c : caps) EXPECT_NE(std::find(known.begin(), known.end(), c), known.end()) << c;
}

}  // namespace
}  // namespace cutaway::server
