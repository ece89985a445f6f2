// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// One HTTP connection: requests read within the handshake timeout, routed by routes.cpp,
// answered; an accepted upgrade becomes a WebSocket session.
#include "server/http/server_impl.hpp"

namespace cutaway::server {

namespace {

class HttpConnection : public std::enable_shared_from_this<HttpConnection> {
 public:
  // `health_only`: admitted over the connection caps, from the reserve kept for probes; it may
  // ask /healthz, /readyz or /metrics once, and gets 503 for anything else.
  HttpConnection(tcp::socket&& s, Server::Impl& srv, std::shared_ptr<void> ticket, std::string peer,
                 bool health_only)
      : stream_(std::move(s)),
        srv_(srv),
        ticket_(std::move(ticket)),
        peer_(std::move(peer)),
        health_only_(health_only) {}
  void start() { read(); }

 private:
  void read() {
    req_ = {};
    // The whole request header must come within the handshake timeout (slow-loris); a probe
    // admitted from the reserve gets a second.
    stream_.expires_after(health_only_ ? std::chrono::milliseconds(1000)
                                       : srv_.handshake_timeout());
    http::async_read(stream_, buffer_, req_,
                     beast::bind_front_handler(&HttpConnection::on_read, shared_from_this()));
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
      start_websocket(stream_.release_socket(), srv_, std::move(ticket_), peer_, std::move(req_));
      return;
    }
    reply(route(req, state));
  }

  void reply(HttpResponse r) {
    auto res =
        std::make_shared<http::response<http::string_body>>(http::status(r.status), req_.version());
    res->set(http::field::server, "cutaway");
    res->set(http::field::content_type, r.type);
    res->keep_alive(req_.keep_alive() && !r.close && !health_only_);
    res->body() = std::move(r.body);
    res->prepare_payload();
    http::async_write(stream_, *res,
                      [self = shared_from_this(), res](beast::error_code ec, std::size_t) {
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

void start_http(tcp::socket&& socket, Server::Impl& srv, std::shared_ptr<void> ticket,
                std::string peer, bool probe_only) {
  std::make_shared<HttpConnection>(std::move(socket), srv, std::move(ticket), std::move(peer),
                                   probe_only)
      ->start();
}

}  // namespace cutaway::server
