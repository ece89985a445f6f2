// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// cutaway-server over a real socket on localhost: handshake, frames whose headers match the
// commands, flow control, bad input answered while other sessions go on, the token, HTTP
// endpoints, many sessions, graceful shutdown.

#include <utility>  // before Asio (Boost 1.74)

#include <boost/asio.hpp>  // the raw sockets of ConnectionCapsAndSlowClients; the rest speak through the client
#include <gtest/gtest.h>
#include <spdlog/sinks/ringbuffer_sink.h>
#include <spdlog/spdlog.h>
#include <sys/socket.h>
#include <unistd.h>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <condition_variable>
#include <optional>
#include <mutex>
#include <thread>
#include <vector>

#if defined(CUTAWAY_HAVE_CUDA)
#include <cuda_runtime.h>
#endif

#include "kernels/core/quality.hpp"
#include "kernels/render/renderer.hpp"
#include "protocol/client/client.hpp"
#include "protocol/messages.hpp"
#include "server/encode/encode.hpp"
#include "server/http/server.hpp"
#include "tests/test_util.hpp"

namespace cutaway::server {
namespace {

namespace net = boost::asio;
using tcp = net::ip::tcp;
using nlohmann::json;

struct Running {
  Server server;
  std::thread thread;
  explicit Running(ServerConfig cfg, const std::string& backend = "cpu") : server([&] {
    cfg.port = 0;
    cfg.backend = backend;
    return cfg;
  }()) {
    thread = std::thread([this] { server.run(); });
  }
  ~Running() {
    server.stop();
    thread.join();
  }
  int port() const { return server.port(); }
};

client::Endpoint local(int port) { return {"127.0.0.1", std::to_string(port)}; }

// A connection to the test's server (client::Connection: typed requests out, messages in).
struct Client : client::Connection {
  explicit Client(int port, const std::string& target = "/ws") : client::Connection(local(port), target) {}
};

// The HTTP status with which the server refuses a WebSocket upgrade at `target`, or 101 when it
// accepts it.
int upgrade_status(int port, const std::string& target) {
  try {
    Client c(port, target);
    return 101;
  } catch (const client::ConnectError& e) {
    return e.http_status();
  }
}

client::HttpResponse http_get(int port, const std::string& target) { return client::http_get(local(port), target); }
int http_status(int port, const std::string& target) { return http_get(port, target).status; }

// A quality request: the still at `preset` with up to `passes` passes, at once when input stops.
api::SetQuality still_quality(const std::string& preset, int passes) {
  api::SetQuality q;
  q.still = quality_preset(preset);
  q.still->passes = passes;
  q.idle_s = 0;
  return q;
}

api::FrameHeader header_of(const client::Message& f) { return f.header(); }

std::vector<std::uint8_t> payload_of(const client::Message& f) {
  const std::string_view p = f.payload();
  return std::vector<std::uint8_t>(p.begin(), p.end());
}

Image jpeg_of(const client::Message& f) { return decode_jpeg(payload_of(f)); }

TEST(Server, HandshakeOpenOrbitAndFramesThatMatchTheCommands) {
  Running srv({});
  Client c(srv.port());
  c.send(1, api::Hello{});
  EXPECT_EQ(c.reply(1)["result"]["version"], 1);
  c.send(2, api::SetSize{96, 64});
  c.send(3, api::OpenVolume{"phantom:32"});
  // A load announces itself ("loading", then "loaded") before its ack.
  json ev;
  do ev = c.read().json();  // past the size request's ack
  while (ev["type"] != "event");
  EXPECT_EQ(ev["event"], "loading");
  EXPECT_EQ(ev["body"]["id"], 3);
  EXPECT_EQ(c.reply(3)["type"], "ack");
  client::Message f = c.frame();
  api::FrameHeader h = header_of(f);
  EXPECT_EQ(h.frame, 1u);
  EXPECT_EQ(h.last_command, 3);
  EXPECT_EQ(h.width, 96);
  EXPECT_EQ(h.height, 64);
  EXPECT_LE(h.received_us, h.render_start_us);
  EXPECT_LE(h.render_start_us, h.render_end_us);
  EXPECT_LE(h.render_end_us, h.encode_end_us);
  const Image img = jpeg_of(f);
  EXPECT_EQ(img.width, 96);
  EXPECT_EQ(img.height, 64);
  c.send(4, api::AckFrame{1});
  c.send(5, api::Orbit{30});
  c.reply(5);
  // Frames never go backwards, and one soon reflects the orbit.
  std::uint64_t last = 1;
  for (int i = 0; i < 20; ++i) {
    h = header_of(c.frame());
    EXPECT_GT(h.frame, last);
    last = h.frame;
    c.send(100 + i, api::AckFrame{h.frame});
    if (h.last_command == 5) break;
  }
  EXPECT_EQ(h.last_command, 5);
}

// An export is the scene the view shows, at another size or format: the PNG at twice the view's
// size, averaged down 2x2, matches the view's still (JPEG 92); the JPEG at the view's size is
// that still; neither is taken for the view's frame; one past max_export_pixels is refused.
TEST(Server, AnExportIsTheViewsSceneAtItsOwnSizeAndFormat) {
  ServerConfig cfg;
  cfg.max_queued_bytes = std::uint64_t(1) << 20;  // max_export_pixels 262144
  Running srv(cfg);
  Client c(srv.port());
  c.send(1, api::Hello{});
  EXPECT_EQ(c.reply(1)["result"]["limits"]["max_export_pixels"], 262144);
  c.send(2, api::SetSize{96, 64});
  c.send(3, still_quality("standard", 1));
  c.send(4, api::OpenVolume{"phantom:32"});
  ASSERT_EQ(c.reply(4)["type"], "ack");
  std::optional<client::Message> view_still;
  for (int i = 0; i < 20 && !view_still; ++i) {
    client::Message f = c.frame();
    const api::FrameHeader h = header_of(f);
    c.send(10 + i, api::AckFrame{h.frame});
    if ((h.flags & api::FrameHeader::kStill) && h.last_command == 4) view_still = std::move(f);
  }
  ASSERT_TRUE(view_still);
  const Image still = jpeg_of(*view_still);

  c.send(40, api::RenderStill{true, 192, 128, true});
  ASSERT_EQ(c.reply(40)["type"], "ack");
  const client::Message ef = c.frame();
  const api::FrameHeader eh = header_of(ef);
  EXPECT_EQ(eh.flags & 15, 1 | 2 | 4 | 8);
  EXPECT_EQ(eh.width, 192);
  EXPECT_EQ(eh.height, 128);
  const Image png = decode_png(payload_of(ef));
  ASSERT_EQ(png.width, 192);
  ASSERT_EQ(png.height, 128);
  double diff = 0;
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 96; ++x)
      for (int k = 0; k < 3; ++k) {
        double m = 0;
        for (int dy = 0; dy < 2; ++dy)
          for (int dx = 0; dx < 2; ++dx) m += png.pixel(2 * x + dx, 2 * y + dy)[k] / 4.0;
        diff += std::abs(m - still.pixel(x, y)[k]);
      }
  diff /= 96.0 * 64 * 3;
  EXPECT_LT(diff, 4.0) << "the export averaged down against the view's still, mean |difference| in levels";
  c.send(41, api::AckFrame{eh.frame});

