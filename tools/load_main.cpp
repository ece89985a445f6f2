// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// cutaway-load: many sessions of scripted interaction against a running cutaway-server, with
// command-to-frame latency (from the frame headers: client round trip, the server's share, the
// network's rest; no clock sync needed), the server's share in parts (waiting for a render, render,
// encode, delivery to the socket), fps, frame-gap jitter, bytes,
// errors and coalesced commands, per session and overall. Exits 3 when an SLO is missed.
// A command's latency runs from its send to the first frame that reflects it (a frame shows
// every command up to its last_command), so a command coalesced with later ones counts too.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <atomic>
#include <deque>
#include <functional>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <set>
#include <thread>

#include "kernels/core/quality.hpp"
#include "kernels/parts/exploded.hpp"
#include "protocol/client/client.hpp"
#include "tools/cli.hpp"

using nlohmann::json;
using Clock = std::chrono::steady_clock;
using namespace cutaway;

namespace {

const char* kUsage = R"(cutaway-load: scripted sessions against a running cutaway-server

  --url HOST:PORT        the server, or ws://HOST:PORT (default 127.0.0.1:8080)
  --token T              the server's token, if it has one
  --sessions N           sessions (default 4); with --capacity the most to try
  --ramp S               seconds over which the sessions start (default 1)
  --duration S           seconds each session is measured (default 10), after
  --warmup S             seconds it drives first, unmeasured (default 1: first frames fill caches)
  --rate R               commands per second per session (default 30)
  --volume NAME          what each session opens (default phantom:256)
  --size WxH             view size (default 512x512)
  --quality NAME         quality while interacting (default interactive)
  --script orbit|mixed   orbit only, or orbit with zooms, cut changes and explode animations (default mixed)
  --phase random|even|together
                         where in the command period each session sends: a phase drawn per
                         session (default: independent clients), spread evenly (the best case),
                         or all at once (the worst: every session's frame due together)
  --json FILE            write {"overall": {...}, "sessions": [...]} (with --capacity: every step)
  --slo-p99-ms MS        exit 3 when the overall p99 command-to-frame latency is above MS
  --min-fps F            exit 3 when a session's delivered fps is below F
  --capacity             after an uncounted warm-up round, double the session count from --from
                         (default 1) up to --sessions while the SLOs hold, then bisect; print the
                         largest count that met them
)";

double ms_between(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }

struct Options {
  client::Endpoint server;
  std::string token, volume = "phantom:256", quality = "interactive", script = "mixed", phase = "random";
  int width = 512, height = 512;
  double duration_s = 10, rate = 30;
  double warmup_s = 1;  // driven but not measured: the first frames build caches and upload the volume
};

struct SessionStats {
  std::vector<double> latency, network, server, render, encode, gaps;
  // The server's share split further: a command's receipt to the render start of the first frame
  // that shows it (waiting for a render thread, or for the session's window of frames), and, per
  // frame, encode end to the frame's
  // hand-off to its connection (the header's send time; the socket's write is the network's).
  std::vector<double> wait, deliver;
  std::uint64_t frames = 0, bytes = 0, errors = 0, commands = 0, acked_commands = 0;
  std::uint64_t unanswered = 0;  // commands no frame had reflected when the session ended
  std::set<std::int64_t> shown;  // commands a frame reflected
  double active_s = 0;
  std::string first_error;
};

// One session: a state machine on its connection's strand (every handler and timer of it runs
// there, one at a time).
class LoadSession {
 public:
  // epoch: the run's start, from which every session's phase is counted; of n sessions.
  LoadSession(client::Loop& loop, const Options& o, int index, int n, Clock::time_point epoch)
      : o_(o), index_(index), epoch_(epoch), phase_(phase_of(o.phase, index, n)) {
    client::AsyncConnection::Handlers h;
    h.opened = [this] { on_open(); };
    h.message = [this](client::Message&& m) { on_message(std::move(m)); };
    h.ended = [this](const std::string& what) {
      if (!closing_) fail(what);
      end();
    };
    conn_ = client::AsyncConnection::create(loop, o.server, client::ws_target(o.token), std::move(h));
  }

