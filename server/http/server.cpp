// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The server: accept (with the connection caps and the probe reserve), run, drain, stop and
// /metrics. Connections are in http_connection.cpp and ws_connection.cpp, routing in routes.cpp,
// rendering in server/scheduler.
#include "server/http/server_impl.hpp"

namespace cutaway::server {

namespace {

// CPU seconds (user + system) of this process's threads by name, from /proc/self/task (Linux; empty
// elsewhere): whether the render, network or JPEG threads are the ones that are saturated.
std::string thread_cpu_text() {
  std::map<std::string, double> by_name;
  std::error_code ec;
  const double tick = 1.0 / double(sysconf(_SC_CLK_TCK));
  for (const auto& task : std::filesystem::directory_iterator("/proc/self/task", ec)) {
    std::ifstream comm(task.path() / "comm"), stat(task.path() / "stat");
    std::string name, line;
    if (!std::getline(comm, name) || !std::getline(stat, line)) continue;
    // Fields after the ")" that ends the name: state is field 3; utime and stime are 14 and 15.
    const std::size_t close = line.rfind(')');
    if (close == std::string::npos) continue;
    std::istringstream rest(line.substr(close + 1));
    std::string field;
    double utime = 0, stime = 0;
    for (int f = 3; f <= 15 && rest >> field; ++f) {
      if (f == 14) utime = std::strtod(field.c_str(), nullptr);
      if (f == 15) stime = std::strtod(field.c_str(), nullptr);
    }
    by_name[name] += (utime + stime) * tick;
  }
  if (by_name.empty()) return {};
  std::string m =
      "# HELP cutaway_thread_cpu_seconds_total CPU time of the server's threads by name\n"
      "# TYPE cutaway_thread_cpu_seconds_total counter\n";
  for (const auto& [name, secs] : by_name) {
    std::string label;
    for (char c : name) label += c == '"' || c == '\\' ? '_' : c;
    m +=
        "cutaway_thread_cpu_seconds_total{thread=\"" + label + "\"} " + std::to_string(secs) + "\n";
  }
  return m;
}

}  // namespace

void Server::Impl::accept() {
  acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket s) {
    if (ec) {
      if (!stopping) spdlog::warn("accept: {}", ec.message());
    } else {
      // Small messages (replies, acks) must not wait for Nagle's algorithm and delayed ACKs.
      beast::error_code nd;
      s.set_option(tcp::no_delay(true), nd);
      const auto peer = s.remote_endpoint(nd);
      const std::string ip = nd ? std::string("?") : peer.address().to_string();
      bool probe_only = false;
      if (auto ticket = admit(ip, &probe_only)) {
        start_http(std::move(s), *this, std::move(ticket), ip, probe_only);
      } else {
        // Over the caps: a short answer where the socket takes it at once, then closed.
        static const std::string busy =
            "HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain\r\nContent-Length: "
            "21\r\nConnection: close\r\n\r\n"
            "too many connections\n";
        s.non_blocking(true, nd);
        net::write(s, net::buffer(busy), nd);
        s.close(nd);
      }
    }
    if (!stopping) accept();
  });
}