  c.send(42, api::RenderStill{true, 0, 0, false});
  ASSERT_EQ(c.reply(42)["type"], "ack");
  const client::Message jf = c.frame();
  const api::FrameHeader jh = header_of(jf);
  EXPECT_EQ(jh.flags & 15, 1 | 2 | 4);
  const Image jpeg = jpeg_of(jf);
  ASSERT_EQ(jpeg.width, 96);
  double same = 0;
  for (std::size_t i = 0; i < jpeg.rgba.size(); ++i) same += std::abs(int(jpeg.rgba[i]) - int(still.rgba[i]));
  EXPECT_LT(same / double(jpeg.rgba.size()), 0.5) << "a JPEG export at the view's size is the view's still";
  c.send(43, api::AckFrame{jh.frame});

  c.send(44, api::RenderStill{true, 600, 600, true});
  const json refused = c.reply(44);
  EXPECT_EQ(refused["type"], "error");
  EXPECT_EQ(refused["field"], "width");
  EXPECT_NE(refused["message"].get<std::string>().find("262144"), std::string::npos) << refused.dump();
  c.send_text(R"({"id": 45, "type": "render_still", "width": 512})");  // an export's size needs both sides
  EXPECT_EQ(c.reply(45)["field"], "height");
}

// Progressive stills over the socket: the still (pass 1), then its refinements 2, 3, ... in
// order (flag bit 5, the still's quality), at most `passes`, ending by themselves; input in the
// middle ends them within the frames already under way (max_in_flight), and its own frame follows.
// A pass whose encoding ends after the next one's was sent is dropped, as any stale frame is (the
// next mean holds it): the passes seen increase, not necessarily by one.
TEST(Server, AStillRefinesInPassesUntilConvergedOrInterrupted) {
  Running srv({});
  // Every read has a deadline: a frame that never comes fails the test, it does not hang it.
  const auto header_within = [](Client& c, double seconds, std::string& seen) -> std::optional<api::FrameHeader> {
    const auto f = c.frame_within(seconds);
    if (!f) return std::nullopt;
    const api::FrameHeader h = header_of(*f);
    seen += " #" + std::to_string(h.frame) + " flags " + std::to_string(h.flags) + " pass " + std::to_string(h.pass) +
            " last " + std::to_string(h.last_command);
    c.send(0, api::AckFrame{h.frame});
    return h;
  };
  {
    Client c(srv.port());
    c.send(1, api::SetSize{96, 64});
    c.send(2, still_quality("standard", 8));
    c.send(3, api::OpenVolume{"phantom:48"});
    std::vector<api::FrameHeader> passes;
    std::string seen;  // every frame, for the failure messages
    while (const auto h = header_within(c, passes.empty() ? 60.0 : 5.0, seen))
      if ((h->flags & 1) && h->last_command == 3) passes.push_back(*h);
    ASSERT_FALSE(passes.empty()) << "no still; frames:" << seen;
    EXPECT_GE(passes.back().pass, 2) << "the still refines at least once; frames:" << seen;
    EXPECT_LE(passes.back().pass, 8) << seen;
    for (std::size_t k = 0; k < passes.size(); ++k) {
      if (k > 0) EXPECT_GT(passes[k].pass, passes[k - 1].pass) << seen;
      // The means of 1, 2, 4, 8 passes (a power of two: the regular grid of phases); only the
      // last may be another count (the mean at convergence).
      if (k + 1 < passes.size()) EXPECT_EQ(passes[k].pass & (passes[k].pass - 1), 0) << seen;
      EXPECT_EQ(passes[k].flags & 32, passes[k].pass > 1 ? 32 : 0) << seen;
      EXPECT_EQ(passes[k].jpeg_quality, 92);
    }
  }
  // Input while the passes run: those already taken (at most max_in_flight) arrive, no more, and
  // the input's own frame follows, interactive.
  Client c(srv.port());
  c.send(1, api::SetSize{128, 128});
  c.send(2, still_quality("high", 64));
  c.send(3, api::OpenVolume{"phantom:64"});
  std::string seen;
  for (bool still = false; !still;) {
    const auto h = header_within(c, 60.0, seen);
    ASSERT_TRUE(h) << "no still; frames:" << seen;
    still = (h->flags & 1) && h->last_command == 3;
  }
  c.send(4, api::Orbit{30});
  int passes_after = 0;
  for (;;) {
    const auto h = header_within(c, 60.0, seen);
    ASSERT_TRUE(h) << "no frame for the orbit; frames:" << seen;
    if (h->last_command == 4) break;  // its draft (or, if that was dropped as stale, its still)
    passes_after += h->pass >= 2;
  }
  EXPECT_LE(passes_after, 2) << "passes already under way (max_in_flight), no more; frames:" << seen;
}

TEST(Server, FlowControlSendsNoMoreThanTheWindow) {
  ServerConfig cfg;
  cfg.max_in_flight = 2;
  Running srv(cfg);
  Client c(srv.port());
  c.send(1, api::SetSize{32, 32});
  c.send(2, api::OpenVolume{"phantom:16"});
  for (int i = 0; i < 30; ++i) c.send(10 + i, api::Orbit{1});
  c.reply(39);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  // Without acknowledgements at most two frames arrive, however many commands.
  c.send(50, api::Hello{});
  c.reply(50);
  EXPECT_LE(c.frames.size(), 2u);
  ASSERT_GE(c.frames.size(), 1u);
  EXPECT_EQ(header_of(c.frames.back()).last_command <= 39, true);
}

TEST(Server, BadInputGetsItsReplyWhileOtherSessionsAreServed) {
  Running srv({});
  Client good(srv.port()), bad(srv.port());
  good.send(1, api::SetSize{32, 32});
  good.send(2, api::OpenVolume{"phantom:16"});
  good.reply(2);
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"{nope", "message"},
      {R"({"id":1,"type":"zoom","factor":"x"})", "factor"},
      {R"({"id":2,"type":"open_volume","name":"../../etc/passwd"})", "name"},
      {R"({"id":3,"type":"warp"})", "type"},
      {R"({"id":4,"type":"size","width":1e9,"height":1})", "width"},
      {R"({"id":5,"type":"zoom","factor":NaN})", "message"},
      {R"({"id":6,"type":"zoom","factor":Infinity})", "message"},
      {R"({"id":7,"type":"zoom","factor":1e400})", "message"},
      {R"({"id":8,"type":"zoom","factor":2,"speed":1})", "speed"},
      {R"({"id":9,"type":"orbit","azimuth":[1]})", "azimuth"},
      {R"({"id":"x","type": "render_still"})", "id"},
      {R"([1,2,3])", "message"},
      {R"({"id":10,"type":"open_volume","name":"/etc/passwd"})", "name"},
      {R"({"id":11,"type":"set_scene","scene":{"volume":"phantom:99999"}})", "scene.volume"},
  };
  for (const auto& [text, field] : cases) {
    bad.send_text(text);
    json r;
    do r = bad.read().json();  // skip events (a load announces itself)
    while (r["type"] == "event");
    EXPECT_EQ(r["type"], "error") << text;
    EXPECT_EQ(r["field"].get<std::string>().rfind(field, 0), 0u) << text << " -> " << r.dump();
  }
  bad.send_binary(std::string("\x01\x02", 2));
  EXPECT_EQ(bad.reply(-1)["type"], "error");
  // A message over the 1 MiB cap closes that session with 1009 (too big).
  bad.send_text(std::string(api::kMaxMessageBytes + 10, ' '));
  const client::Ended end = bad.wait_end();
  EXPECT_TRUE(end.closed) << end.error;
  EXPECT_EQ(end.close_code, 1009);
  // The good session still gets its frames.
  EXPECT_EQ(header_of(good.frame()).last_command, 2);
  good.send(3, api::Zoom{1.5});
  EXPECT_EQ(good.reply(3)["type"], "ack");
}

