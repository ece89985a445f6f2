// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The server's shared state (Server::Impl) for its three Beast translation units: server.cpp
// (accept, drain, stop, metrics), http_connection.cpp and ws_connection.cpp. Internal: only
// those include it.

#include "server/http/process_memory.hpp"
#include "server/http/routes.hpp"
#include "server/http/server.hpp"

#include <utility>  // before Asio: Boost 1.74's awaitable.hpp uses std::exchange without it

#include <spdlog/spdlog.h>
#include <unistd.h>
#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <sstream>
#include <thread>

#include "kernels/core/error.hpp"
#include "kernels/core/thread_name.hpp"
#include "kernels/core/work_queue.hpp"
#include "kernels/io/dicom.hpp"
#include "kernels/io/io_util.hpp"
#include "kernels/render/renderer.hpp"
#include "protocol/messages.hpp"
#include "server/encode/encode.hpp"
#include "server/pacs/dicomweb.hpp"
#include "server/scheduler/scheduler.hpp"
#include "server/session/session.hpp"

namespace cutaway::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

struct Server::Impl {
  ServerConfig cfg;
  net::io_context ioc;
  tcp::acceptor acceptor{net::make_strand(ioc)};  // its handlers and stop() on one strand
  std::shared_ptr<Catalog> catalog;
  Metrics metrics;
  // draining: SIGTERM's drain or stop() began (/readyz 503, new sessions refused); stopping:
  // stop() began (the port closes, sessions are closed, run() returns).
  std::atomic<bool> draining{false}, stopping{false};
  std::string instance;  // cfg.instance, or the host name
  net::steady_timer drain_timer{
      acceptor.get_executor()};  // the drain's clock, on the acceptor's strand
  // Every kTrimPeriod the allocator's free pages go back to the system (process_memory.hpp):
  // resident memory follows what is in use, not the highest it ever was.
  static constexpr std::chrono::seconds kTrimPeriod{10};
  net::steady_timer trim_timer{acceptor.get_executor()};
  std::atomic<std::uint64_t> trims{0}, trim_us{0};
  // Open connections, in all and per client address; a connection holds a ticket (its count) for
  // its lifetime, HTTP and then WebSocket. Shared with the tickets, which may outlive the Impl
  // (handlers the io_context still holds as it is destroyed).
  struct ConnectionCounts {
    std::mutex mutex;
    std::map<std::string, int> per_ip;
    int total = 0;
    int probes = 0;  // admitted over the caps, for a probe's one request
  };
  std::shared_ptr<ConnectionCounts> conns = std::make_shared<ConnectionCounts>();
  // Over the caps, kProbeReserve connections more (in all) may still ask /healthz, /readyz or
  // /metrics, once each with a second to ask: idle connections from one address (or many) can
  // fill the caps, but cannot make a liveness probe fail.
  static constexpr int kProbeReserve = 32;
  std::shared_ptr<void> admit(const std::string& ip, bool* probe_only) {
    std::lock_guard<std::mutex> lock(conns->mutex);
    int& mine = conns->per_ip[ip];
    *probe_only = false;
    if (conns->total >= cfg.max_connections ||
        (cfg.max_connections_per_ip > 0 && mine >= cfg.max_connections_per_ip)) {
      if (conns->probes >= kProbeReserve) {
        if (mine == 0) conns->per_ip.erase(ip);
        ++metrics.connections_refused;
        return nullptr;
      }
      *probe_only = true;
      ++conns->probes;
      ++metrics.connections_refused;
      if (mine == 0) conns->per_ip.erase(ip);
      return std::shared_ptr<void>(conns.get(), [c = conns](void*) {
        std::lock_guard<std::mutex> l(c->mutex);
        --c->probes;
      });
    }
    ++mine;
    ++conns->total;
    return std::shared_ptr<void>(conns.get(),
                                 [c = conns, ip](void*) {  // non-null: a ticket tests true
                                   std::lock_guard<std::mutex> l(c->mutex);
                                   --c->total;
                                   if (--c->per_ip[ip] == 0) c->per_ip.erase(ip);
                                 });
  }
  int connection_count() {
    std::lock_guard<std::mutex> lock(conns->mutex);
    return conns->total;
  }
  // Volume loads and PACS searches in flight (threads of their own); run() waits for them.
  std::mutex loaders_mutex;
  std::condition_variable loaders_cv;
  int loaders = 0;
  // Runs `task` on a thread of its own, counted in `loaders` while it runs. The task must not
  // throw.
  template <class F>
  void spawn(F&& task) {
    {
      std::lock_guard<std::mutex> lock(loaders_mutex);
      ++loaders;
    }
    std::thread([this, task = std::forward<F>(task)]() mutable {
      try {
        task();
      } catch (const std::exception& e) {  // a thread body: it catches
        spdlog::error("a volume load or PACS search thread: {}", e.what());
      } catch (...) {
        spdlog::error("a volume load or PACS search thread: an unknown exception");
      }
      {
        std::lock_guard<std::mutex> lock(loaders_mutex);
        --loaders;
      }
      loaders_cv.notify_all();
    }).detach();
  }
  mutable std::mutex port_mutex;
  mutable std::condition_variable port_cv;
  int bound_port = -1;
  bool loopback = false;  // bound to a loopback address (the Origin check's DNS-rebinding guard)
  std::atomic<std::uint64_t> next_session{0};  // sessions' numbers in the logs

