// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/http/server.hpp"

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
#include "server/session/session.hpp"

namespace cutaway::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

namespace {

std::uint64_t now_us() {
  return std::uint64_t(
      std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch()).count());
}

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

// A Prometheus histogram of milliseconds with fixed buckets (lock-free).
struct Histogram {
  static constexpr double kBounds[] = {0.25, 0.5, 1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 4096};
  static constexpr std::size_t kN = sizeof(kBounds) / sizeof(kBounds[0]);
  std::atomic<std::uint64_t> buckets[kN + 1] = {};
  std::atomic<std::uint64_t> count{0}, sum_us{0};
  void add(double ms) {
    std::size_t i = 0;
    while (i < kN && ms > kBounds[i]) ++i;
    ++buckets[i];
    ++count;
    sum_us += std::uint64_t(ms * 1000);
  }
  std::string text(const std::string& name, const std::string& help) const {
    std::string m = "# HELP " + name + " " + help + "\n# TYPE " + name + " histogram\n";
    std::uint64_t cum = 0;
    for (std::size_t i = 0; i <= kN; ++i) {
      cum += buckets[i];
      m += name + "_bucket{le=\"" + (i < kN ? std::to_string(kBounds[i] / 1000) : std::string("+Inf")) + "\"} " +
           std::to_string(cum) + "\n";
    }
    m += name + "_sum " + std::to_string(double(sum_us) * 1e-6) + "\n" + name + "_count " + std::to_string(count) + "\n";
    return m;
  }
};

// Counters for /metrics.
struct Metrics {
  Histogram render, encode, latency;  // per frame: render, JPEG, last command's receipt to send
  std::atomic<std::uint64_t> sessions_opened{0}, sessions_refused{0}, frames{0}, requests{0}, request_errors{0};
  // Frames encoded after a newer one of the same session had gone out (never sent: latest wins).
  std::atomic<std::uint64_t> frames_stale{0};
  std::atomic<std::uint64_t> gpu_encodes{0}, cpu_encodes{0};
  std::atomic<std::uint64_t> render_busy_us{0};  // wall time the render threads spent on frames
  std::atomic<std::uint64_t> connections_refused{0};  // over max_connections or the per-address cap
  std::atomic<std::uint64_t> renderers_retired{0};    // closed sessions' renderers, destroyed on a render thread
};

// Renderers of closed sessions, destroyed on a render thread. A CUDA renderer's teardown frees
// device memory, and cudaFree waits for the whole device: on a network thread (where a session's
// last reference often drops) it would hold every connection of that thread for as long as the
// GPU's longest frame runs, and for good behind a frame that never ends. Shared with the slots,
// which can outlive the server's loop: once its render threads have stopped (`closed`), a
// renderer is destroyed where its slot is.
struct RetiredRenderers {
  std::mutex mutex;
  std::vector<std::unique_ptr<Renderer>> renderers;
  bool closed = false;
  // Those waiting, for the caller to destroy outside the lock; `close`: none may wait after.
  std::vector<std::unique_ptr<Renderer>> take(bool close = false) {
    std::lock_guard<std::mutex> lock(mutex);
    closed = closed || close;
    std::vector<std::unique_ptr<Renderer>> out;
    out.swap(renderers);
    return out;
  }
};

// Compares a presented secret with the expected one in time that depends on their lengths only,
// not on where they first differ.
bool same_secret(const std::string& given, const std::string& expected) {
  volatile unsigned char diff = given.size() != expected.size();
  for (std::size_t i = 0; i < given.size(); ++i)
    diff = diff | static_cast<unsigned char>(given[i] ^ (expected.empty() ? 0 : expected[i % expected.size()]));
  return diff == 0;
}

class WsConnection;