TEST(Server, ACommandFloodIsRateLimitedButAcknowledgementsAreNot) {
  ServerConfig cfg;
  cfg.max_requests_per_s = 100;
  Running srv(cfg);
  Client flood(srv.port()), other(srv.port());
  other.send(1, api::SetSize{24, 24});
  other.send(2, api::OpenVolume{"phantom:16"});
  flood.send(1, api::SetSize{16, 16});
  flood.send(2, api::OpenVolume{"phantom:16"});
  flood.reply(2);
  for (int i = 0; i < 300; ++i) flood.send(1000 + i, api::Zoom{1.001});
  for (int i = 0; i < 300; ++i) flood.send(2000 + i, api::AckFrame{0});
  int limited = 0, acked = 0, acks_limited = 0;
  for (int n = 0; n < 600;) {
    const client::Message m = flood.read();
    if (m.binary) continue;
    const json r = m.json();
    if (r["type"] == "event") continue;
    ++n;
    const bool is_ack_request = r["id"].is_number() && r["id"].get<int>() >= 2000;
    if (r["type"] == "error") {
      EXPECT_EQ(r["code"], "rate_limited") << r.dump();
      ++limited;
      if (is_ack_request) ++acks_limited;
    } else {
      ++acked;
    }
  }
  // The bucket holds at most 100 (one second's worth) and the 300 arrive within well under a
  // second: most are refused, and every ack_frame goes through.
  EXPECT_GT(limited, 100);
  EXPECT_GE(acked, 300);
  EXPECT_EQ(acks_limited, 0);
  // The other session is served meanwhile.
  EXPECT_EQ(header_of(other.frame()).last_command, 2);
}