  void start() { conn_->start(); }

  SessionStats stats;
  std::function<void()> finished;  // called once, when the session's connection has ended

 private:
  void end() {
    if (ended_) return;
    ended_ = true;
    if (finished) finished();
  }

  void on_open() {
    conn_->send(1, api::Hello{api::kProtocolVersion, "cutaway-load"});
    conn_->send(2, api::SetSize{o_.width, o_.height});
    api::SetQuality q;
    q.interactive = quality_preset(o_.quality);
    q.still = quality_preset("standard");
    q.idle_s = 0.5;
    conn_->send(3, q);
    conn_->send(4, api::OpenVolume{o_.volume});
  }

  void fail(const std::string& what) {
    ++stats.errors;
    if (stats.first_error.empty()) stats.first_error = what;
    done_ = true;
    end();
  }

  void on_message(client::Message&& m) {
    const auto now = Clock::now();
    if (!m.binary) {
      const json j = json::parse(m.data, nullptr, false);
      if (j.is_discarded() || j.value("type", "") == "error") {
        ++stats.errors;
        if (stats.first_error.empty()) stats.first_error = m.data.substr(0, 300);
      } else if (j.value("type", "") == "ack" && j.value("id", -1) == 4 && !driving_) {
        begin_driving();
      }
      return;
    }
    const api::FrameHeader h = m.header();
    conn_->send(100000000 + std::int64_t(h.frame), api::AckFrame{h.frame});
    if (!driving_ || !measuring(now)) return;
    ++stats.frames;
    stats.bytes += m.data.size();
    if (have_last_frame_) stats.gaps.push_back(ms_between(last_frame_, now));
    last_frame_ = now;
    have_last_frame_ = true;
    const double server = double(h.send_us - h.received_us) * 1e-3;
    stats.server.push_back(server);
    stats.render.push_back(double(h.render_end_us - h.render_start_us) * 1e-3);
    stats.encode.push_back(double(h.encode_end_us - h.render_end_us) * 1e-3);
    stats.deliver.push_back(double(h.send_us - h.encode_end_us) * 1e-3);
    // Every command up to the frame's last is answered by this frame: one that was coalesced with
    // later ones waited until now too. Network time is known only for the last (its receipt is
    // in the header).
    const auto end = sent_.upper_bound(h.last_command);
    for (auto it = sent_.begin(); it != end; ++it) {
      const double l = ms_between(it->second, now);
      stats.latency.push_back(l);
      if (it->first == h.last_command) {
        stats.shown.insert(h.last_command);
        stats.network.push_back(std::max(0.0, l - server));
        // The first frame of its command only: a still or an animation's later frames show the
        // same command and wait for their time, not for a render thread.
        stats.wait.push_back(double(h.render_start_us - h.received_us) * 1e-3);
      }
    }
    sent_.erase(sent_.begin(), end);
  }