// The state one session's connection and the render thread share.
struct SessionSlot {
  std::mutex mutex;  // guards session
  Session session;
  // Made and prepared by the session's volume loads (off the render threads: its JPEG encoder, the
  // volume's device copy) or else by its first frame. renderer_mutex is held by whoever uses it:
  // a render thread for a frame, or a loader preparing it.
  std::mutex renderer_mutex;
  std::unique_ptr<Renderer> renderer;
  std::weak_ptr<WsConnection> connection;
  std::mutex send_mutex;  // orders frames: one finished after a newer one was sent is dropped
  std::uint64_t last_sent_frame = 0;
  bool rendering = false;  // a render thread has it (guarded by Server::Impl::sessions_mutex)
  std::shared_ptr<RetiredRenderers> retired;  // where the renderer goes when the slot dies
  SessionSlot(std::shared_ptr<Catalog> c, SessionLimits l, std::shared_ptr<RetiredRenderers> r)
      : session(std::move(c), l), retired(std::move(r)) {}
  ~SessionSlot() {
    if (!renderer || !retired) return;
    std::lock_guard<std::mutex> lock(retired->mutex);
    if (!retired->closed) retired->renderers.push_back(std::move(renderer));
  }
  SessionSlot(const SessionSlot&) = delete;
  SessionSlot& operator=(const SessionSlot&) = delete;
  // With renderer_mutex held.
  Renderer& renderer_for(const std::string& backend) {
    if (!renderer) renderer = make_renderer(backend);
    return *renderer;
  }
};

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
  };
  std::shared_ptr<ConnectionCounts> conns = std::make_shared<ConnectionCounts>();
  std::shared_ptr<void> admit(const std::string& ip) {
    std::lock_guard<std::mutex> lock(conns->mutex);
    int& mine = conns->per_ip[ip];
    if (conns->total >= cfg.max_connections || (cfg.max_connections_per_ip > 0 && mine >= cfg.max_connections_per_ip)) {
      if (mine == 0) conns->per_ip.erase(ip);
      ++metrics.connections_refused;
      return nullptr;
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
      task();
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

  // Sessions, visited round-robin by the render threads: one heavy session cannot starve others,
  // and a session is rendered by one thread at a time (its frames stay in order).
  std::mutex sessions_mutex;
  std::condition_variable render_cv;
  std::vector<std::shared_ptr<SessionSlot>> sessions;
  std::vector<std::thread> render_threads, io_threads;
  bool render_stop = false;
  std::shared_ptr<RetiredRenderers> retired = std::make_shared<RetiredRenderers>();
  // When each render thread's frame began (steady clock, us), 0 while it has none: /healthz fails
  // once one is older than cfg.render_timeout_s (a GPU frame that never ends).
  std::vector<std::atomic<std::uint64_t>> render_since;  // one per render thread, set before they start
  // The start of the oldest frame rendering now (0: none) and its age in seconds.
  std::pair<std::uint64_t, double> oldest_render() const {
    const std::uint64_t now = now_us();
    std::uint64_t start = 0;
    for (const auto& since : render_since) {
      const std::uint64_t t = since.load();
      if (t && (!start || t < start)) start = t;
    }
    return {start, start && now > start ? double(now - start) * 1e-6 : 0.0};
  }
  double oldest_render_s() const { return oldest_render().second; }
  // The start of the last frame /healthz logged as past the timeout: each such frame is logged
  // once, however often the probe asks.
  std::atomic<std::uint64_t> stuck_logged{0};
  // CPU JPEG encoding, off the render thread: frame N encodes while N+1 renders.
  std::unique_ptr<WorkQueue> encoders;

  explicit Impl(ServerConfig c)
      : cfg(std::move(c)), catalog(std::make_shared<Catalog>(cfg.data_dir, cfg.memory_budget_bytes)) {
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
  void render_loop(int index);
  void render_one(const std::shared_ptr<SessionSlot>& slot, std::uint64_t t);
  void frame_failed(const std::shared_ptr<SessionSlot>& slot, std::uint64_t frame);  // Session::frame_failed, locked
  void deliver(const std::shared_ptr<SessionSlot>& slot, api::FrameHeader h, const std::vector<std::uint8_t>& jpeg);
  void wake() { render_cv.notify_one(); }
  // Calls f on the connection of every session open now (a snapshot: f runs without the lock).
  template <class F>
  std::size_t for_each_connection(F&& f) {
    std::vector<std::shared_ptr<SessionSlot>> open;
    {
      std::lock_guard<std::mutex> lock(sessions_mutex);
      open = sessions;
    }
    for (auto& slot : open)
      if (auto c = slot->connection.lock()) f(*c);
    return open.size();
  }
  // The handshake timeout as a duration (HTTP request headers, WebSocket handshakes).
  std::chrono::milliseconds handshake_timeout() const {
    return std::chrono::milliseconds(std::int64_t(cfg.handshake_timeout_s * 1000));
  }
  std::size_t session_count() {
    std::lock_guard<std::mutex> lock(sessions_mutex);
    return sessions.size();
  }
  std::string metrics_text();
};

namespace {

class WsConnection : public std::enable_shared_from_this<WsConnection> {
 public:
  WsConnection(tcp::socket&& s, Server::Impl& srv, std::shared_ptr<void> ticket)
      : ws_(std::move(s)), srv_(srv), idle_(ws_.get_executor()), ticket_(std::move(ticket)) {}

  // Tells the client this server is draining: it has `seconds` to move the session elsewhere.
  void tell_draining(double seconds) {
    send(std::make_shared<std::string>(api::event("draining", {{"seconds", seconds}, {"instance", srv_.instance}}).dump()),
         false);
  }

  void start(http::request<http::string_body> req) {
    auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::server);
    timeouts.handshake_timeout = srv_.handshake_timeout();
    ws_.set_option(timeouts);
    ws_.read_message_max(api::kMaxMessageBytes);
    ws_.async_accept(req, beast::bind_front_handler(&WsConnection::on_accept, shared_from_this()));
  }

  // Queues a message (text or binary); writes go out one at a time on the connection's strand.
  void send(std::shared_ptr<const std::string> data, bool binary) {
    net::post(ws_.get_executor(), [self = shared_from_this(), data, binary] {
      self->queue_.push_back({data, binary});
      if (self->queue_.size() == 1) self->write_next();
    });
  }

  void close(websocket::close_code code) {
    net::post(ws_.get_executor(), [self = shared_from_this(), code] {
      if (self->closing_) return;
      self->closing_ = true;
      // The session leaves the list here too: after a `close` request no read is pending to fail.
      self->ws_.async_close(code, [self](beast::error_code) { self->finish(); });
    });
  }

 private:
  void on_accept(beast::error_code ec) {
    if (ec) return;
    SessionLimits limits;
    limits.max_in_flight = srv_.cfg.max_in_flight;
    slot_ = std::make_shared<SessionSlot>(srv_.catalog, limits, srv_.retired);
    slot_->connection = shared_from_this();
    {
      std::lock_guard<std::mutex> lock(srv_.sessions_mutex);
      if (int(srv_.sessions.size()) >= srv_.cfg.max_sessions || srv_.draining) {
        ++srv_.metrics.sessions_refused;
        send(std::make_shared<std::string>(
                 api::error_reply(-1, "session", "the server is full (" + std::to_string(srv_.cfg.max_sessions) +
                                                     " sessions) or draining; try again later",
                                  "unavailable")
                     .dump()),
             false);
        close(websocket::close_code::try_again_later);
        return;
      }
      srv_.sessions.push_back(slot_);
    }
    ++srv_.metrics.sessions_opened;
    srv_.wake();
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
    // A session that sends nothing for idle_timeout_s is closed; every request restarts the clock.
    idle_.expires_after(std::chrono::milliseconds(std::int64_t(srv_.cfg.idle_timeout_s * 1000)));
    idle_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (!ec) self->close(websocket::close_code::normal);
    });
    ws_.async_read(buffer_, beast::bind_front_handler(&WsConnection::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    idle_.cancel();
    if (ec) {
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
        {
          std::lock_guard<std::mutex> lock(slot_->mutex);
          reply = slot_->session.handle(r, t);
        }
        // Which server answered: with several behind a gateway, scripts and tests can tell.
        if (std::holds_alternative<api::Hello>(r.body) && reply["type"] == "ack") reply["result"]["instance"] = srv_.instance;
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
    send(std::make_shared<std::string>(api::event("loading", {{"id", r.id}, {"name", names[0]}}).dump()), false);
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
            self->send(std::make_shared<std::string>(api::event("progress", {{"id", r.id}, {"name", n}, {"fraction", f}}).dump()), false);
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
          spdlog::warn("preparing a renderer: {}", e.what());  // the first frame tries again and reports
        }
      net::post(self->ws_.get_executor(), [self, r = std::move(r), loaded = std::move(loaded), failed, t] {
        nlohmann::json reply;
        {
          std::lock_guard<std::mutex> lock(self->slot_->mutex);
          reply = self->slot_->session.handle_loaded(r, t, loaded, failed);
        }
        self->send(std::make_shared<std::string>(api::event("loaded", {{"id", r.id}}).dump()), false);
        self->answer(reply);
      });
    });
  }

  // A PACS search on a thread of its own, outside every lock (the PACS may be slow).
  void search_pacs(api::Request r) {
    srv_.spawn([self = shared_from_this(), r = std::move(r), catalog = srv_.catalog, &srv = srv_] {
      const nlohmann::json reply = answer_pacs_search(*catalog, r);
      if (reply["type"] == "error") ++srv.metrics.request_errors;
      self->send(std::make_shared<std::string>(reply.dump()), false);
    });
  }

  void answer(const nlohmann::json& reply) {
    if (reply["type"] == "error") ++srv_.metrics.request_errors;
    send(std::make_shared<std::string>(reply.dump()), false);
    bool closed;
    {
      std::lock_guard<std::mutex> lock(slot_->mutex);
      closed = slot_->session.closed();
    }
    srv_.wake();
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
    if (ec) {
      queue_.clear();
      return;
    }
    queue_.pop_front();
    if (!queue_.empty()) write_next();
  }

  void finish() {
    std::lock_guard<std::mutex> lock(srv_.sessions_mutex);
    auto& v = srv_.sessions;
    v.erase(std::remove(v.begin(), v.end(), slot_), v.end());
  }

  websocket::stream<beast::tcp_stream> ws_;
  Server::Impl& srv_;
  net::steady_timer idle_;
  beast::flat_buffer buffer_;
  std::shared_ptr<SessionSlot> slot_;
  std::deque<std::pair<std::shared_ptr<const std::string>, bool>> queue_;
  bool closing_ = false;
  double tokens_ = 50;
  std::uint64_t last_us_ = now_us();
  std::shared_ptr<void> ticket_;  // this connection's place in the connection counts
};