TEST(Server, LoadingAVolumeReportsProgress) {
  const std::string file = std::string(test::kMricron) + "ch2better.nii.gz";
  CUTAWAY_REQUIRE_FILE(file, "mricron-data");
  ServerConfig cfg;
  cfg.data_dir = test::kMricron;
  Running srv(cfg);
  Client c(srv.port());
  c.send(1, api::OpenVolume{"ch2better.nii.gz"});
  std::vector<json> events;
  json ack;
  for (;;) {
    const client::Message m = c.read();
    if (m.binary) continue;
    const json j = m.json();
    if (j["type"] == "event") events.push_back(j);
    else if (j["id"] == 1) {
      ack = j;
      break;
    }
  }
  ASSERT_EQ(ack["type"], "ack") << ack.dump();
  ASSERT_GE(events.size(), 4u);
  EXPECT_EQ(events.front()["event"], "loading");
  EXPECT_EQ(events.back()["event"], "loaded");
  double last = 0;
  int progress = 0;
  for (const json& e : events)
    if (e["event"] == "progress") {
      ++progress;
      EXPECT_EQ(e["body"]["id"], 1);
      EXPECT_GT(e["body"]["fraction"].get<double>(), last);
      last = e["body"]["fraction"];
    }
  EXPECT_GE(progress, 3);
  EXPECT_EQ(last, 1.0);
}

TEST(Server, TokenOriginAndHttpEndpoints) {
  ServerConfig cfg;
  cfg.token = "s3cret";
  Running srv(cfg);
  EXPECT_EQ(upgrade_status(srv.port(), "/ws"), 401);  // no token
  EXPECT_EQ(upgrade_status(srv.port(), "/ws?token=wrong"), 401);
  Client ok(srv.port(), "/ws?token=s3cret");
  ok.send(1, api::Hello{});
  EXPECT_EQ(ok.reply(1)["type"], "ack");
  // With a token set, /metrics wants it too (probes do not).
  EXPECT_EQ(http_status(srv.port(), "/metrics"), 401);
  for (const auto& [target, status] : std::vector<std::pair<std::string, int>>{
           {"/healthz", 200}, {"/readyz", 200}, {"/metrics?token=s3cret", 200}, {"/nope", 404}}) {
    const auto res = http_get(srv.port(), target);
    EXPECT_EQ(res.status, status) << target;
    if (target.rfind("/metrics", 0) == 0) {
      EXPECT_NE(res.body.find("cutaway_sessions "), std::string::npos);
      EXPECT_NE(res.body.find("cutaway_render_seconds_bucket{le=\"+Inf\"}"), std::string::npos);
      for (const char* name : {"cutaway_frames_stale_total ", "cutaway_jpeg_cpu_total ", "cutaway_volume_bytes ",
                               "cutaway_volume_budget_bytes ", "cutaway_resident_memory_bytes ", "cutaway_heap_trims_total "})
        EXPECT_NE(res.body.find(name), std::string::npos) << name;
    }
  }
}

// A metric's value in a /metrics text, or -1.
double metric_of(const std::string& text, const std::string& name) {
  const std::size_t at = text.find("\n" + name + " ");
  return at == std::string::npos ? -1 : std::stod(text.substr(at + name.size() + 2));
}