std::string Server::Impl::metrics_text() {
  std::string m;
  auto sample = [&](const char* type, const char* name, const char* help, double v) {
    m += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " " + type + "\n" +
         name + " " + std::to_string(v) + "\n";
  };
  auto line = [&](const char* name, const char* help, double v) {
    sample("counter", name, help, v);
  };
  auto gauge = [&](const char* name, const char* help, double v) {
    sample("gauge", name, help, v);
  };
  line("cutaway_sessions_opened_total", "WebSocket sessions accepted",
       double(metrics.sessions_opened));
  line("cutaway_sessions_refused_total", "sessions refused (full or draining)",
       double(metrics.sessions_refused));
  line("cutaway_frames_total", "frames sent", double(metrics.frames));
  line("cutaway_requests_total", "requests received", double(metrics.requests));
  line("cutaway_request_errors_total", "requests answered with an error",
       double(metrics.request_errors));
  m += metrics.render.text("cutaway_render_seconds", "time to render a frame");
  m += metrics.encode.text("cutaway_encode_seconds", "time to encode a frame as JPEG");
  m += metrics.latency.text("cutaway_command_to_send_seconds",
                            "from receipt of the last command a frame shows to its send");
  m += metrics.pick.text("cutaway_render_pick_seconds",
                         "interactive frames (an animation's count from its command): from receipt of the last command a frame shows to a render thread's taking it");
  m += metrics.take.text("cutaway_render_take_seconds", "interactive frames: from a render thread's taking a frame to its render's start");
  line("cutaway_render_polled_picks_total",
       "frames a render thread found by its 5 ms poll rather than a wake-up (idle stills, animations)",
       double(metrics.render_polled_picks));
  line("cutaway_frames_stale_total",
       "frames dropped because a newer frame of the session had been sent",
       double(metrics.frames_stale));
  line("cutaway_jpeg_gpu_total", "frames encoded on the GPU (nvJPEG)", double(metrics.gpu_encodes));
  line("cutaway_jpeg_cpu_total", "frames encoded on the CPU (libjpeg-turbo)",
       double(metrics.cpu_encodes));
  line("cutaway_render_busy_seconds_total",
       "wall time the render threads spent taking, rendering and sending frames (over elapsed time "
       "and threads: their load)",
       double(metrics.render_busy_us) * 1e-6);
  gauge("cutaway_sessions", "sessions open now", double(session_count()));
  gauge("cutaway_render_oldest_seconds",
        "how long the frame longest without progress has gone without (0: none rendering)",
        scheduler.stalled().second);
  line("cutaway_frames_cancelled_total",
       "frames given up: their session left, new input made a still stale, or the server stopped",
       double(metrics.frames_cancelled));
  line("cutaway_still_passes_converged_total",
       "progressive stills' passes that changed no 8-bit level of the mean (not sent; that still's passes end)",
       double(metrics.still_passes_converged));
  line("cutaway_frames_failed_total",
       "frames that failed to render or encode (their session pauses until new input; each cause is told once)",
       double(metrics.frames_failed));
  line("cutaway_slow_consumers_total",
       "connections closed because their client let too many replies wait (--max-queued-mib)",
       double(metrics.slow_consumers));
  line("cutaway_renderers_retired_total", "closed sessions' renderers destroyed on a render thread",
       double(metrics.renderers_retired));
  gauge("cutaway_sessions_max", "the session cap (--max-sessions); /readyz is 503 at it",
        double(cfg.max_sessions));
  gauge("cutaway_draining", "1 while draining (SIGTERM) or stopping", draining ? 1.0 : 0.0);
  gauge("cutaway_connections", "TCP connections open now (HTTP and WebSocket)",
        double(connection_count()));
  line("cutaway_connections_refused_total",
       "connections refused: over --max-connections or the per-address cap",
       double(metrics.connections_refused));
  gauge("cutaway_volume_bytes",
        "bytes of the volumes loaded now (each has one GPU copy of this size)",
        double(catalog->resident_bytes()));
  gauge("cutaway_volume_budget_bytes", "the volume memory budget", double(cfg.memory_budget_bytes));
  m += thread_cpu_text();
  const ProcessMemory mem = process_memory();
  if (mem.resident)
    gauge("cutaway_resident_memory_bytes", "resident memory of the process (what a container's limit counts)",
          double(mem.resident));
  if (mem.has_heap) {
    gauge("cutaway_heap_in_use_bytes", "bytes the allocator has handed out and not had back",
          double(mem.heap_in_use));
    gauge("cutaway_heap_free_bytes",
          "bytes the allocator holds free (returned to the system every 10 s)", double(mem.heap_free));
  }
  line("cutaway_heap_trims_total", "times the allocator's free pages went back to the system",
       double(trims));
  line("cutaway_heap_trim_seconds_total", "time those took", double(trim_us) * 1e-6);
  std::uint64_t used = 0, total = 0;
  if (gpu_memory(&used, &total)) {
    gauge("cutaway_gpu_memory_used_bytes", "device memory in use on GPU 0 (all processes)",
          double(used));
    gauge("cutaway_gpu_memory_total_bytes", "device memory of GPU 0", double(total));
  }
  return m;
}

Server::Server(ServerConfig cfg) : impl_(std::make_unique<Impl>(std::move(cfg))) {}

Server::~Server() { stop(); }