  // The session drives at its phase of the command period, counted from the run's epoch, not
  // from when its volume opened: sessions whose opens were answered together (a load's replies
  // come out at once) sent in step for the whole run before, and a step of a capacity search
  // measured whichever clumping its opens happened to make.
  void begin_driving() {
    driving_ = true;
    const auto period = this->period();
    const auto now = Clock::now();
    start_ = epoch_ + std::chrono::duration_cast<Clock::duration>(period * phase_);
    if (start_ < now) start_ += period * ((now - start_) / period + 1);
    measure_from_ = start_ + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(o_.warmup_s));
    conn_->at(start_, [this] {
      if (!done_) tick();
    });
  }
  Clock::duration period() const {
    return std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(1.0 / o_.rate));
  }
  // Session `index`'s phase in [0, 1) of the period: drawn (a hash of the index, so that runs
  // repeat), index / n, or 0.
  static double phase_of(const std::string& how, int index, int n) {
    if (how == "together") return 0;
    if (how == "even") return double(index) / std::max(1, n);
    std::uint64_t z = std::uint64_t(index) + 0x9E3779B97F4A7C15ull;  // splitmix64
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return double((z ^ (z >> 31)) >> 11) * 0x1.0p-53;
  }
  bool measuring(Clock::time_point t) const { return t >= measure_from_; }

  // The scripted interaction: orbit steps; with `mixed`, every 10th a zoom (in, then out),
  // every 40th a cut change (slabs, then none), every 20th a step of the explosion's progress.
  api::Request next_command(std::int64_t id, std::uint64_t k) {
    api::Request r;
    r.id = id;
    if (o_.script == "mixed" && k % 40 == 39) {
      cut_ = !cut_;
      api::SetCut c;
      if (cut_) {
        CutSpec slabs;
        slabs.slab_axis = 2;  // patient z
        slabs.slabs = 4;
        c.cut = slabs;
      }
      r.body = c;
    } else if (o_.script == "mixed" && k % 20 == 19 && cut_) {
      explode_ = explode_ > 0.5 ? 0.0 : 1.0;
      api::SetLayout l;
      l.layout.k.progress = explode_;
      l.animation_s = 0.3;
      r.body = l;
    } else if (o_.script == "mixed" && k % 10 == 9) {
      r.body = api::Zoom{(k / 10) % 2 ? 1.1 : 1 / 1.1};
    } else {
      r.body = api::Orbit{2.0, (k / 45) % 2 ? -0.5 : 0.5};
    }
    return r;
  }

  void tick() {
    const auto now = Clock::now();
    if (ms_between(start_, now) >= (o_.warmup_s + o_.duration_s) * 1000) {
      stats.active_s = ms_between(measure_from_, now) * 1e-3;
      stats.unanswered = sent_.size();
      closing_ = true;
      done_ = true;
      conn_->send(5, api::Close{});
      return;
    }
    const std::int64_t id = next_++;
    if (measuring(now)) {
      sent_[id] = now;
      ++stats.commands;
    }
    conn_->send(next_command(id, std::uint64_t(id - 10)));
    conn_->at(start_ + period() * (id - 9), [this] {
      if (!done_) tick();
    });
  }

  std::shared_ptr<client::AsyncConnection> conn_;
  const Options& o_;
  int index_;
  Clock::time_point epoch_;
  double phase_;
  std::map<std::int64_t, Clock::time_point> sent_;
  Clock::time_point start_, measure_from_, last_frame_;
  bool have_last_frame_ = false, driving_ = false, done_ = false, closing_ = false, cut_ = false, ended_ = false;
  double explode_ = 0;
  std::int64_t next_ = 10;
};

double stddev(const std::vector<double>& v) {
  if (v.size() < 2) return 0;
  double m = 0;
  for (double x : v) m += x;
  m /= double(v.size());
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / double(v.size() - 1));
}

json summary(const SessionStats& s) {
  const double t = std::max(1e-9, s.active_s);
  return {{"frames", s.frames}, {"errors", s.errors}, {"fps", double(s.frames) / t}, {"bytes_per_s", double(s.bytes) / t},
          {"commands", s.commands}, {"coalesced", s.commands - std::min<std::uint64_t>(s.commands, s.shown.size())},
          {"unanswered", s.unanswered},
          {"latency_ms", {{"p50", cli::percentile(s.latency, 0.5)}, {"p95", cli::percentile(s.latency, 0.95)}, {"p99", cli::percentile(s.latency, 0.99)}}},
          {"network_ms_p50", cli::percentile(s.network, 0.5)}, {"server_ms_p50", cli::percentile(s.server, 0.5)},
          {"render_ms_p50", cli::percentile(s.render, 0.5)}, {"encode_ms_p50", cli::percentile(s.encode, 0.5)},
          {"wait_ms_p50", cli::percentile(s.wait, 0.5)}, {"wait_ms_p99", cli::percentile(s.wait, 0.99)},
          {"deliver_ms_p50", cli::percentile(s.deliver, 0.5)}, {"deliver_ms_p99", cli::percentile(s.deliver, 0.99)},
          {"frame_gap_ms", {{"mean", s.gaps.empty() ? 0.0 : t * 1000 / double(s.gaps.size() + 1)}, {"stddev", stddev(s.gaps)}}},
          {"first_error", s.first_error}};
}