// Closed sessions' renderers are destroyed by the render threads (a CUDA renderer's cudaFree
// waits for the whole device and must not hold a network thread), every one of them.
TEST(Server, ClosedSessionsRenderersAreRetiredOnTheRenderThreads) {
  Running srv({});
  for (int i = 0; i < 3; ++i) {
    Client c(srv.port());
    c.send(1, api::SetSize{32, 32});
    c.send(2, api::OpenVolume{"phantom:16"});
    ASSERT_EQ(c.reply(2)["type"], "ack");
    c.frame();  // the session has a renderer
    c.close(1000);
  }
  double retired = -1;
  for (int k = 0; k < 200 && retired < 3; ++k) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    retired = metric_of(http_get(srv.port(), "/metrics").body, "cutaway_renderers_retired_total");
  }
  EXPECT_EQ(retired, 3);
}

// The default logger's lines while it lives (the server logs through the default logger).
class LogCapture {
 public:
  LogCapture() : old_(spdlog::default_logger()), sink_(std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(4096)) {
    spdlog::set_default_logger(std::make_shared<spdlog::logger>("capture", sink_));
  }
  ~LogCapture() { spdlog::set_default_logger(old_); }
  // How many lines hold `text`.
  int count(const std::string& text) const {
    int n = 0;
    for (const std::string& line : sink_->last_formatted()) n += line.find(text) != std::string::npos;
    return n;
  }

 private:
  std::shared_ptr<spdlog::logger> old_;
  std::shared_ptr<spdlog::sinks::ringbuffer_sink_mt> sink_;
};

// /healthz speaks for the process, not one slow session: a long CPU frame that makes progress
// (tile by tile) keeps it 200 however long it runs; a frame without progress fails it
// (Scheduler.AFrameWithoutProgressIsStalled, below the sockets).
TEST(Server, HealthStaysOkWhileALongFrameMakesProgress) {
  LogCapture log;
  ServerConfig cfg;
  cfg.render_timeout_s = 1;  // tiles come milliseconds apart; a second leaves room for a loaded machine
  cfg.max_in_flight = 8;     // the frames are not acknowledged while /healthz is polled
  cfg.max_frame_samples = 1e11;
  Running srv(cfg);
  Client c(srv.port());
  c.send(1, api::SetSize{32, 32});
  c.send(2, api::OpenVolume{"phantom:128"});
  ASSERT_EQ(c.reply(2)["type"], "ack");
  c.frame();
  // A frame of a few seconds (high quality, 1536 x 1536 on two cores; the CPU renderer uses
  // every core, so the side grows with the square root of their count: 4096 on 16, where 1536
  // took less than the second).
  const double cores = std::max(2u, std::thread::hardware_concurrency());
  const int side = int(std::min(4096.0, 1536 * std::sqrt(cores / 2)));
  api::SetQuality high;
  high.interactive = high.still = quality_preset("high");
  c.send(3, high);
  c.send(4, api::SetSize{side, side});
  int failures = 0, probes = 0;
  const auto t0 = std::chrono::steady_clock::now();
  while (log.count("a frame took") == 0 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(180)) {
    failures += http_status(srv.port(), "/healthz") != 200;
    ++probes;
  }
  EXPECT_GE(log.count("a frame took"), 1) << "no frame outlasted the 1 s timeout";
  EXPECT_GT(probes, 3);
  EXPECT_EQ(failures, 0) << "a frame that makes progress is not a stuck server";
  EXPECT_EQ(log.count("/healthz fails"), 0);
}

TEST(Server, IdleSessionsAreClosed) {
  ServerConfig cfg;
  cfg.idle_timeout_s = 0.3;
  Running srv(cfg);
  Client c(srv.port());
  c.send(1, api::Hello{});
  c.reply(1);
  const auto t0 = std::chrono::steady_clock::now();
  const client::Ended end = c.wait_end();  // nothing more is sent: the server closes after the idle time
  EXPECT_TRUE(end.closed) << end.error;
  EXPECT_GE(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(200));
}

TEST(Server, EightSessionsAtOnceAndAGracefulShutdown) {
  ServerConfig cfg;
  cfg.max_sessions = 8;
  auto srv = std::make_unique<Running>(cfg);
  std::vector<std::unique_ptr<Client>> clients;
  for (int i = 0; i < 8; ++i) {
    clients.push_back(std::make_unique<Client>(srv->port()));
    clients.back()->send(1, api::SetSize{24, 24});
    clients.back()->send(2, api::OpenVolume{"phantom:16"});
  }
  for (auto& c : clients) EXPECT_EQ(header_of(c->frame()).last_command, 2);
  // A ninth is refused with a reason.
  Client ninth(srv->port());
  EXPECT_EQ(ninth.reply(-1)["code"], "unavailable");
  // Shutdown closes every session with 1001 (going away).
  srv->server.stop();
  const client::Ended end = clients[0]->wait_end();
  EXPECT_TRUE(end.closed) << end.error;
  EXPECT_EQ(end.close_code, 1001);  // going away
  srv.reset();
}