std::string mime(const std::string& path) {
  for (const auto& [ext, type] : std::vector<std::pair<std::string, std::string>>{
           {".html", "text/html"}, {".js", "text/javascript"}, {".css", "text/css"}, {".json", "application/json"},
           {".png", "image/png"}, {".svg", "image/svg+xml"}})
    if (path.size() >= ext.size() && path.compare(path.size() - ext.size(), ext.size(), ext) == 0) return type;
  return "application/octet-stream";
}

// A session key (the `session` query parameter a client keeps across reconnects, which a gateway
// hashes on to bring it back to the same server): 1 to 128 of A-Z a-z 0-9 . _ ~ -.
bool valid_session_key(const std::string& k) {
  return !k.empty() && k.size() <= 128 &&
         k.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789._~-") == std::string::npos;
}

// Query parameter `key` of a target; nothing where it is absent.
std::optional<std::string> query(const std::string& target, const std::string& key) {
  const auto q = target.find('?');
  if (q == std::string::npos) return std::nullopt;
  std::string rest = target.substr(q + 1);
  for (std::size_t p = 0; p <= rest.size();) {
    const auto amp = rest.find('&', p);
    const std::string kv = rest.substr(p, amp == std::string::npos ? std::string::npos : amp - p);
    const auto eq = kv.find('=');
    if (eq != std::string::npos && kv.substr(0, eq) == key) return kv.substr(eq + 1);
    if (amp == std::string::npos) break;
    p = amp + 1;
  }
  return std::nullopt;
}