// Runs n sessions to the end; returns {"overall", "sessions"}.
json run(const Options& o, int n, double ramp_s) {
  client::Loop loop;  // before the sessions: it outlives their connections
  std::vector<std::unique_ptr<LoadSession>> sessions;
  std::atomic<int> running{n};
  const Clock::time_point epoch = Clock::now();
  for (int i = 0; i < n; ++i) {
    sessions.push_back(std::make_unique<LoadSession>(loop, o, i, n, epoch));
    sessions.back()->finished = [&] {
      if (--running == 0) loop.stop();
    };
  }
  for (int i = 0; i < n; ++i)
    loop.after(std::chrono::milliseconds(std::int64_t(ramp_s * 1000 * i / std::max(1, n))), [s = sessions[std::size_t(i)].get()] { s->start(); });
  // Sessions that hang (a server that stops answering) end with the deadline.
  loop.after(std::chrono::milliseconds(std::int64_t((o.duration_s + ramp_s + 30) * 1000)), [&] { loop.stop(); });
  loop.run(std::max(1u, std::min(4u, std::thread::hardware_concurrency())));
  SessionStats all;
  json per = json::array();
  double fps_min = 1e300;
  for (auto& s : sessions) {
    const SessionStats& st = s->stats;
    per.push_back(summary(st));
    fps_min = std::min(fps_min, double(st.frames) / std::max(1e-9, st.active_s));
    for (std::vector<double> SessionStats::*v : {&SessionStats::latency, &SessionStats::network, &SessionStats::server,
                                                  &SessionStats::render, &SessionStats::encode, &SessionStats::gaps,
                                                  &SessionStats::wait, &SessionStats::deliver})
      (all.*v).insert((all.*v).end(), (st.*v).begin(), (st.*v).end());
    all.frames += st.frames, all.bytes += st.bytes, all.errors += st.errors, all.commands += st.commands;
    all.unanswered += st.unanswered;
    all.active_s = std::max(all.active_s, st.active_s);
    if (all.first_error.empty()) all.first_error = st.first_error;
  }
  json overall = summary(all);  // its "coalesced" is the sessions' sum (ids repeat across sessions)
  std::uint64_t coalesced = 0;
  for (const auto& p : per) coalesced += p["coalesced"].get<std::uint64_t>();
  overall["coalesced"] = coalesced;
  overall["sessions"] = n;
  overall["fps_per_session_min"] = n ? fps_min : 0.0;
  overall["fps"] = double(all.frames) / std::max(1e-9, all.active_s);
  return {{"overall", overall}, {"sessions", per}};
}

