// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// One WebSocket session: reads requests, applies them to its Session, queues replies and frames
// (bounded), loads volumes and lists the data directory off the network threads.
#include "server/http/server_impl.hpp"

namespace cutaway::server {

namespace {

std::uint64_t now_us() { return steady_us(); }

class WsConnection : public FrameSink, public std::enable_shared_from_this<WsConnection> {
 public:
  WsConnection(tcp::socket&& s, Server::Impl& srv, std::shared_ptr<void> ticket, std::string peer)
      : ws_(std::move(s)),
        srv_(srv),
        idle_(ws_.get_executor()),
        closer_(ws_.get_executor()),
        ticket_(std::move(ticket)),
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
        spdlog::warn(
            "session {}: closed, {} bytes of replies waiting (--max-queued-mib {}): the client "
            "does not read",
            self->id_, self->queued_bytes_, self->srv_.cfg.max_queued_bytes >> 20);
        self->abort();
        return;
      }
      if (self->queue_.size() == 1) self->write_next();
    });
  }
  void send_text(const nlohmann::json& j) {
    send(std::make_shared<std::string>(api::dump(j)), false);
  }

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
    // The message being written stays until its write completes (its buffer is in use).
    if (queue_.size() > 1) queue_.erase(queue_.begin() + 1, queue_.end());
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
    limits.max_export_pixels = double(srv_.cfg.max_queued_bytes) / 4;
    slot_ = std::make_shared<SessionSlot>(srv_.catalog, limits, srv_.scheduler.retired());
    slot_->sink = std::static_pointer_cast<FrameSink>(shared_from_this());
    id_ = ++srv_.next_session;
    if (!srv_.scheduler.add(slot_, srv_.draining)) {
      ++srv_.metrics.sessions_refused;
      spdlog::info("session {} from {} refused: {} open (--max-sessions {}){}", id_, peer_,
                   srv_.session_count(), srv_.cfg.max_sessions, srv_.draining ? ", draining" : "");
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
        spdlog::info("session {}: closed after {} s without a request", self->id_,
                     self->srv_.cfg.idle_timeout_s);
        self->close(websocket::close_code::normal);
      }
    });
    ws_.async_read(buffer_, beast::bind_front_handler(&WsConnection::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    idle_.cancel();
    if (ec) {
      if (ec != websocket::error::closed && ec != net::error::operation_aborted &&
          ec != net::error::eof && ec != net::error::connection_reset)
        spdlog::info("session {}: connection ended: {}", id_, ec.message());
      finish();
      return;
    }
    const std::uint64_t t = now_us();
    ++srv_.metrics.requests;
    nlohmann::json reply;
    // A token bucket per session: a flood gets errors, not service. It holds one second's
    // requests, starts full and refills at the rate, so a flood's first refusal comes after the
    // same count however long the session was quiet (it started at 50 and grew to the rate:
    // the first refusal came anywhere from request 134 to 856). A second's room, not less,
    // because the server reads a client's messages in bursts when it is busy (PROTOCOL.md, Limits).
    const double rate = double(srv_.cfg.max_requests_per_s);
    tokens_ = tokens_ < 0 ? rate : std::min(rate, tokens_ + double(t - last_us_) * 1e-6 * rate);
    last_us_ = t;
    if (!ws_.got_text()) {
      buffer_.consume(buffer_.size());
      reply = api::error_reply(-1, "message", "binary messages are not requests (send JSON text)");
    } else {
      const std::string text = beast::buffers_to_string(buffer_.data());
      buffer_.consume(buffer_.size());
      const bool limited = tokens_ < 1;
      const auto rate_limited = [&](std::int64_t id) {
        return api::error_reply(id, "message",
                                "too many requests (at most " +
                                    std::to_string(srv_.cfg.max_requests_per_s) + " per second)",
                                "rate_limited");
      };
      try {
        api::Request r = api::parse_request(text);
        // Frame acknowledgements are flow control, not commands: they cost no token.
        if (!std::holds_alternative<api::AckFrame>(r.body)) {
          if (limited) {
            answer(rate_limited(r.id));
            return;
          }
          tokens_ -= 1;
        }
        if (std::holds_alternative<api::OpenVolume>(r.body) ||
            std::holds_alternative<api::SetScene>(r.body)) {
          load_then_apply(std::move(r), t);  // reads resume when it is applied: order is kept
          return;
        }
        if (std::holds_alternative<api::SearchPacs>(r.body)) {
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
        reply = limited ? rate_limited(e.id()) : api::error_reply(e);
      }
    }
    answer(reply);
  }

  // Volumes load on a thread of their own, outside the session's lock, so neither this
  // connection's I/O thread nor the render thread (nor any other session) waits for the disk;
  // the request is then applied on the connection's strand, finding the volume in the catalog.
  void load_then_apply(api::Request r, std::uint64_t t) {
    std::vector<std::string> names;
    if (const auto* o = std::get_if<api::OpenVolume>(&r.body))
      names = {o->name, o->labels};
    else if (const auto* s = std::get_if<api::SetScene>(&r.body))
      names = {s->document.volume, s->document.labels};
    send_text(api::event("loading", {{"id", r.id}, {"name", names[0]}}));
    srv_.spawn([self = shared_from_this(), r = std::move(r), names, t, catalog = srv_.catalog,
                &srv = srv_]() mutable {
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
          spdlog::warn("session {}: preparing a renderer: {}", self->id_,
                       e.what());  // the first frame tries again
        }
      net::post(self->ws_.get_executor(),
                [self, r = std::move(r), loaded = std::move(loaded), failed, t] {
                  nlohmann::json reply;
                  {
                    std::lock_guard<std::mutex> lock(self->slot_->mutex);
                    reply = self->slot_->session.handle_loaded(r, t, loaded, failed);
                  }
                  // `loaded` only for a volume the session now shows; a failed open ends
                  // with its error alone (PROTOCOL.md, Events).
                  if (reply["type"] == "error")
                    spdlog::info("session {}: {} {} refused: {}", self->id_, r.type,
                                 reply["id"].dump(), api::dump(reply["message"]));
                  else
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
      net::post(self->ws_.get_executor(),
                [self, reply = std::move(reply)] { self->answer(reply); });
    });
  }

  void answer(const nlohmann::json& reply) {
    if (reply["type"] == "error") {
      ++srv_.metrics.request_errors;
      spdlog::debug("session {}: error {} on {}", id_, reply["code"].get<std::string>(),
                    api::dump(reply["field"]));
    }
    send_text(reply);
    bool closed;
    std::uint64_t version;
    std::optional<nlohmann::json> scene;  // the scene event the change calls for, after its ack
    {
      std::lock_guard<std::mutex> lock(slot_->mutex);
      closed = slot_->session.closed();
      version = slot_->session.version();
      scene = slot_->session.scene_event(now_us(), false);
    }
    if (scene) send_text(*scene);
    if (version != version_)
      srv_.scheduler.changed(slot_);  // a still rendering now is stale
    else
      srv_.scheduler.wake();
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
    ws_.async_write(net::buffer(*data),
                    beast::bind_front_handler(&WsConnection::on_write, shared_from_this()));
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
    idle_.cancel();
    closer_.cancel();
    srv_.scheduler.remove(slot_);
    std::uint64_t frames;
    {
      std::lock_guard<std::mutex> lock(slot_->send_mutex);  // deliver() writes it on other threads
      frames = slot_->last_sent_frame;
    }
    spdlog::info("session {}: closed ({} frames)", id_, frames);
  }

  websocket::stream<beast::tcp_stream> ws_;
  Server::Impl& srv_;
  net::steady_timer idle_, closer_;
  beast::flat_buffer buffer_;
  std::shared_ptr<SessionSlot> slot_;
  std::deque<std::pair<std::shared_ptr<const std::string>, bool>> queue_;
  std::uint64_t queued_bytes_ = 0;
  bool closing_ = false, dead_ = false, finished_ = false;
  double tokens_ = -1;  // the rate bucket; -1 until the first request fills it
  std::uint64_t last_us_ = now_us();
  std::shared_ptr<void> ticket_;  // this connection's place in the connection counts
  std::string peer_;              // the client's address (for logs; never a patient's data)
  std::uint64_t id_ = 0;          // this server's number for the session, in logs
  std::uint64_t version_ = 0;     // the session's version when last answered
};

}  // namespace

void start_websocket(tcp::socket&& socket, Server::Impl& srv, std::shared_ptr<void> ticket,
                     std::string peer, http::request<http::string_body>&& upgrade) {
  std::make_shared<WsConnection>(std::move(socket), srv, std::move(ticket), std::move(peer))
      ->start(std::move(upgrade));
}

void tell_draining(FrameSink& sink, double seconds) {
  static_cast<WsConnection&>(sink).tell_draining(seconds);
}

void close_going_away(FrameSink& sink) {
  static_cast<WsConnection&>(sink).close(websocket::close_code::going_away);
}

}  // namespace cutaway::server