// SIGTERM's drain: readiness drops at once while the port stays open, new sessions are refused,
// open sessions are told how long they have and are served meanwhile; run() returns once the
// last one has gone, well before the drain time.
TEST(Server, DrainTellsSessionsToMoveAndServesThemUntilTheyGo) {
  ServerConfig cfg;
  cfg.drain_s = 30;
  cfg.instance = "test-a";
  auto srv = std::make_unique<Running>(cfg);
  const int port = srv->port();
  Client a(port, "/ws?session=key-a_1.~");
  a.send(1, api::Hello{});
  EXPECT_EQ(a.reply(1)["result"]["instance"], "test-a");
  EXPECT_EQ(upgrade_status(port, "/ws?session=bad%20key"), 400);
  EXPECT_EQ(upgrade_status(port, "/ws?session="), 400);
  EXPECT_EQ(http_status(port, "/readyz"), 200);
  const auto t0 = std::chrono::steady_clock::now();
  srv->server.drain();
  json ev;
  do {
    const client::Message m = a.read();
    if (!m.binary) ev = m.json();
  } while (ev.value("event", "") != "draining");
  EXPECT_EQ(ev["body"]["seconds"], 30);
  EXPECT_EQ(ev["body"]["instance"], "test-a");
  EXPECT_EQ(http_status(port, "/readyz"), 503);
  EXPECT_EQ(http_status(port, "/healthz"), 200);
  Client late(port);
  EXPECT_EQ(late.reply(-1)["code"], "unavailable");
  // Still served while draining.
  a.send(2, api::SetSize{16, 16});
  a.send(3, api::OpenVolume{"phantom:16"});
  EXPECT_EQ(a.reply(3)["type"], "ack");
  EXPECT_EQ(header_of(a.frame()).last_command, 3);
  a.close(1000);
  srv->thread.join();  // run() returns: no session is left
  EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(5));
  srv->thread = std::thread([] {});
  srv.reset();
}

// A session ended by a `close` request frees its place at once (it used to stay counted, so a
// server filled up with sessions long gone and refused everyone).
TEST(Server, AClosedSessionFreesItsPlace) {
  ServerConfig cfg;
  cfg.max_sessions = 1;
  Running srv(cfg);
  for (int i = 0; i < 3; ++i) {
    Client c(srv.port());
    c.send(1, api::Hello{});
    ASSERT_EQ(c.reply(1)["type"], "ack") << "session " << i;
    c.send(2, api::Close{});
    EXPECT_EQ(c.reply(2)["type"], "ack");
    const client::Ended end = c.wait_end();  // the server's close
    EXPECT_TRUE(end.closed) << end.error;
    for (int k = 0; k < 100 && http_status(srv.port(), "/readyz") != 200; ++k)
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    EXPECT_EQ(http_status(srv.port(), "/readyz"), 200) << "session " << i;
  }
}

// Slow clients and floods of connections: a client address gets at most max_connections_per_ip
// connections (the next gets 503 and is closed) and a connection that sends no request header
// within handshake_timeout_s is closed, which frees its place; a token is compared whole.
TEST(Server, ConnectionCapsAndSlowClients) {
  ServerConfig cfg;
  cfg.max_connections_per_ip = 3;
  cfg.handshake_timeout_s = 0.5;
  cfg.token = "s3cret";
  Running srv(cfg);
  net::io_context ioc;
  std::vector<std::unique_ptr<tcp::socket>> idle;
  for (int i = 0; i < 3; ++i) {
    idle.push_back(std::make_unique<tcp::socket>(ioc));
    idle.back()->connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), std::uint16_t(srv.port())));
    net::write(*idle.back(), net::buffer(std::string("GET /healthz HTTP/1.1\r\n")));  // never finished
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  // Over the cap: a probe is still answered (the reserve kept for probes), anything else is 503.
  for (const auto& [request, expect] : std::vector<std::pair<std::string, std::string>>{
           {"GET /index.html HTTP/1.1\r\nHost: x\r\n\r\n", "503"}, {"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n", "200"}}) {
    tcp::socket extra(ioc);
    extra.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), std::uint16_t(srv.port())));
    net::write(extra, net::buffer(request));
    std::string got(256, '\0');
    boost::system::error_code ec;
    const std::size_t n = net::read(extra, net::buffer(got), ec);
    EXPECT_NE(got.substr(0, n).find(expect), std::string::npos) << request << got.substr(0, n);
  }
  // The slow ones are cut off after the timeout: each sees its connection end.
  for (auto& sock : idle) {
    char c;
    boost::system::error_code ec;
    const auto t0 = std::chrono::steady_clock::now();
    sock->read_some(net::buffer(&c, 1), ec);
    EXPECT_TRUE(ec) << "a slow connection was kept";
    EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(3));
  }
  EXPECT_EQ(http_status(srv.port(), "/healthz"), 200);  // room again
  EXPECT_EQ(upgrade_status(srv.port(), "/ws?token=s3cre"), 401);   // a prefix is not the token
  EXPECT_EQ(upgrade_status(srv.port(), "/ws?token=s3cretX"), 401);  // nor a longer one
  Client ok(srv.port(), "/ws?token=s3cret");
  ok.send(1, api::Hello{});
  EXPECT_EQ(ok.reply(1)["type"], "ack");
}