class HttpConnection : public std::enable_shared_from_this<HttpConnection> {
 public:
  HttpConnection(tcp::socket&& s, Server::Impl& srv, std::shared_ptr<void> ticket)
      : stream_(std::move(s)), srv_(srv), ticket_(std::move(ticket)) {}
  void start() { read(); }

 private:
  void read() {
    req_ = {};
    // The whole request header must come within the handshake timeout (slow-loris).
    stream_.expires_after(srv_.handshake_timeout());
    http::async_read(stream_, buffer_, req_, beast::bind_front_handler(&HttpConnection::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec) return;
    const std::string target(req_.target());
    const std::string path = target.substr(0, target.find('?'));
    if (websocket::is_upgrade(req_)) {
      if (path != "/ws") return reply(http::status::not_found, "the API is at /ws\n", "text/plain");
      if (const auto key = query(target, "session"); key && !valid_session_key(*key))
        return reply(http::status::bad_request, "session: 1 to 128 of A-Z a-z 0-9 . _ ~ -\n", "text/plain");
      if (!srv_.cfg.token.empty()) {
        const std::string auth(req_[http::field::authorization]);
        if (!same_secret(query(target, "token").value_or(""), srv_.cfg.token) && !same_secret(auth, "Bearer " + srv_.cfg.token))
          return reply(http::status::unauthorized, "a token is required: /ws?token=... or Authorization: Bearer ...\n",
                       "text/plain");
      }
      if (!srv_.cfg.allowed_origins.empty()) {
        const std::string origin(req_[http::field::origin]);
        if (std::find(srv_.cfg.allowed_origins.begin(), srv_.cfg.allowed_origins.end(), origin) ==
            srv_.cfg.allowed_origins.end())
          return reply(http::status::forbidden, "origin not allowed\n", "text/plain");
      }
      stream_.expires_never();
      std::make_shared<WsConnection>(stream_.release_socket(), srv_, std::move(ticket_))->start(std::move(req_));
      return;
    }
    if (req_.method() != http::verb::get && req_.method() != http::verb::head)
      return reply(http::status::method_not_allowed, "GET only\n", "text/plain");
    if (path == "/healthz") {
      // Failing while a frame has rendered for longer than --render-timeout: a liveness probe
      // then restarts a server whose GPU stopped finishing frames.
      const auto [start, oldest] = srv_.oldest_render();
      if (srv_.cfg.render_timeout_s > 0 && oldest > srv_.cfg.render_timeout_s) {
        char text[128];
        std::snprintf(text, sizeof text, "a frame has been rendering for %.1f s (--render-timeout %g s)", oldest,
                      srv_.cfg.render_timeout_s);
        if (srv_.stuck_logged.exchange(start) != start) spdlog::error("/healthz fails: {}", text);
        return reply(http::status::service_unavailable, std::string(text) + "\n", "text/plain");
      }
      return reply(http::status::ok, "ok\n", "text/plain");
    }
    if (path == "/readyz") {
      const bool ready = !srv_.draining && int(srv_.session_count()) < srv_.cfg.max_sessions;
      return reply(ready ? http::status::ok : http::status::service_unavailable, ready ? "ready\n" : "not ready\n",
                   "text/plain");
    }
    if (path == "/metrics") return reply(http::status::ok, srv_.metrics_text(), "text/plain; version=0.0.4");
    // Static files of the web client, confined to its folder.
    if (!srv_.cfg.web_root.empty()) {
      std::error_code e;
      const auto file = io::path_within(srv_.cfg.web_root, "." + (path == "/" ? std::string("/index.html") : path));
      if (file && std::filesystem::is_regular_file(*file, e)) {
        std::ifstream in(*file, std::ios::binary);
        std::string body((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
        return reply(http::status::ok, std::move(body), mime(*file));
      }
    }
    reply(http::status::not_found, "not found\n", "text/plain");
  }

  void reply(http::status status, std::string body, const std::string& type) {
    auto res = std::make_shared<http::response<http::string_body>>(status, req_.version());
    res->set(http::field::server, "cutaway");
    res->set(http::field::content_type, type);
    res->keep_alive(req_.keep_alive());
    res->body() = std::move(body);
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
      if (auto ticket = admit(nd ? std::string("?") : peer.address().to_string())) {
        std::make_shared<HttpConnection>(std::move(s), *this, std::move(ticket))->start();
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

void Server::Impl::render_loop(int index) {
  std::size_t next = 0;
  std::unique_lock<std::mutex> lock(sessions_mutex);
  while (!render_stop) {
    std::vector<std::unique_ptr<Renderer>> dead = retired->take();
    if (!dead.empty()) {  // destroyed outside every lock
      lock.unlock();
      metrics.renderers_retired += dead.size();
      dead.clear();
      lock.lock();
      continue;
    }
    // Round-robin: the next session with a frame due that no other thread renders.
    std::shared_ptr<SessionSlot> slot;
    const std::uint64_t t = now_us();
    for (std::size_t k = 0; k < sessions.size() && !slot; ++k) {
      auto& s = sessions[(next + k) % sessions.size()];
      if (s->rendering) continue;
      std::lock_guard<std::mutex> sl(s->mutex);
      if (s->session.frame_due(t)) {
        slot = s;
        next = (next + k + 1) % sessions.size();
      }
    }
    if (!slot) {
      // Wake on a request, or soon for idle stills and animations.
      render_cv.wait_for(lock, std::chrono::milliseconds(5));
      continue;
    }
    slot->rendering = true;
    lock.unlock();
    render_since[index] = std::max<std::uint64_t>(t, 1);
    render_one(slot, t);
    render_since[index] = 0;
    const std::uint64_t took = now_us() - t;
    metrics.render_busy_us += took;
    if (const double took_s = double(took) * 1e-6; cfg.render_timeout_s > 0 && took_s > cfg.render_timeout_s)
      spdlog::warn("a frame took {:.1f} s, past --render-timeout {:g} s", took_s, cfg.render_timeout_s);
    lock.lock();
    slot->rendering = false;
  }
}

void Server::Impl::render_one(const std::shared_ptr<SessionSlot>& slot, std::uint64_t t) {
  FrameJob job;
  {
    std::lock_guard<std::mutex> sl(slot->mutex);
    job = slot->session.take_frame(t);
  }
  try {
    std::lock_guard<std::mutex> rl(slot->renderer_mutex);
    Renderer& renderer = slot->renderer_for(cfg.backend);
    job.header.render_start_us = now_us();
    FrameStats st;
    std::vector<std::uint8_t> jpeg;
    if (cfg.jpeg != "cpu" && renderer.render_jpeg(job.scene, job.header.jpeg_quality, &jpeg, &st)) {
      // Rendered and encoded on the device: only the JPEG came back.
      job.header.encode_end_us = now_us();
      job.header.render_end_us =
          std::max(job.header.render_start_us, job.header.encode_end_us - std::uint64_t(st.encode_ms * 1000));
      ++metrics.gpu_encodes;
      deliver(slot, job.header, jpeg);
    } else {
      auto img = std::make_shared<Image>(renderer.render(job.scene, &st));
      job.header.render_end_us = now_us();
      encoders->submit([this, slot, header = job.header, img]() mutable {
        try {
          const std::vector<std::uint8_t> bytes = encode_jpeg(*img, header.jpeg_quality);
          header.encode_end_us = now_us();
          ++metrics.cpu_encodes;
          deliver(slot, header, bytes);
        } catch (const std::exception& e) {
          frame_failed(slot, header.frame);
          if (auto c = slot->connection.lock())
            c->send(std::make_shared<std::string>(api::error_reply(-1, "frame", e.what(), "encode").dump()), false);
        }
      });
    }
  } catch (const std::exception& e) {
    frame_failed(slot, job.header.frame);
    if (auto c = slot->connection.lock())
      c->send(std::make_shared<std::string>(api::error_reply(-1, "frame", e.what(), "render").dump()), false);
  }
}

void Server::Impl::frame_failed(const std::shared_ptr<SessionSlot>& slot, std::uint64_t frame) {
  std::lock_guard<std::mutex> sl(slot->mutex);
  slot->session.frame_failed(frame);
}

// Sends a finished frame unless a newer frame of the session went out first. A dropped frame
// needs no acknowledgement: acknowledgements are cumulative, and the newer frame's covers it.
void Server::Impl::deliver(const std::shared_ptr<SessionSlot>& slot, api::FrameHeader h,
                           const std::vector<std::uint8_t>& jpeg) {
  std::lock_guard<std::mutex> order(slot->send_mutex);
  if (h.frame <= slot->last_sent_frame) {
    ++metrics.frames_stale;
    return;
  }
  slot->last_sent_frame = h.frame;
  h.send_us = now_us();
  const auto head = api::encode(h);
  auto msg = std::make_shared<std::string>(reinterpret_cast<const char*>(head.data()), head.size());
  msg->append(reinterpret_cast<const char*>(jpeg.data()), jpeg.size());
  metrics.render.add(double(h.render_end_us - h.render_start_us) * 1e-3);
  metrics.encode.add(double(h.encode_end_us - h.render_end_us) * 1e-3);
  if (h.received_us) metrics.latency.add(double(h.send_us - h.received_us) * 1e-3);
  ++metrics.frames;
  if (auto c = slot->connection.lock()) c->send(msg, true);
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
  gauge("cutaway_render_oldest_seconds", "how long the longest frame rendering now has run (0: none)", oldest_render_s());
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
  const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
  const unsigned encode_threads = s.cfg.encode_threads > 0 ? unsigned(s.cfg.encode_threads) : std::min(4u, hw);
  s.encoders = std::make_unique<WorkQueue>(encode_threads, "cw-jpeg");
  const int renderers = s.cfg.render_threads > 0 ? s.cfg.render_threads : s.cfg.backend != "cpu" && cuda_available() ? 4 : 1;
  s.render_since = std::vector<std::atomic<std::uint64_t>>(std::size_t(renderers));
  for (int i = 0; i < renderers; ++i)
    s.render_threads.emplace_back([&s, i] {
      set_thread_name("cw-render" + std::to_string(i));
      s.render_loop(i);
    });
  const int io = s.cfg.io_threads > 0 ? s.cfg.io_threads : 2;
  spdlog::info("{} render thread(s), {} network thread(s), {} CPU JPEG thread(s)", renderers, io, encode_threads);
  if (dicom_supported()) {
    const std::string reader = dicom_reader();
    if (reader.empty())
      spdlog::warn("DICOM: GDCM runs in this process (no cutaway-dicom-reader beside the server): a malformed file can stop it");
    else
      spdlog::info("DICOM: GDCM runs in its own process ({})", reader);
  }
  s.accept();
  for (int i = 1; i < io; ++i)
    s.io_threads.emplace_back([&s, i] {
      set_thread_name("cw-io" + std::to_string(i));
      s.ioc.run();
    });
  s.ioc.run();
  for (auto& t : s.io_threads) t.join();
  {
    std::unique_lock<std::mutex> lock(s.loaders_mutex);
    s.loaders_cv.wait(lock, [&s] { return s.loaders == 0; });
  }
  {
    std::lock_guard<std::mutex> lock(s.sessions_mutex);
    s.render_stop = true;
  }
  s.render_cv.notify_all();
  for (auto& t : s.render_threads) t.join();
  s.encoders.reset();  // finishes the frames queued for encoding
  s.metrics.renderers_retired += s.retired->take(true).size();  // what the render threads left: destroyed here
}

void Server::stop() {
  impl_->stop();
}

void Server::Impl::stop() {
  draining = true;
  if (stopping.exchange(true)) return;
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