void print(const json& r) {
  std::printf("%8s %7s %7s %9s %9s %9s %9s %9s %9s %9s %9s %8s %7s %9s\n", "session", "frames", "fps", "p50 ms", "p95 ms", "p99 ms",
              "net p50", "wait", "render", "encode", "deliver", "jitter", "errors", "coalesced");
  auto row = [](const std::string& name, const json& s) {
    std::printf("%8s %7llu %7.1f %9.2f %9.2f %9.2f %9.2f %9.2f %9.2f %9.2f %9.2f %8.2f %7llu %9llu\n", name.c_str(),
                (unsigned long long)s["frames"].get<std::uint64_t>(), s["fps"].get<double>(), s["latency_ms"]["p50"].get<double>(),
                s["latency_ms"]["p95"].get<double>(), s["latency_ms"]["p99"].get<double>(), s["network_ms_p50"].get<double>(),
                s["wait_ms_p50"].get<double>(), s["render_ms_p50"].get<double>(), s["encode_ms_p50"].get<double>(),
                s["deliver_ms_p50"].get<double>(), s["frame_gap_ms"]["stddev"].get<double>(),
                (unsigned long long)s["errors"].get<std::uint64_t>(), (unsigned long long)s["coalesced"].get<std::uint64_t>());
  };
  for (std::size_t i = 0; i < r["sessions"].size(); ++i) row(std::to_string(i), r["sessions"][i]);
  row("all", r["overall"]);
  const std::string err = r["overall"]["first_error"];
  if (!err.empty()) std::printf("first error: %s\n", err.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const cli::Args a(argc, argv, {"help", "capacity"},
                      {"url", "token", "sessions", "ramp", "duration", "rate", "volume", "size", "quality", "script", "json",
                       "slo-p99-ms", "min-fps", "warmup", "from", "phase"});
    if (a.has("help")) {
      std::cout << kUsage;
      return 0;
    }
    Options o;
    o.server = client::parse_endpoint(a.get("url", "127.0.0.1:8080"));
    o.token = a.get("token");
    o.volume = a.get("volume", o.volume);
    o.quality = a.get("quality", o.quality);
    o.script = a.get("script", o.script);
    if (o.script != "orbit" && o.script != "mixed") throw std::runtime_error("--script must be orbit or mixed");
    o.phase = a.get("phase", o.phase);
    if (o.phase != "random" && o.phase != "even" && o.phase != "together")
      throw std::runtime_error("--phase must be random, even or together");
    a.size("size", o.width, o.height);
    o.duration_s = a.number("duration", 10, 0.5, 86400);
    o.rate = a.number("rate", 30, 0.1, 1000);
    o.warmup_s = a.number("warmup", 1, 0, 3600);
    const int sessions = int(a.number("sessions", 4, 1, 10000));
    const double ramp = a.number("ramp", 1, 0, 3600);
    const double slo = a.has("slo-p99-ms") ? a.number("slo-p99-ms", 0, 0, 1e7) : -1;
    const double min_fps = a.has("min-fps") ? a.number("min-fps", 0, 0, 1e4) : -1;
    auto meets = [&](const json& r) {
      const json& ov = r["overall"];
      return ov["errors"].get<std::uint64_t>() == 0 && (slo < 0 || ov["latency_ms"]["p99"].get<double>() <= slo) &&
             (min_fps < 0 || ov["fps_per_session_min"].get<double>() >= min_fps);
    };
    json out;
    bool ok = true;
    if (a.has("capacity")) {
      json steps = json::array();
      int best = 0, failed = 0;
      auto step = [&](int n) {
        std::printf("== %d session(s)\n", n);
        const json r = run(o, n, ramp * n / std::max(1, sessions) + 0.2);
        print(r);
        steps.push_back(r);
        return meets(r);
      };
      // A first round, not counted, loads the volume and starts the server's renderers, so that
      // the first measured step is not a cold start.
      const int from = int(a.number("from", 1, 1, sessions));
      {
        Options w = o;
        w.duration_s = 2;
        std::printf("== warm-up: %d session(s), not counted\n", std::min(from, 4));
        run(w, std::min(from, 4), 0.2);
      }
      // Double until the SLOs fail, then bisect to within an eighth.
      best = 0;
      for (int n = from; n <= sessions; n = n * 2 > sessions && n < sessions ? sessions : n * 2) {
        if (!step(n)) {
          failed = n;
          break;
        }
        best = n;
        if (n == sessions) break;
      }
      while (failed && failed - best > std::max(1, best / 8)) {
        const int mid = (best + failed) / 2;
        if (step(mid)) best = mid;
        else failed = mid;
      }
      std::printf("capacity: %d session(s) met the SLOs (p99 <= %g ms, fps >= %g, no errors)\n", best, slo, min_fps);
      out = {{"capacity", best}, {"steps", steps}};
      ok = best > 0;
    } else {
      out = run(o, sessions, ramp);
      print(out);
      ok = meets(out);
      if (!ok) std::printf("SLO missed\n");
    }
    out["options"] = {{"url", a.get("url", "127.0.0.1:8080")}, {"volume", o.volume}, {"width", o.width}, {"height", o.height},
                      {"quality", o.quality}, {"rate", o.rate}, {"duration_s", o.duration_s}, {"warmup_s", o.warmup_s}, {"script", o.script}, {"phase", o.phase},
                      {"slo_p99_ms", slo}, {"min_fps", min_fps}};
    if (a.has("json")) std::ofstream(a.get("json")) << out.dump(2) << "\n";
    return ok ? 0 : 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cutaway-load: %s\n", e.what());
    return 2;
  }
}