  std::vector<std::thread> io_threads;
  // The render side: sessions, render and JPEG threads, frame delivery (no sockets in it).
  Scheduler scheduler;
  // The start of the last stalled frame /healthz logged: each is logged once, however often the
  // probe asks.
  std::atomic<std::uint64_t> stuck_logged{0};
  // Listings of the data directory, off the network threads (a DICOM folder starts a reader).
  // Started in run(), as every thread of the server: cutaway-server blocks SIGTERM after making
  // the Server and before run(), and a thread started earlier would take the signal and die of it.
  std::unique_ptr<WorkQueue> listers;

  explicit Impl(ServerConfig c)
      : cfg(std::move(c)),
        catalog(std::make_shared<Catalog>(cfg.data_dir, cfg.memory_budget_bytes)),
        scheduler(SchedulerConfig{cfg.backend, cfg.jpeg, cfg.render_threads, cfg.encode_threads,
                                  cfg.max_sessions, cfg.render_timeout_s},
                  metrics) {
    instance = cfg.instance;
    if (instance.empty()) {
      char host[256] = {};
      instance = gethostname(host, sizeof host - 1) == 0 ? host : "cutaway";
    }
    if (!cfg.pacs_url.empty()) {
      pacs::DicomWebConfig p;
      p.url = cfg.pacs_url;
      p.user = cfg.pacs_user;
      p.password = cfg.pacs_password;
      p.token = cfg.pacs_token;
      p.cache_dir = cfg.pacs_cache_dir.empty()
                        ? (std::filesystem::temp_directory_path() / "cutaway-pacs").string()
                        : cfg.pacs_cache_dir;
      p.cache_bytes = cfg.pacs_cache_bytes;
      p.timeout_s = cfg.pacs_timeout_s;
      catalog->set_pacs(pacs::make_dicomweb(p));
      spdlog::info("PACS: DICOMweb at {} (cache {}, {} MiB)", p.url, p.cache_dir,
                   p.cache_bytes >> 20);
    }
  }

  void accept();
  void stop();
  void drain_tick(std::chrono::steady_clock::time_point deadline);
  void trim_tick();
  // Calls f on the connection of every session open now (a snapshot: f runs without the lock).
  template <class F>
  std::size_t for_each_connection(F&& f) {
    const auto open = scheduler.sessions();
    for (const auto& slot : open)
      if (auto c = slot->sink.lock()) f(*c);
    return open.size();
  }
  // The handshake timeout as a duration (HTTP request headers, WebSocket handshakes).
  std::chrono::milliseconds handshake_timeout() const {
    return std::chrono::milliseconds(std::int64_t(cfg.handshake_timeout_s * 1000));
  }
  std::size_t session_count() { return scheduler.count(); }
  std::string metrics_text();
  RouteState route_state() {
    RouteState r{cfg, false, {}, {}, {}, nullptr};
    r.loopback = loopback;
    r.stalled = [this] { return scheduler.stalled(); };
    r.ready = [this] { return !draining && int(session_count()) < cfg.max_sessions; };
    r.metrics = [this] { return metrics_text(); };
    r.stuck_logged = &stuck_logged;
    return r;
  }
};

// A connection's first request (server/http/http_connection.cpp): read, routed, answered, or
// handed to a WebSocket. `probe_only`: admitted from the reserve over the caps.
void start_http(tcp::socket&& socket, Server::Impl& srv, std::shared_ptr<void> ticket,
                std::string peer, bool probe_only);
// A WebSocket session on an accepted upgrade (server/http/ws_connection.cpp).
void start_websocket(tcp::socket&& socket, Server::Impl& srv, std::shared_ptr<void> ticket,
                     std::string peer, http::request<http::string_body>&& upgrade);
// To a session's sink (a WebSocket): the `draining` event, and the close with 1001.
void tell_draining(FrameSink& sink, double seconds);
void close_going_away(FrameSink& sink);

}  // namespace cutaway::server
