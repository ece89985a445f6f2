// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/http/server.hpp"
#include "server/http/routes.hpp"

#include <utility>  // before Asio: Boost 1.74's awaitable.hpp uses std::exchange without it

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
#include <spdlog/spdlog.h>
#include <sstream>
#include <thread>
#include <unistd.h>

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

namespace {

std::uint64_t now_us() { return steady_us(); }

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
    m += "cutaway_thread_cpu_seconds_total{thread=\"" + label + "\"} " + std::to_string(secs) + "\n";
  }
  return m;
}

}  // namespace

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
  net::steady_timer drain_timer{acceptor.get_executor()};  // the drain's clock, on the acceptor's strand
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
    if (conns->total >= cfg.max_connections || (cfg.max_connections_per_ip > 0 && mine >= cfg.max_connections_per_ip)) {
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
    return std::shared_ptr<void>(conns.get(), [c = conns, ip](void*) {  // non-null: a ticket tests true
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
  // Runs `task` on a thread of its own, counted in `loaders` while it runs. The task must not throw.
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
        scheduler(SchedulerConfig{cfg.backend, cfg.jpeg, cfg.render_threads, cfg.encode_threads, cfg.max_sessions,
                                  cfg.render_timeout_s},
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
      p.cache_dir = cfg.pacs_cache_dir.empty() ? (std::filesystem::temp_directory_path() / "cutaway-pacs").string()
                                               : cfg.pacs_cache_dir;
      p.cache_bytes = cfg.pacs_cache_bytes;
      p.timeout_s = cfg.pacs_timeout_s;
      catalog->set_pacs(pacs::make_dicomweb(p));
      spdlog::info("PACS: DICOMweb at {} (cache {}, {} MiB)", p.url, p.cache_dir, p.cache_bytes >> 20);
    }
  }

  void accept();
  void stop();
  void drain_tick(std::chrono::steady_clock::time_point deadline);
  // Calls f on the connection of every session open now (a snapshot: f runs without the lock).
  template <class F>
  std::size_t for_each_connection(F&& f);
  // The handshake timeout as a duration (HTTP request headers, WebSocket handshakes).
  std::chrono::milliseconds handshake_timeout() const {
    return std::chrono::milliseconds(std::int64_t(cfg.handshake_timeout_s * 1000));
  }
  std::size_t session_count() { return scheduler.count(); }
  std::string metrics_text();
  RouteState route_state() {
    RouteState r{cfg};
    r.loopback = loopback;
    r.stalled = [this] { return scheduler.stalled(); };
    r.ready = [this] { return !draining && int(session_count()) < cfg.max_sessions; };
    r.metrics = [this] { return metrics_text(); };
    r.stuck_logged = &stuck_logged;
    return r;
  }
};

namespace {

class WsConnection : public FrameSink, public std::enable_shared_from_this<WsConnection> {
 public:
  WsConnection(tcp::socket&& s, Server::Impl& srv, std::shared_ptr<void> ticket, std::string peer)
      : ws_(std::move(s)), srv_(srv), idle_(ws_.get_executor()), closer_(ws_.get_executor()), ticket_(std::move(ticket)),
        peer_(std::move(peer)) {}

  // Tells the client this server is draining: it has `seconds` to move the session elsewhere.
  void tell_draining(double seconds) {
    send_text(api::event("draining", {{"seconds", seconds}, {"instance", srv_.instance}}));
  }

  void start(http::request<http::string_body> req) {
    auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::server);
    timeouts.handshake_timeout = srv_.handshake_timeout();
    ws_.set_option(timeouts);
    ws_.read_message_max(api::kMaxMessageBytes);
    ws_.async_accept(req, beast::bind_front_handler(&WsConnection::on_accept, shared_from_this()));
  }

  // Queues a message (text or binary); writes go out one at a time on the connection's strand. A
  // client that lets more than max_queued_bytes wait (it does not read) is closed: one session
  // cannot make the server hold its replies without bound.
  void send(std::shared_ptr<const std::string> data, bool binary) override {
    net::post(ws_.get_executor(), [self = shared_from_this(), data, binary] {
      if (self->dead_) return;
      self->queued_bytes_ += data->size();
      self->queue_.push_back({data, binary});
      if (self->queued_bytes_ > self->srv_.cfg.max_queued_bytes && self->queue_.size() > 1) {
        ++self->srv_.metrics.slow_consumers;
        spdlog::warn("session {}: closed, {} bytes of replies waiting (--max-queued-kib {}): the client does not read",
                     self->id_, self->queued_bytes_, self->srv_.cfg.max_queued_bytes >> 10);
        self->abort();
        return;
      }
      if (self->queue_.size() == 1) self->write_next();
    });
  }
  void send_text(const nlohmann::json& j) { send(std::make_shared<std::string>(api::dump(j)), false); }

  void close(websocket::close_code code) {
    net::post(ws_.get_executor(), [self = shared_from_this(), code] {
      if (self->closing_ || self->dead_) return;
      self->closing_ = true;
      // A client that does not answer the close handshake (or does not read) is cut off after
      // the handshake timeout: its slot is freed whatever it does.
      self->closer_.expires_after(self->srv_.handshake_timeout());
      self->closer_.async_wait([self](beast::error_code ec) {
        if (!ec) self->abort();
      });
      // The session leaves the list here too: after a `close` request no read is pending to fail.
      self->ws_.async_close(code, [self](beast::error_code) { self->finish(); });
    });
  }

 private:
  // Drops the connection at once (TCP close, no handshake) and the session with it.
  void abort() {
    if (dead_) return;
    dead_ = true;
    queue_.clear();
    queued_bytes_ = 0;
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().shutdown(tcp::socket::shutdown_both, ec);
    beast::get_lowest_layer(ws_).socket().close(ec);
    idle_.cancel();
    closer_.cancel();
    finish();
  }

  void on_accept(beast::error_code ec) {
    if (ec) return;
    SessionLimits limits;
    limits.max_in_flight = srv_.cfg.max_in_flight;
    limits.max_frame_samples = srv_.cfg.max_frame_samples;
    slot_ = std::make_shared<SessionSlot>(srv_.catalog, limits, srv_.scheduler.retired());
    slot_->sink = std::static_pointer_cast<FrameSink>(shared_from_this());
    id_ = ++srv_.next_session;
    if (!srv_.scheduler.add(slot_, srv_.draining)) {
      ++srv_.metrics.sessions_refused;
      spdlog::info("session {} from {} refused: {} open (--max-sessions {}){}", id_, peer_, srv_.session_count(),
                   srv_.cfg.max_sessions, srv_.draining ? ", draining" : "");
      send_text(api::error_reply(-1, "session",
                                 "the server is full (" + std::to_string(srv_.cfg.max_sessions) +
                                     " sessions) or draining; try again later",
                                 "unavailable"));
      close(websocket::close_code::try_again_later);
      return;
    }
    ++srv_.metrics.sessions_opened;
    spdlog::info("session {} opened from {} ({} open)", id_, peer_, srv_.session_count());
    if (!srv_.cfg.demo_scene.empty()) {
      // The scene every session starts with, applied as its request 0 (the client sees the ack).
      try {
        load_then_apply(api::parse_request(srv_.cfg.demo_scene), now_us());
        return;
      } catch (const api::RequestError& e) {
        spdlog::warn("the start scene is not a valid request: {}", e.what());
      }
    }
    read();
  }

  void read() {
    if (dead_) return;
    // A session that sends nothing for idle_timeout_s is closed; every request restarts the clock.
    idle_.expires_after(std::chrono::milliseconds(std::int64_t(srv_.cfg.idle_timeout_s * 1000)));
    idle_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (!ec) {
        spdlog::info("session {}: closed after {} s without a request", self->id_, self->srv_.cfg.idle_timeout_s);
        self->close(websocket::close_code::normal);
      }
    });
    ws_.async_read(buffer_, beast::bind_front_handler(&WsConnection::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    idle_.cancel();
    if (ec) {
      if (ec != websocket::error::closed && ec != net::error::operation_aborted && ec != net::error::eof &&
          ec != net::error::connection_reset)
        spdlog::info("session {}: connection ended: {}", id_, ec.message());
      finish();
      return;
    }
    const std::uint64_t t = now_us();
    ++srv_.metrics.requests;
    nlohmann::json reply;
    // A token bucket per session: a flood gets errors, not service.
    tokens_ = std::min(double(srv_.cfg.max_requests_per_s), tokens_ + double(t - last_us_) * 1e-6 * srv_.cfg.max_requests_per_s);
    last_us_ = t;
    if (!ws_.got_text()) {
      buffer_.consume(buffer_.size());
      reply = api::error_reply(-1, "message", "binary messages are not requests (send JSON text)");
    } else {
      const std::string text = beast::buffers_to_string(buffer_.data());
      buffer_.consume(buffer_.size());
      const bool limited = tokens_ < 1;
      const auto rate_limited = [&](std::int64_t id) {
        return api::error_reply(id, "message", "too many requests (at most " + std::to_string(srv_.cfg.max_requests_per_s) +
                                                   " per second)", "rate_limited");
      };
      try {
        api::Request r = api::parse_request(text);
        // Frame acknowledgements are flow control, not commands: they cost no token.
        if (!std::holds_alternative<api::FrameAck>(r.body)) {
          if (limited) {
            answer(rate_limited(r.id));
            return;
          }
          tokens_ -= 1;
        }
        if (std::holds_alternative<api::OpenVolume>(r.body) || std::holds_alternative<api::SetScene>(r.body)) {
          load_then_apply(std::move(r), t);  // reads resume when it is applied: order is kept
          return;
        }
        if (std::holds_alternative<api::PacsSearch>(r.body)) {
          search_pacs(std::move(r));  // answered when the PACS has; other requests go on
          read();
          return;
        }
        if (std::holds_alternative<api::ListVolumes>(r.body)) {
          list_volumes(std::move(r), t);  // off this thread; reads resume when it is answered
          return;
        }
        {
          std::lock_guard<std::mutex> lock(slot_->mutex);
          reply = slot_->session.handle(r, t);
        }
        // Which server answered, and the limits a client meets here.
        if (std::holds_alternative<api::Hello>(r.body) && reply["type"] == "ack") {
          reply["result"]["instance"] = srv_.instance;
          auto& l = reply["result"]["limits"];
          l["max_requests_per_s"] = srv_.cfg.max_requests_per_s;
          l["max_queued_bytes"] = srv_.cfg.max_queued_bytes;
          l["idle_timeout_s"] = srv_.cfg.idle_timeout_s;
        }
      } catch (const api::RequestError& e) {
        tokens_ = std::max(0.0, tokens_ - 1);
        reply = limited ? rate_limited(e.id()) : api::error_reply(e.id(), e.field(), e.message());
      }
    }
    answer(reply);
  }

  // Volumes load on a thread of their own, outside the session's lock, so neither this
  // connection's I/O thread nor the render thread (nor any other session) waits for the disk;
  // the request is then applied on the connection's strand, finding the volume in the catalog.
  void load_then_apply(api::Request r, std::uint64_t t) {
    std::vector<std::string> names;
    if (const auto* o = std::get_if<api::OpenVolume>(&r.body)) names = {o->name, o->labels};
    else if (const auto* s = std::get_if<api::SetScene>(&r.body)) names = {s->document.volume, s->document.labels};
    send_text(api::event("loading", {{"id", r.id}, {"name", names[0]}}));
    srv_.spawn([self = shared_from_this(), r = std::move(r), names, t, catalog = srv_.catalog, &srv = srv_]() mutable {
      // Held until applied (the catalog cannot evict them meanwhile) and applied as read: the
      // session takes these, not the catalog's (which may have read them again since).
      std::map<std::string, VolumePtr> loaded;
      std::exception_ptr failed;  // the first read's error: the reply, without a second read
      for (const std::string& n : names) {
        if (n.empty() || failed || loaded.count(n)) continue;
        try {
          double sent = 0;
          loaded[n] = catalog->open(n, [&](double f) {
            // At most one event per 5 % (and the last).
            if (f < sent + 0.05 && f < 1) return;
            sent = f;
            self->send_text(api::event("progress", {{"id", r.id}, {"name", n}, {"fraction", f}}));
          });
        } catch (const std::exception&) {
          failed = std::current_exception();
        }
      }
      // The session's renderer, its JPEG encoder and the volume's device copy are made here, not
      // in a render thread's frame (where the sessions behind it would wait for them).
      if (auto it = loaded.find(names[0]); it != loaded.end() && !failed) try {
          std::lock_guard<std::mutex> rl(self->slot_->renderer_mutex);
          self->slot_->renderer_for(srv.cfg.backend).prepare(it->second.get());
        } catch (const std::exception& e) {
          spdlog::warn("session {}: preparing a renderer: {}", self->id_, e.what());  // the first frame tries again
        }
      net::post(self->ws_.get_executor(), [self, r = std::move(r), loaded = std::move(loaded), failed, t] {
        nlohmann::json reply;
        {
          std::lock_guard<std::mutex> lock(self->slot_->mutex);
          reply = self->slot_->session.handle_loaded(r, t, loaded, failed);
        }
        if (reply["type"] == "error")
          spdlog::info("session {}: {} {} refused: {}", self->id_, r.type, reply["id"].dump(), api::dump(reply["message"]));
        self->send_text(api::event("loaded", {{"id", r.id}}));
        self->answer(reply);
      });
    });
  }

  // A PACS search on a thread of its own, outside every lock (the PACS may be slow).
  void search_pacs(api::Request r) {
    srv_.spawn([self = shared_from_this(), r = std::move(r), catalog = srv_.catalog, &srv = srv_] {
      const nlohmann::json reply = answer_pacs_search(*catalog, r);
      if (reply["type"] == "error") ++srv.metrics.request_errors;
      self->send_text(reply);
    });
  }

  // The data directory's listing on the listing thread (cached there for a moment: a DICOM
  // folder starts a reader process); this connection's reads resume with the answer.
  void list_volumes(api::Request r, std::uint64_t t) {
    srv_.listers->submit([self = shared_from_this(), r = std::move(r), t] {
      nlohmann::json reply;
      {
        std::lock_guard<std::mutex> lock(self->slot_->mutex);
        reply = self->slot_->session.handle(r, t);
      }
      net::post(self->ws_.get_executor(), [self, reply = std::move(reply)] { self->answer(reply); });
    });
  }

  void answer(const nlohmann::json& reply) {
    if (reply["type"] == "error") {
      ++srv_.metrics.request_errors;
      spdlog::debug("session {}: error {} on {}", id_, reply["code"].get<std::string>(), api::dump(reply["field"]));
    }
    send_text(reply);
    bool closed;
    std::uint64_t version;
    {
      std::lock_guard<std::mutex> lock(slot_->mutex);
      closed = slot_->session.closed();
      version = slot_->session.version();
    }
    if (version != version_) srv_.scheduler.changed(slot_);  // a still rendering now is stale
    else srv_.scheduler.wake();
    version_ = version;
    if (closed) {
      close(websocket::close_code::normal);
      return;
    }
    read();
  }

  void write_next() {
    auto& [data, binary] = queue_.front();
    ws_.binary(binary);
    ws_.async_write(net::buffer(*data), beast::bind_front_handler(&WsConnection::on_write, shared_from_this()));
  }

  void on_write(beast::error_code ec, std::size_t) {
    if (ec || dead_) {
      queue_.clear();
      queued_bytes_ = 0;
      return;
    }
    queued_bytes_ -= queue_.front().first->size();
    queue_.pop_front();
    if (!queue_.empty()) write_next();
  }

  void finish() {
    if (finished_ || !slot_) return;
    finished_ = true;
    srv_.scheduler.remove(slot_);
    spdlog::info("session {}: closed ({} frames)", id_, slot_->last_sent_frame);
  }

  websocket::stream<beast::tcp_stream> ws_;
  Server::Impl& srv_;
  net::steady_timer idle_, closer_;
  beast::flat_buffer buffer_;
  std::shared_ptr<SessionSlot> slot_;
  std::deque<std::pair<std::shared_ptr<const std::string>, bool>> queue_;
  std::uint64_t queued_bytes_ = 0;
  bool closing_ = false, dead_ = false, finished_ = false;
  double tokens_ = 50;
  std::uint64_t last_us_ = now_us();
  std::shared_ptr<void> ticket_;  // this connection's place in the connection counts
  std::string peer_;              // the client's address (for logs; never a patient's data)
  std::uint64_t id_ = 0;          // this server's number for the session, in logs
  std::uint64_t version_ = 0;     // the session's version when last answered
};

class HttpConnection : public std::enable_shared_from_this<HttpConnection> {
 public:
  // `health_only`: admitted over the connection caps, from the reserve kept for probes; it may
  // ask /healthz, /readyz or /metrics once, and gets 503 for anything else.
  HttpConnection(tcp::socket&& s, Server::Impl& srv, std::shared_ptr<void> ticket, std::string peer, bool health_only)
      : stream_(std::move(s)), srv_(srv), ticket_(std::move(ticket)), peer_(std::move(peer)), health_only_(health_only) {}
  void start() { read(); }

 private:
  void read() {
    req_ = {};
    // The whole request header must come within the handshake timeout (slow-loris); a probe
    // admitted from the reserve gets a second.
    stream_.expires_after(health_only_ ? std::chrono::milliseconds(1000) : srv_.handshake_timeout());
    http::async_read(stream_, buffer_, req_, beast::bind_front_handler(&HttpConnection::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec) return;
    HttpRequest req;
    req.method = std::string(req_.method_string());
    req.target = std::string(req_.target());
    req.authorization = std::string(req_[http::field::authorization]);
    req.origin = std::string(req_[http::field::origin]);
    req.host = std::string(req_[http::field::host]);
    req.upgrade = websocket::is_upgrade(req_);
    req.probe_only = health_only_;
    req.peer = peer_;
    const RouteState state = srv_.route_state();
    if (req.upgrade) {
      if (auto refused = refuse_upgrade(req, state)) return reply(*refused);
      stream_.expires_never();
      std::make_shared<WsConnection>(stream_.release_socket(), srv_, std::move(ticket_), peer_)->start(std::move(req_));
      return;
    }
    reply(route(req, state));
  }

  void reply(HttpResponse r) {
    auto res = std::make_shared<http::response<http::string_body>>(http::status(r.status), req_.version());
    res->set(http::field::server, "cutaway");
    res->set(http::field::content_type, r.type);
    res->keep_alive(req_.keep_alive() && !r.close && !health_only_);
    res->body() = std::move(r.body);
    res->prepare_payload();
    http::async_write(stream_, *res, [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
      if (!ec && res->keep_alive()) self->read();
    });
  }

  beast::tcp_stream stream_;
  Server::Impl& srv_;
  beast::flat_buffer buffer_;
  http::request<http::string_body> req_;
  std::shared_ptr<void> ticket_;
  std::string peer_;
  bool health_only_ = false;
};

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
        std::make_shared<HttpConnection>(std::move(s), *this, std::move(ticket), ip, probe_only)->start();
      } else {
        // Over the caps: a short answer where the socket takes it at once, then closed.
        static const std::string busy =
            "HTTP/1.1 503 Service Unavailable\r\nContent-Type: text/plain\r\nContent-Length: 21\r\nConnection: close\r\n\r\n"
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
    m += std::string("# HELP ") + name + " " + help + "\n# TYPE " + name + " " + type + "\n" + name + " " + std::to_string(v) + "\n";
  };
  auto line = [&](const char* name, const char* help, double v) { sample("counter", name, help, v); };
  auto gauge = [&](const char* name, const char* help, double v) { sample("gauge", name, help, v); };
  line("cutaway_sessions_opened_total", "WebSocket sessions accepted", double(metrics.sessions_opened));
  line("cutaway_sessions_refused_total", "sessions refused (full or draining)", double(metrics.sessions_refused));
  line("cutaway_frames_total", "frames sent", double(metrics.frames));
  line("cutaway_requests_total", "requests received", double(metrics.requests));
  line("cutaway_request_errors_total", "requests answered with an error", double(metrics.request_errors));
  m += metrics.render.text("cutaway_render_seconds", "time to render a frame");
  m += metrics.encode.text("cutaway_encode_seconds", "time to encode a frame as JPEG");
  m += metrics.latency.text("cutaway_command_to_send_seconds", "from receipt of the last command a frame shows to its send");
  line("cutaway_frames_stale_total", "frames dropped because a newer frame of the session had been sent",
       double(metrics.frames_stale));
  line("cutaway_jpeg_gpu_total", "frames encoded on the GPU (nvJPEG)", double(metrics.gpu_encodes));
  line("cutaway_jpeg_cpu_total", "frames encoded on the CPU (libjpeg-turbo)", double(metrics.cpu_encodes));
  line("cutaway_render_busy_seconds_total",
       "wall time the render threads spent taking, rendering and sending frames (over elapsed time and threads: their load)",
       double(metrics.render_busy_us) * 1e-6);
  gauge("cutaway_sessions", "sessions open now", double(session_count()));
  gauge("cutaway_render_oldest_seconds", "how long the frame longest without progress has gone without (0: none rendering)",
        scheduler.stalled().second);
  line("cutaway_frames_cancelled_total", "frames given up: their session left, new input made a still stale, or the server stopped",
       double(metrics.frames_cancelled));
  line("cutaway_slow_consumers_total", "connections closed because their client let too many replies wait (--max-queued-mib)",
       double(metrics.slow_consumers));
  line("cutaway_renderers_retired_total", "closed sessions' renderers destroyed on a render thread",
       double(metrics.renderers_retired));
  gauge("cutaway_sessions_max", "the session cap (--max-sessions); /readyz is 503 at it", double(cfg.max_sessions));
  gauge("cutaway_draining", "1 while draining (SIGTERM) or stopping", draining ? 1.0 : 0.0);
  gauge("cutaway_connections", "TCP connections open now (HTTP and WebSocket)", double(connection_count()));
  line("cutaway_connections_refused_total", "connections refused: over --max-connections or the per-address cap",
       double(metrics.connections_refused));
  gauge("cutaway_volume_bytes", "bytes of the volumes loaded now (each has one GPU copy of this size)",
        double(catalog->resident_bytes()));
  gauge("cutaway_volume_budget_bytes", "the volume memory budget", double(cfg.memory_budget_bytes));
  m += thread_cpu_text();
  std::uint64_t used = 0, total = 0;
  if (gpu_memory(&used, &total)) {
    gauge("cutaway_gpu_memory_used_bytes", "device memory in use on GPU 0 (all processes)", double(used));
    gauge("cutaway_gpu_memory_total_bytes", "device memory of GPU 0", double(total));
  }
  return m;
}