void Server::run() {
  Impl& s = *impl_;
  const tcp::endpoint ep(net::ip::make_address(s.cfg.bind),
                         static_cast<unsigned short>(s.cfg.port));
  s.acceptor.open(ep.protocol());
  s.acceptor.set_option(net::socket_base::reuse_address(true));
  s.acceptor.bind(ep);
  s.acceptor.listen(net::socket_base::max_listen_connections);
  {
    std::lock_guard<std::mutex> lock(s.port_mutex);
    s.bound_port = s.acceptor.local_endpoint().port();
  }
  s.port_cv.notify_all();
  spdlog::info("cutaway-server listening on http://{}:{}/ (API at /ws)", s.cfg.bind, s.bound_port);
  s.loopback = ep.address().is_loopback();
  s.listers = std::make_unique<WorkQueue>(1, "cw-list");
  s.scheduler.start();
  const int io = s.cfg.io_threads > 0 ? s.cfg.io_threads : 2;
  spdlog::info("{} render thread(s), {} network thread(s), {} CPU JPEG thread(s)",
               s.scheduler.render_threads(), io, s.scheduler.encode_threads());
  if (dicom_supported()) {
    const std::string reader = dicom_reader();
    if (reader.empty())
      spdlog::warn(
          "DICOM: GDCM runs in this process (no cutaway-dicom-reader beside the server): a "
          "malformed file can stop it");
    else
      spdlog::info("DICOM: GDCM runs in its own process ({})", reader);
  }
  s.accept();
  net::post(s.acceptor.get_executor(), [&s] { s.trim_tick(); });
  // Every network thread's body catches: a handler's exception is logged and the loop goes on
  // (one escaping ioc.run() on the main thread once unwound past joinable threads: terminate).
  const auto serve = [&s](const char* name) {
    for (;;) try {
        s.ioc.run();
        return;
      } catch (const std::exception& e) {
        spdlog::error("{}: a network handler threw: {}", name, e.what());
      } catch (...) {
        spdlog::error("{}: a network handler threw an unknown exception", name);
      }
  };
  for (int i = 1; i < io; ++i)
    s.io_threads.emplace_back([&serve, i] {
      set_thread_name("cw-io" + std::to_string(i));
      serve("cw-io");
    });
  serve("main");
  for (auto& t : s.io_threads) t.join();
  s.io_threads.clear();
  // Loads and searches end on their own (a frame may not wait for them: they are off the lists).
  {
    std::unique_lock<std::mutex> lock(s.loaders_mutex);
    s.loaders_cv.wait(lock, [&s] { return s.loaders == 0; });
  }
  s.listers.reset();
  s.scheduler.stop();
}

void Server::stop() { impl_->stop(); }

void Server::Impl::stop() {
  draining = true;
  if (stopping.exchange(true)) return;
  spdlog::info("stopping: {} session(s) open", session_count());
  net::post(acceptor.get_executor(), [this] {
    beast::error_code ec;
    acceptor.close(ec);
    drain_timer.cancel();
    trim_timer.cancel();
    for_each_connection([](FrameSink& c) { close_going_away(c); });
    // Give the closes a moment, then stop the loop.
    auto timer = std::make_shared<net::steady_timer>(ioc, std::chrono::milliseconds(300));
    timer->async_wait([this, timer](beast::error_code) { ioc.stop(); });
  });
}

void Server::drain() {
  Impl& s = *impl_;
  if (s.draining.exchange(true)) {
    s.stop();
    return;
  }
  net::post(s.acceptor.get_executor(), [impl = impl_.get()] {
    Impl& s = *impl;
    const std::size_t told =
        s.for_each_connection([&s](FrameSink& c) { tell_draining(c, s.cfg.drain_s); });
    spdlog::info("draining: {} session(s) told to move within {} s", told, s.cfg.drain_s);
    s.drain_tick(std::chrono::steady_clock::now() +
                 std::chrono::microseconds(std::int64_t(s.cfg.drain_s * 1e6)));
  });
}

// On the acceptor's strand, every 100 ms: stop once no session is left or the time is up.
void Server::Impl::drain_tick(std::chrono::steady_clock::time_point deadline) {
  if (stopping) return;
  if (session_count() == 0 || std::chrono::steady_clock::now() >= deadline) {
    spdlog::info("drained: {} session(s) left to close", session_count());
    stop();
    return;
  }
  drain_timer.expires_after(std::chrono::milliseconds(100));
  drain_timer.async_wait([this, deadline](beast::error_code ec) {
    if (!ec) drain_tick(deadline);
  });
}

// On the acceptor's strand, every kTrimPeriod until the server stops.
void Server::Impl::trim_tick() {
  if (stopping) return;
  trim_us += std::uint64_t(release_free_heap() * 1e6);
  ++trims;
  trim_timer.expires_after(kTrimPeriod);
  trim_timer.async_wait([this](beast::error_code ec) {
    if (!ec) trim_tick();
  });
}

int Server::port() const {
  std::unique_lock<std::mutex> lock(impl_->port_mutex);
  impl_->port_cv.wait(lock, [&] { return impl_->bound_port >= 0; });
  return impl_->bound_port;
}

}  // namespace cutaway::server