// A drain with a session that does not move ends at the drain time with 1001.
TEST(Server, DrainClosesSessionsThatStayWithGoingAway) {
  ServerConfig cfg;
  cfg.drain_s = 0.5;
  auto srv = std::make_unique<Running>(cfg);
  Client a(srv->port());
  a.send(1, api::Hello{});
  a.reply(1);
  const auto t0 = std::chrono::steady_clock::now();
  srv->server.drain();
  const client::Ended end = a.wait_end();
  EXPECT_TRUE(end.closed) << end.error;
  EXPECT_EQ(end.close_code, 1001);  // going away
  EXPECT_GE(std::chrono::steady_clock::now() - t0, std::chrono::milliseconds(400));
  srv.reset();
}

// Several render threads: each session's frames still come in order, each reflects a command
// no older than its predecessor's, and every session ends on its last command.
TEST(Server, FramesStayInOrderWithSeveralRenderThreads) {
  ServerConfig cfg;
  cfg.render_threads = 3;
  cfg.max_sessions = 4;
  Running srv(cfg);
  std::vector<std::unique_ptr<Client>> clients;
  for (int i = 0; i < 4; ++i) {
    clients.push_back(std::make_unique<Client>(srv.port()));
    clients.back()->send(1, api::SetSize{32, 32});
    clients.back()->send(2, api::OpenVolume{"phantom:16"});
  }
  for (int step = 0; step < 10; ++step)
    for (auto& c : clients) c->send(10 + step, api::Orbit{5});
  for (auto& c : clients) {
    std::uint64_t frame = 0;
    std::int64_t command = -1;
    api::FrameHeader h;
    do {
      h = header_of(c->frame());
      EXPECT_GT(h.frame, frame);
      EXPECT_GE(h.last_command, command);
      frame = h.frame;
      command = h.last_command;
      c->send(1000 + std::int64_t(frame), api::AckFrame{frame});
    } while (h.last_command != 19);
  }
}


// The client library's asynchronous side (what cutaway-load runs on): sessions on one Loop of
// two threads, each driven from its own handlers and timers (AsyncConnection::at), get their
// frames in order, and each ends once when it closes; a connection to a port nobody listens
// on ends with the reason. Under TSan (the Server filter) this is the strand's test too.
TEST(Server, AsyncClientsOnOneLoopEachGetTheirFramesInOrder) {
  Running srv({});
  struct Drive {
    std::shared_ptr<client::AsyncConnection> conn;
    std::vector<std::uint64_t> frames;
    std::int64_t next = 10;
    int ended = 0;
    std::string why;
  };
  constexpr int kSessions = 4, kFrames = 5;
  client::Loop loop;
  std::vector<std::unique_ptr<Drive>> drives;
  std::atomic<int> running{kSessions + 1};
  auto finished = [&] {
    if (--running == 0) loop.stop();
  };
  for (int i = 0; i <= kSessions; ++i) {
    drives.push_back(std::make_unique<Drive>());
    Drive* d = drives.back().get();
    const bool refused = i == kSessions;  // the last one has no server
    client::AsyncConnection::Handlers h;
    h.opened = [d, i] {
      d->conn->send(1, api::SetSize{16 + 8 * i, 16});
      d->conn->send(2, api::OpenVolume{"phantom:16"});
    };
    h.message = [d](client::Message&& m) {
      if (!m.binary) return;
      const api::FrameHeader fh = m.header();
      d->frames.push_back(fh.frame);
      d->conn->send(d->next++, api::AckFrame{fh.frame});
      if (d->frames.size() == std::size_t(kFrames)) d->conn->send(3, api::Close{});
      else d->conn->at(std::chrono::steady_clock::now() + std::chrono::milliseconds(2), [d] { d->conn->send(d->next++, api::Orbit{5}); });
    };
    h.ended = [d, &finished](const std::string& why) {
      d->why = why;
      if (++d->ended == 1) finished();
    };
    d->conn = client::AsyncConnection::create(loop, refused ? client::Endpoint{"127.0.0.1", "1"} : local(srv.port()), "/ws", std::move(h));
    loop.after(std::chrono::milliseconds(5 * i), [d] { d->conn->start(); });
  }
  loop.after(std::chrono::seconds(60), [&] {
    ADD_FAILURE() << "the sessions did not end within 60 s";
    loop.stop();
  });
  loop.run(2);
  for (int i = 0; i < kSessions; ++i) {
    const Drive& d = *drives[std::size_t(i)];
    ASSERT_EQ(d.frames.size(), std::size_t(kFrames)) << "session " << i << ": " << d.why;
    for (std::size_t k = 1; k < d.frames.size(); ++k) EXPECT_GT(d.frames[k], d.frames[k - 1]) << "session " << i;
    EXPECT_EQ(d.ended, 1) << "session " << i;
  }
  EXPECT_EQ(drives.back()->ended, 1);
  EXPECT_NE(drives.back()->why.find("connect"), std::string::npos) << drives.back()->why;
  for (auto& d : drives) d->conn.reset();  // before the loop: it outlives its connections
}