Server::Server(ServerConfig cfg) : impl_(std::make_unique<Impl>(std::move(cfg))) {}

Server::~Server() {
  stop();
}

void Server::run() {
  Impl& s = *impl_;
  const tcp::endpoint ep(net::ip::make_address(s.cfg.bind), static_cast<unsigned short>(s.cfg.port));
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
  spdlog::info("{} render thread(s), {} network thread(s), {} CPU JPEG thread(s)", s.scheduler.render_threads(), io,
               s.scheduler.encode_threads());
  if (dicom_supported()) {
    const std::string reader = dicom_reader();
    if (reader.empty())
      spdlog::warn("DICOM: GDCM runs in this process (no cutaway-dicom-reader beside the server): a malformed file can stop it");
    else
      spdlog::info("DICOM: GDCM runs in its own process ({})", reader);
  }
  s.accept();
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

void Server::stop() {
  impl_->stop();
}

template <class F>
std::size_t Server::Impl::for_each_connection(F&& f) {
  const auto open = scheduler.sessions();
  for (const auto& slot : open)
    if (auto c = slot->sink.lock()) f(static_cast<WsConnection&>(*c));
  return open.size();
}

void Server::Impl::stop() {
  draining = true;
  if (stopping.exchange(true)) return;
  spdlog::info("stopping: {} session(s) open", session_count());
  net::post(acceptor.get_executor(), [this] {
    beast::error_code ec;
    acceptor.close(ec);
    drain_timer.cancel();
    for_each_connection([](WsConnection& c) { c.close(websocket::close_code::going_away); });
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
    const std::size_t told = s.for_each_connection([&s](WsConnection& c) { c.tell_draining(s.cfg.drain_s); });
    spdlog::info("draining: {} session(s) told to move within {} s", told, s.cfg.drain_s);
    s.drain_tick(std::chrono::steady_clock::now() + std::chrono::microseconds(std::int64_t(s.cfg.drain_s * 1e6)));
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

int Server::port() const {
  std::unique_lock<std::mutex> lock(impl_->port_mutex);
  impl_->port_cv.wait(lock, [&] { return impl_->bound_port >= 0; });
  return impl_->bound_port;
}

}  // namespace cutaway::server
