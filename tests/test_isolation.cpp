// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// What one client can do to the others, below the sockets (issue 19): replies that are valid
// UTF-8 whatever the input or the files, nesting refused before parsing, frame cost and cut
// work bounded at receipt, and the scheduler's cancelled and stalled frames.
// The same cases over a real socket, against the built server: tests/hostile.py.

#include <gtest/gtest.h>

#include <unistd.h>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include "kernels/core/text.hpp"
#include "protocol/messages.hpp"
#include "server/scheduler/scheduler.hpp"
#include "server/session/session.hpp"

namespace cutaway::server {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

TEST(Text, Utf8IsCheckedCutOnBoundariesAndTranscoded) {
  EXPECT_TRUE(valid_utf8("caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x99\x82"));
  for (const char* bad :
       {"caf\xe9", "\xc3", "\xc0\xaf", "\xed\xa0\x80", "\xf4\x90\x80\x80", "\xff", "a\x80"})
    EXPECT_FALSE(valid_utf8(bad)) << bad;
  // 63 a's then a two-byte character: a 64-byte cut would split it.
  const std::string s = std::string(63, 'a') + "\xc3\xa9";
  const std::string cut = utf8_prefix(s, 64);
  EXPECT_TRUE(valid_utf8(cut));
  EXPECT_EQ(cut, std::string(63, 'a') + "...");
  EXPECT_EQ(utf8_prefix("short", 64), "short");
  EXPECT_EQ(to_utf8("caf\xe9.nii"), "caf\xc3\xa9.nii");  // Latin-1 read as such
  EXPECT_EQ(to_utf8("caf\xc3\xa9"), "caf\xc3\xa9");      // UTF-8 kept
  EXPECT_TRUE(valid_utf8(to_utf8("\xff\xfe\x80\xc3")));
}

// The 80-byte message that ended b064a11 (its "unknown type" error cut the type inside the é, and
// serialising that reply threw outside every handler).
TEST(Isolation, AnUnknownTypeCutInsideACharacterStillGetsAValidReply) {
  Session s(std::make_shared<Catalog>(""));
  const std::string text = "{\"id\":1,\"type\":\"" + std::string(63, 'a') + "\xc3\xa9\"}";
  const json reply = s.handle_text(text, 1000);
  EXPECT_EQ(reply["type"], "error");
  EXPECT_EQ(reply["field"], "type");
  std::string out;
  ASSERT_NO_THROW(out = reply.dump()) << "the reply itself is valid: no replacement needed";
  EXPECT_TRUE(valid_utf8(out));
}

// Whatever bytes a reply's strings hold (a file's header field, a name from disk), its text is
// valid UTF-8: api::dump replaces what is not.
TEST(Isolation, EveryReplyTextIsValidUtf8) {
  const json bad =
      api::error_reply(1, "open_volume", "bad.nrrd: unknown encoding '\xff\xfe'", "volume");
  EXPECT_THROW((void)bad.dump(), json::type_error) << "the library's default dump refuses it";
  const std::string text = api::dump(bad);
  EXPECT_TRUE(valid_utf8(text));
  EXPECT_NE(text.find("\xef\xbf\xbd"), std::string::npos) << "U+FFFD in place of the bad bytes";
  // A parse error quoting the client's ill-formed bytes.
  Session s(std::make_shared<Catalog>(""));
  const json reply =
      s.handle_text("{\"id\":1,\"type\":\"open_volume\",\"name\":\"caf\xe9\"}", 1000);
  EXPECT_EQ(reply["type"], "error");
  EXPECT_TRUE(valid_utf8(api::dump(reply)));
}

TEST(Isolation, DeepNestingIsRefusedBeforeParsing) {
  for (const char* key : {"camera", "transfer_function"}) {
    std::string text = "{\"id\":7,\"type\":\"" + std::string(key) + "\",\"" + key + "\":{\"x\":";
    text += std::string(150000, '[') + std::string(150000, ']') + "}}";
    try {
      api::parse_request(text);
      ADD_FAILURE() << "parsed";
    } catch (const api::RequestError& e) {
      EXPECT_EQ(e.field(), "message");
      EXPECT_NE(e.message().find("nested deeper than 32"), std::string::npos) << e.message();
    }
  }
  // Brackets inside strings do not count; 32 levels are fine.
  EXPECT_EQ(api::json_nesting("{\"a\":\"[[[[[[[[\\\"[[[[\"}"), 1);
  std::string deep = std::string(31, '[') + std::string(31, ']');
  EXPECT_EQ(api::json_nesting("{\"x\":" + deep + "}"), 32);
  EXPECT_EQ(api::json_nesting(std::string(1000, '['), 32), 33) << "stops counting past the limit";
}

struct Fixture {
  std::shared_ptr<Catalog> catalog = std::make_shared<Catalog>("");
  Session s{catalog};
  std::uint64_t now = 1'000'000;
  json send(const json& j) { return s.handle_text(j.dump(), now += 1000); }
};

// Issue 19's three requests (a reference quality at step 0.01, 2048 x 2048): each refused at
// receipt naming the limit, and nothing changed.
TEST(Isolation, AFrameTooCostlyIsRefusedAtReceiptNamingTheLimit) {
  Fixture f;
  ASSERT_EQ(f.send({{"id", 1}, {"type", "open_volume"}, {"name", "phantom:128"}})["type"], "ack");
  ASSERT_EQ(f.send({{"id", 2}, {"type", "size"}, {"width", 512}, {"height", 512}})["type"], "ack");
  const double before =
      frame_samples(*f.s.scene().volume, quality_preset("interactive"), 512, 512, 1);
  const json q = f.send(
      {{"id", 3}, {"type", "quality"}, {"still", {{"preset", "reference"}, {"step_voxels", 0.01}}}});
  ASSERT_EQ(q["type"], "error") << q.dump();
  EXPECT_EQ(q["field"], "");  // the request as a whole: its qualities at this size
  EXPECT_NE(q["message"].get<std::string>().find("limit of 4e+09 per frame"), std::string::npos)
      << q["message"];
  const json z = f.send({{"id", 4}, {"type", "size"}, {"width", 8192}, {"height", 8192}});
  ASSERT_EQ(z["type"], "error") << z.dump();
  EXPECT_EQ(z["field"], "");
  // Unchanged: the next frame is 512 x 512 at the interactive quality.
  FrameJob job = f.s.take_frame(f.now + 10'000'000);
  EXPECT_EQ(job.scene.width, 512);
  EXPECT_EQ(frame_samples(*job.scene.volume, job.scene.quality, 512, 512, 1), before);
  // A volume opened later is held to the same bound: at 4096 x 4096 the interactive quality
  // fits phantom:64 but not a 2048-slice one.
  ASSERT_EQ(
      f.send({{"id", 5}, {"type", "quality"}, {"still", {{"preset", "interactive"}}}})["type"],
      "ack");
  ASSERT_EQ(f.send({{"id", 6}, {"type", "open_volume"}, {"name", "phantom:64"}})["type"], "ack");
  ASSERT_EQ(f.send({{"id", 7}, {"type", "size"}, {"width", 4096}, {"height", 4096}})["type"],
            "ack");
  const json o = f.send({{"id", 8}, {"type", "open_volume"}, {"name", "phantom:64x64x2048"}});
  EXPECT_EQ(o["type"], "error") << o.dump();
  EXPECT_EQ(o["field"], "name");
  // hello tells a client the limit before it meets it.
  const json h = f.send({{"id", 9}, {"type", "hello"}, {"version", 1}});
  EXPECT_EQ(h["result"]["limits"]["max_frame_samples"], 4e9);
}

// 256 slabs and 12 identical planes: over a million candidate parts, refused before any is made.
TEST(Isolation, ACutsWorkIsBoundedAtReceipt) {
  Fixture f;
  ASSERT_EQ(f.send({{"id", 1}, {"type", "open_volume"}, {"name", "phantom:64"}})["type"], "ack");
  json planes = json::array();
  for (int i = 0; i < 12; ++i) planes.push_back({{"point", {1e6, 0, 0}}, {"normal", {1, 0, 0}}});
  const auto t0 = std::chrono::steady_clock::now();
  const json r =
      f.send({{"id", 2},
              {"type", "cut"},
              {"cut", {{"slabs", {{"axis", "z"}, {"count", 256}}}, {"planes", planes}}}});
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  ASSERT_EQ(r["type"], "error") << r.dump();
  EXPECT_NE(r["message"].get<std::string>().find("more than the 4096 a cut may test"),
            std::string::npos)
      << r["message"];
  EXPECT_LT(ms, 500) << "refused before the work, not after";
  // Within the bound a cut works as before.
  EXPECT_EQ(f.send({{"id", 3},
                    {"type", "cut"},
                    {"cut", {{"slabs", {{"axis", "z"}, {"count", 256}}}}}})["type"],
            "ack");
}

// A test sink: what the scheduler sends a session.
struct Recorder : FrameSink {
  std::mutex m;  // guards last_text
  std::atomic<int> frames{0}, texts{0};
  std::string last_text;
  void send(std::shared_ptr<const std::string> msg, bool binary) override {
    std::lock_guard<std::mutex> l(m);
    if (binary) {
      ++frames;
    } else {
      ++texts;
      last_text = *msg;
    }
  }
};

// A renderer that takes `ms` without reporting progress (a GPU kernel that does not end).
struct SilentRenderer : Renderer {
  int ms;
  explicit SilentRenderer(int m) : ms(m) {}
  std::string name() const override { return "silent"; }
  Image render(const Scene& s, FrameStats*) override {
    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
    if (control_ && control_->cancelled) throw FrameCancelled();
    return Image(s.width, s.height);
  }
  RenderCounters counters() const override { return {}; }
};

struct Rig {
  Metrics metrics;
  Scheduler scheduler{SchedulerConfig{"cpu", "cpu", 1, 1, 4, 0}, metrics};
  std::shared_ptr<Recorder> sink = std::make_shared<Recorder>();
  std::shared_ptr<SessionSlot> slot;
  std::uint64_t t = 0;
  Rig() {
    slot = std::make_shared<SessionSlot>(std::make_shared<Catalog>(""), SessionLimits{},
                                         scheduler.retired());
    slot->sink = sink;
  }
  json send(const json& j) {
    std::lock_guard<std::mutex> l(slot->mutex);
    return slot->session.handle_text(j.dump(), steady_us());
  }
  template <class F>
  bool wait(F&& f, double seconds) {
    const auto t0 = std::chrono::steady_clock::now();
    while (!f()) {
      if (std::chrono::steady_clock::now() - t0 > std::chrono::duration<double>(seconds))
        return false;
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    return true;
  }
};

TEST(Scheduler, AFrameWithoutProgressIsStalledAndOneWithProgressIsNot) {
  Rig r;
  r.slot->renderer = std::make_unique<SilentRenderer>(400);
  ASSERT_EQ(r.send({{"id", 1}, {"type", "open_volume"}, {"name", "phantom:16"}})["type"], "ack");
  r.scheduler.start();
  ASSERT_TRUE(r.scheduler.add(r.slot));
  EXPECT_TRUE(r.wait([&] { return r.scheduler.stalled().second > 0.2; }, 5))
      << "a silent frame is reported";
  EXPECT_TRUE(r.wait([&] { return r.sink->frames >= 1; }, 5));
  EXPECT_TRUE(r.wait([&] { return r.scheduler.stalled().first == 0; }, 5))
      << "nothing renders: nothing stalls";
  r.scheduler.stop();
  // The CPU renderer stamps each tile: a frame of a second or more never looks stalled for long.
  Rig c;
  ASSERT_EQ(c.send({{"id", 1}, {"type", "open_volume"}, {"name", "phantom:128"}})["type"], "ack");
  ASSERT_EQ(c.send({{"id", 2}, {"type", "quality"}, {"interactive", {{"preset", "high"}}}})["type"],
            "ack");
  ASSERT_EQ(c.send({{"id", 3}, {"type", "size"}, {"width", 1024}, {"height", 1024}})["type"],
            "ack");
  c.scheduler.start();
  ASSERT_TRUE(c.scheduler.add(c.slot));
  double worst = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (c.sink->frames == 0 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60)) {
    worst = std::max(worst, c.scheduler.stalled().second);
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  EXPECT_GE(c.sink->frames, 1);
  EXPECT_LT(worst, 0.2) << "tiles are milliseconds apart";
}

TEST(Scheduler, ASessionThatLeavesHasItsFrameCancelled) {
  Rig r;
  ASSERT_EQ(r.send({{"id", 1}, {"type", "open_volume"}, {"name", "phantom:128"}})["type"], "ack");
  ASSERT_EQ(r.send({{"id", 2}, {"type", "quality"}, {"interactive", {{"preset", "high"}}}})["type"],
            "ack");
  ASSERT_EQ(r.send({{"id", 3}, {"type", "size"}, {"width", 1536}, {"height", 1536}})["type"],
            "ack");
  r.scheduler.start();
  ASSERT_TRUE(r.scheduler.add(r.slot));
  ASSERT_TRUE(r.wait([&] { return r.scheduler.stalled().first != 0; }, 5)) << "the frame began";
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const auto t0 = std::chrono::steady_clock::now();
  r.scheduler.remove(r.slot);
  EXPECT_TRUE(r.wait([&] { return r.metrics.frames_cancelled == 1; }, 10));
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(ms, 300) << "the frame stopped at its next tiles, not at its end";
  EXPECT_EQ(r.sink->frames, 0);
  EXPECT_EQ(r.sink->texts, 0) << "a cancelled frame is no error to anyone";
  EXPECT_EQ(r.scheduler.count(), 0u);
}

TEST(Scheduler, NewInputMakesARenderingStillStaleAndStopStopsFrames) {
  Rig r;
  ASSERT_EQ(r.send({{"id", 1}, {"type", "open_volume"}, {"name", "phantom:128"}})["type"], "ack");
  ASSERT_EQ(r.send({{"id", 2}, {"type", "size"}, {"width", 1536}, {"height", 1536}})["type"],
            "ack");
  ASSERT_EQ(r.send({{"id", 3},
                    {"type", "quality"},
                    {"interactive", {{"preset", "interactive"}, {"resolution_scale", 0.05}}},
                    {"still", {{"preset", "high"}}},
                    {"idle_s", 0}})["type"],
            "ack");
  r.scheduler.start();
  ASSERT_TRUE(r.scheduler.add(r.slot));
  ASSERT_TRUE(r.wait([&] { return r.slot->rendering_still.load(); }, 10)) << "the still began";
  ASSERT_EQ(r.send({{"id", 4}, {"type", "orbit"}, {"azimuth", 5}})["type"], "ack");
  r.scheduler.changed(r.slot);
  EXPECT_TRUE(r.wait([&] { return r.metrics.frames_cancelled >= 1; }, 2))
      << "the stale still was given up";
  std::uint64_t sent;
  {
    std::lock_guard<std::mutex> l(r.slot->mutex);
    sent = r.slot->session.frames();
  }
  ASSERT_EQ(r.send({{"id", 5}, {"type", "ack_frame"}, {"frame", sent}})["type"],
            "ack");  // room for the next frames
  r.scheduler.wake();
  // And on stop, whatever renders ends at once.
  ASSERT_TRUE(r.wait([&] { return r.slot->rendering_still.load(); }, 10)) << "the next still began";
  const auto t0 = std::chrono::steady_clock::now();
  r.scheduler.stop();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);
}

// A renderer that always fails (a device lost for good).
struct FailingRenderer : Renderer {
  std::atomic<int> calls{0};
  std::string name() const override { return "failing"; }
  Image render(const Scene&, FrameStats*) override {
    ++calls;
    throw std::runtime_error("the device is lost");
  }
  RenderCounters counters() const override { return {}; }
};

// Issue 20's storm: a frame failing during a layout animation failed again every animation frame
// (thousands of identical errors in 10 s). Now the client hears once, and nothing is rendered
// until new input; new input that fails the same way is not told again.
TEST(Scheduler, AFailingFrameIsToldOnceAndNotRetriedUntilNewInput) {
  Rig r;
  auto failing = std::make_unique<FailingRenderer>();
  FailingRenderer* fr = failing.get();
  r.slot->renderer = std::move(failing);
  ASSERT_EQ(r.send({{"id", 1}, {"type", "open_volume"}, {"name", "phantom:16"}})["type"], "ack");
  ASSERT_EQ(r.send({{"id", 2}, {"type", "cut"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", 4}}}}}})["type"], "ack");
  ASSERT_EQ(r.send({{"id", 3}, {"type", "layout"}, {"layout", {{"explode", 1.5}}}, {"animation_s", 2}})["type"], "ack");
  r.scheduler.start();
  ASSERT_TRUE(r.scheduler.add(r.slot));
  ASSERT_TRUE(r.wait([&] { return r.sink->texts >= 1; }, 5));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // the animation runs on
  EXPECT_EQ(r.sink->texts, 1) << "one error for one cause";
  EXPECT_EQ(fr->calls, 1) << "not retried while nothing changes";
  {
    std::lock_guard<std::mutex> l(r.sink->m);
    EXPECT_NE(r.sink->last_text.find("the device is lost"), std::string::npos) << r.sink->last_text;
  }
  for (int i = 0; i < 5; ++i) {
    ASSERT_EQ(r.send({{"id", 10 + i}, {"type", "orbit"}, {"azimuth", 1}})["type"], "ack");
    r.scheduler.changed(r.slot);
    ASSERT_TRUE(r.wait([&] { return fr->calls >= 2 + i; }, 5)) << "new input is tried";
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_EQ(r.sink->texts, 1) << "the same cause, not told again";
  EXPECT_EQ(r.metrics.frames_failed, std::uint64_t(fr->calls.load()));
  r.scheduler.stop();
}

// A data directory with a Latin-1 file name, a link out of it and the directory itself as a name.
TEST(Isolation, ListingsAreUtf8AndNeverShowTheServersPaths) {
  const fs::path dir =
      fs::temp_directory_path() / ("cutaway-isolation-" + std::to_string(::getpid()));
  const fs::path outside =
      fs::temp_directory_path() / ("cutaway-outside-" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir / "sub");
  fs::create_directories(outside);
  const std::string mhd =
      "NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n";
  std::ofstream(dir / "caf\xe9.mha", std::ios::binary) << "ObjectType = Image\n"
                                                       << mhd << std::string(8, '\1');
  std::ofstream(outside / "secret.mha", std::ios::binary) << "ObjectType = Image\n"
                                                          << mhd << std::string(8, '\2');
  fs::create_symlink(outside / "secret.mha", dir / "link.mha");
  auto catalog = std::make_shared<Catalog>(dir.string());
  Session s(catalog);
  const json list = s.handle_text(R"({"id":1,"type":"list_volumes"})", 1000);
  const std::string text = api::dump(list);
  EXPECT_TRUE(valid_utf8(text));
  EXPECT_NE(text.find("caf\xc3\xa9.mha"), std::string::npos) << text;
  EXPECT_EQ(text.find("secret"), std::string::npos) << "no link target, and no link out: " << text;
  EXPECT_EQ(text.find("link.mha"), std::string::npos) << text;
  EXPECT_EQ(text.find(outside.string()), std::string::npos);
  // The listed name opens the file.
  const json o = s.handle_text(
      json{{"id", 2}, {"type", "open_volume"}, {"name", "caf\xc3\xa9.mha"}}.dump(), 2000);
  EXPECT_EQ(o["type"], "ack") << o.dump();
  // The data directory itself is not a volume, and no reply names where it is.
  for (const char* name : {".", "sub/..", "sub"}) {
    const json e =
        s.handle_text(json{{"id", 3}, {"type", "open_volume"}, {"name", name}}.dump(), 3000);
    EXPECT_EQ(e["type"], "error") << name;
    EXPECT_EQ(api::dump(e).find(fs::canonical(dir).string()), std::string::npos) << api::dump(e);
  }
  fs::remove_all(dir);
  fs::remove_all(outside);
}

}  // namespace
}  // namespace cutaway::server