// The GPU's memory really exhausted (as by another process on a shared card, not the server's
// budget): a session whose volume does not fit gets a clear error for its frames, the session
// already on the card keeps being served (on the same render thread, after the failure), and
// once memory is free again the first session's next frame renders.
#if defined(CUTAWAY_HAVE_CUDA)
class GpuHog {  // takes every byte cudaMalloc gives, in smaller and smaller pieces
 public:
  GpuHog() {
    for (std::size_t piece : {std::size_t(1) << 30, std::size_t(1) << 26, std::size_t(1) << 20}) {
      for (;;) {
        void* p = nullptr;
        if (cudaMalloc(&p, piece) != cudaSuccess) {
          (void)cudaGetLastError();
          break;
        }
        held_.push_back(p);
        bytes_ += piece;
      }
    }
  }
  ~GpuHog() { release(); }
  GpuHog(const GpuHog&) = delete;
  GpuHog& operator=(const GpuHog&) = delete;
  void release() {
    for (void* p : held_) cudaFree(p);
    held_.clear();
  }
  std::size_t bytes() const { return bytes_; }

 private:
  std::vector<void*> held_;
  std::size_t bytes_ = 0;
};
#endif

// A missing frame must fail a test, not hang it. Asio turns a receive timeout (SO_RCVTIMEO) into
// an endless poll, so this shuts the watched sockets down after `limit`, which ends a blocked read
// with an error. It holds duplicates of the descriptors: the sockets outlive their clients until
// it stops, so it never shuts down a descriptor number the process has since reused.
class ReadWatchdog {
 public:
  explicit ReadWatchdog(std::chrono::seconds limit)
      : thread_([this, limit] {
          std::unique_lock<std::mutex> lock(mutex_);
          if (cv_.wait_for(lock, limit, [this] { return done_; })) return;
          ADD_FAILURE() << "no reply or frame within " << limit.count() << " s: the sockets are shut down";
          for (int fd : fds_) ::shutdown(fd, SHUT_RDWR);
        }) {}
  ~ReadWatchdog() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      done_ = true;
    }
    cv_.notify_all();
    thread_.join();
    for (int fd : fds_) ::close(fd);
  }
  ReadWatchdog(const ReadWatchdog&) = delete;
  ReadWatchdog& operator=(const ReadWatchdog&) = delete;
  void watch(int fd) {
    std::lock_guard<std::mutex> lock(mutex_);
    const int copy = ::dup(fd);
    if (copy >= 0) fds_.push_back(copy);
  }

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  bool done_ = false;
  std::vector<int> fds_;
  std::thread thread_;  // last: starts once the members it uses exist
};

TEST(ServerGpu, ExhaustedGpuMemoryFailsOnlyTheSessionThatNeedsMore) {
#if !defined(CUTAWAY_HAVE_CUDA)
  GTEST_SKIP() << "GPU test skipped: built without CUDA";
#else
  std::string why;
  if (!cuda_available(&why)) GTEST_SKIP() << "GPU test skipped: " << why;
  ServerConfig cfg;
  cfg.render_threads = 1;  // both sessions' frames on one thread: one's failure must not be the other's
  Running srv(cfg, "cuda");
  ReadWatchdog watchdog(std::chrono::seconds(60));
  const auto with_timeout = [&](Client& c) { watchdog.watch(c.native_handle()); };
  std::int64_t id = 100;
  const auto orbit_frame = [&](Client& c) {  // an orbit, its ack and a frame that shows it
    const std::int64_t rid = ++id;
    c.send(rid, api::Orbit{3});
    EXPECT_EQ(c.reply(rid)["type"], "ack");
    for (;;) {
      const api::FrameHeader h = header_of(c.frame());
      c.send(++id, api::AckFrame{h.frame});
      if (h.last_command >= rid) return h;
    }
  };
  Client a(srv.port());
  with_timeout(a);
  a.send(1, api::SetSize{64, 64});
  a.send(2, api::OpenVolume{"phantom:32"});
  ASSERT_EQ(a.reply(2)["type"], "ack");
  orbit_frame(a);

  GpuHog hog;
  ASSERT_GT(hog.bytes(), std::size_t(1) << 30);
  std::size_t free_bytes = 0, total = 0;
  ASSERT_EQ(cudaMemGetInfo(&free_bytes, &total), cudaSuccess);
  ASSERT_LT(free_bytes, std::size_t(64) << 20) << "the hog left room for the volume";

  Client b(srv.port());
  with_timeout(b);
  b.send(1, api::SetSize{64, 64});
  b.send(2, api::OpenVolume{"phantom:320"});  // 62.5 MiB of i16 on the card
  EXPECT_EQ(b.reply(2)["type"], "ack");  // read on the CPU side
  const json e = b.reply(-1);  // its first frame's error
  EXPECT_EQ(e["type"], "error");
  EXPECT_EQ(e["code"], "render");
  EXPECT_NE(e.value("message", "").find("out of memory"), std::string::npos) << e.dump();
  EXPECT_EQ(e.value("message", "").find('/'), std::string::npos) << "no build path in a client's text: " << e.dump();

  for (int i = 0; i < 3; ++i) orbit_frame(a);  // still served, after b's failure on the same thread

  hog.release();
  const api::FrameHeader h = orbit_frame(b);  // memory back: b renders
  EXPECT_EQ(h.width, 64);
  orbit_frame(a);
#endif
}

}  // namespace
}  // namespace cutaway::server
