// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The client's one translation unit with Beast (client.hpp says why).

#include <utility>  // before Asio (Boost 1.74)

#include "protocol/client/client.hpp"

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <algorithm>
#include <exception>
#include <mutex>
#include <thread>
#include <vector>

#include "kernels/core/error.hpp"

namespace cutaway::client {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

Endpoint parse_endpoint(const std::string& url) {
  const std::string accepted = "the server is HOST:PORT or ws://HOST:PORT[/ws]";
  std::string rest = url;
  if (rest.rfind("wss://", 0) == 0)
    throw InvalidArgument("--url " + url + ": wss:// is not spoken by this tool (plain WebSocket; put it beside the server or behind a TLS tunnel); " + accepted);
  if (rest.rfind("ws://", 0) == 0) rest = rest.substr(5);
  else if (rest.find("://") != std::string::npos) throw InvalidArgument("--url " + url + ": " + accepted);
  if (const auto slash = rest.find('/'); slash != std::string::npos) {
    const std::string path = rest.substr(slash);
    if (path != "/" && path != "/ws" && path != "/ws/") throw InvalidArgument("--url " + url + ": the path is /ws; " + accepted);
    rest = rest.substr(0, slash);
  }
  Endpoint e;
  std::size_t colon;
  if (!rest.empty() && rest[0] == '[') {
    const auto close = rest.find(']');
    if (close == std::string::npos || close + 1 >= rest.size() || rest[close + 1] != ':')
      throw InvalidArgument("--url " + url + ": " + accepted);
    e.host = rest.substr(1, close - 1);
    colon = close + 1;
  } else {
    colon = rest.rfind(':');
    if (colon == std::string::npos || rest.find(':') != colon) throw InvalidArgument("--url " + url + ": " + accepted);
    e.host = rest.substr(0, colon);
  }
  e.port = rest.substr(colon + 1);
  const bool digits = !e.port.empty() && e.port.size() <= 5 &&
                      std::all_of(e.port.begin(), e.port.end(), [](char c) { return c >= '0' && c <= '9'; });
  if (e.host.empty() || !digits || std::stoi(e.port) < 1 || std::stoi(e.port) > 65535)
    throw InvalidArgument("--url " + url + ": " + accepted + " (a port in [1, 65535])");
  return e;
}

std::string ws_target(const std::string& token) { return token.empty() ? "/ws" : "/ws?token=" + token; }

nlohmann::json Message::json() const { return nlohmann::json::parse(data); }

std::string Message::type() const {
  if (binary) return "";
  const nlohmann::json j = nlohmann::json::parse(data, nullptr, false);
  if (!j.is_object()) return "";
  const auto it = j.find("type");
  return it != j.end() && it->is_string() ? it->get<std::string>() : "";
}

api::FrameHeader Message::header() const {
  return api::decode_frame_header(reinterpret_cast<const std::uint8_t*>(data.data()), data.size());
}

std::string_view Message::payload() const {
  return data.size() > api::FrameHeader::kBytes ? std::string_view(data).substr(api::FrameHeader::kBytes) : std::string_view();
}

namespace {

std::string request_text(const api::Request& r) { return api::dump(api::to_json(r)); }

template <class Stream>
Ended ended_by(const beast::error_code& ec, const Stream& ws) {
  Ended e;
  if (ec == websocket::error::closed) {
    e.closed = true;
    e.close_code = ws.reason().code;
  } else {
    e.error = ec.message();
  }
  return e;
}

// One HTTP request on a connection of its own (10 s to answer), and the server's response.
http::response<http::string_body> fetch(const Endpoint& server, http::request<http::empty_body> req) {
  net::io_context ioc;
  beast::tcp_stream s(ioc);
  tcp::resolver r(ioc);
  s.connect(r.resolve(server.host, server.port));
  s.expires_after(std::chrono::seconds(10));
  req.set(http::field::host, server.host);
  http::write(s, req);
  beast::flat_buffer b;
  http::response<http::string_body> res;
  http::read(s, b, res);
  return res;
}

// The status with which the server declined the upgrade at `target`: the handshake's response
// where Beast filled it in, else (Boost 1.74 leaves it empty) the same upgrade request asked once
// more on a connection of its own; 0 when neither answers.
int declined_status(const Endpoint& server, const std::string& target, const websocket::response_type& res) {
  if (res.begin() != res.end()) return int(res.result_int());
  try {
    http::request<http::empty_body> req{http::verb::get, target, 11};
    req.set(http::field::upgrade, "websocket");
    req.set(http::field::connection, "Upgrade");
    req.set(http::field::sec_websocket_key, "dGhlIHNhbXBsZSBub25jZQ==");
    req.set(http::field::sec_websocket_version, "13");
    return int(fetch(server, std::move(req)).result_int());
  } catch (const std::exception&) {
    return 0;
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Connection

struct Connection::Impl {
  net::io_context ioc;
  websocket::stream<tcp::socket> ws{ioc};
  std::optional<Ended> ended;

  void end(const beast::error_code& ec) {
    if (!ended) ended = ended_by(ec, ws);
  }
  void end(const std::string& error) {
    if (!ended) ended = Ended{false, 0, error};
  }
  bool write(std::string_view bytes, bool text) {
    if (ended) return false;
    beast::error_code ec;
    ws.text(text);
    ws.write(net::buffer(bytes.data(), bytes.size()), ec);
    if (ec) end(ec);
    return !ec;
  }
};

Connection::Connection(const Endpoint& server, const std::string& target) : impl_(std::make_unique<Impl>()) {
  beast::error_code ec;
  tcp::resolver r(impl_->ioc);
  const auto found = r.resolve(server.host, server.port, ec);
  if (!ec) net::connect(impl_->ws.next_layer(), found, ec);
  if (ec) throw ConnectError("connect to " + server.host + ":" + server.port + ": " + ec.message(), 0);
  impl_->ws.next_layer().set_option(tcp::no_delay(true));
  websocket::response_type res;
  impl_->ws.handshake(res, server.host, target, ec);
  if (ec) {
    const int status = ec == websocket::error::upgrade_declined ? declined_status(server, target, res) : 0;
    throw ConnectError("WebSocket upgrade at " + target + " refused" + (status ? ": HTTP " + std::to_string(status) : "") + " (" +
                           ec.message() + ")",
                       status);
  }
}

Connection::~Connection() = default;

void Connection::send(const api::Request& r) { impl_->write(request_text(r), true); }
bool Connection::send_text(std::string_view text) { return impl_->write(text, true); }
bool Connection::send_binary(std::string_view bytes) { return impl_->write(bytes, false); }

Message Connection::read() {
  if (impl_->ended) throw ConnectionEnded(*impl_->ended);
  beast::flat_buffer b;
  beast::error_code ec;
  impl_->ws.read(b, ec);
  if (ec) {
    impl_->end(ec);
    throw ConnectionEnded(*impl_->ended);
  }
  return Message{impl_->ws.got_binary(), beast::buffers_to_string(b.data())};
}

std::optional<Message> Connection::read_within(double seconds) {
  if (impl_->ended) return std::nullopt;
  beast::flat_buffer b;
  beast::error_code ec;
  bool done = false;
  impl_->ws.async_read(b, [&](beast::error_code e, std::size_t) { ec = e, done = true; });
  impl_->ioc.restart();
  impl_->ioc.run_for(std::chrono::microseconds(std::int64_t(seconds * 1e6)));
  if (!done) {  // cancel the read and let it finish: the stream cannot be read again after that
    impl_->ws.next_layer().cancel();
    impl_->ioc.restart();
    impl_->ioc.run();
    impl_->end("no message within " + std::to_string(seconds) + " s");
    return std::nullopt;
  }
  if (ec) {
    impl_->end(ec);
    return std::nullopt;
  }
  return Message{impl_->ws.got_binary(), beast::buffers_to_string(b.data())};
}

nlohmann::json Connection::reply(std::int64_t id) {
  for (;;) {
    Message m = read();
    if (m.binary) {
      frames.push_back(std::move(m));
      continue;
    }
    nlohmann::json j = m.json();
    if (j.value("type", "") == "event") continue;
    const auto it = j.find("id");
    if (it == j.end()) continue;
    if ((id >= 0 && it->is_number_integer() && it->get<std::int64_t>() == id) || (id < 0 && it->is_null())) return j;
  }
}

Message Connection::frame() {
  if (!frames.empty()) {
    Message m = std::move(frames.front());
    frames.pop_front();
    return m;
  }
  for (;;)
    if (Message m = read(); m.binary) return m;
}

std::optional<Message> Connection::frame_within(double seconds) {
  if (!frames.empty()) return frame();
  for (;;) {
    std::optional<Message> m = read_within(seconds);
    if (!m || m->binary) return m;
  }
}

void Connection::close(int code) {
  if (impl_->ended) return;
  beast::error_code ec;
  impl_->ws.close(websocket::close_reason(websocket::close_code(code)), ec);
  if (ec) impl_->end(ec);
  else impl_->ended = Ended{true, int(impl_->ws.reason().code), ""};
}

Ended Connection::wait_end() {
  try {
    for (;;) (void)read();
  } catch (const ConnectionEnded& e) {
    return e.ended;
  }
}

int Connection::native_handle() { return impl_->ws.next_layer().native_handle(); }

// ---------------------------------------------------------------------------------------------
// Loop

struct Loop::Impl {
  net::io_context ioc;
  std::mutex mutex;
  std::exception_ptr failure;  // the first exception a handler let out
};

Loop::Loop() : impl_(std::make_unique<Impl>()) {}
Loop::~Loop() = default;

void Loop::run(unsigned threads) {
  // A handler that throws stops the loop; run() rethrows it on the caller's thread (a thread of
  // the pool must not end the process).
  auto body = [this] {
    try {
      impl_->ioc.run();
    } catch (...) {
      std::lock_guard<std::mutex> lock(impl_->mutex);
      if (!impl_->failure) impl_->failure = std::current_exception();
      impl_->ioc.stop();
    }
  };
  std::vector<std::thread> pool;
  for (unsigned i = 1; i < threads; ++i) pool.emplace_back(body);
  body();
  for (auto& t : pool) t.join();
  if (impl_->failure) std::rethrow_exception(impl_->failure);
}

void Loop::stop() { impl_->ioc.stop(); }

void Loop::after(std::chrono::steady_clock::duration delay, std::function<void()> fn) {
  auto t = std::make_shared<net::steady_timer>(impl_->ioc, delay);
  t->async_wait([t, fn = std::move(fn)](beast::error_code ec) {
    if (!ec) fn();
  });
}

// ---------------------------------------------------------------------------------------------
// AsyncConnection

struct AsyncConnection::Impl {
  Impl(Loop& loop, Endpoint s, std::string t, Handlers h)
      : ws(net::make_strand(loop.impl_->ioc)), server(std::move(s)), target(std::move(t)), handlers(std::move(h)) {}

  websocket::stream<beast::tcp_stream> ws;
  Endpoint server;
  std::string target;
  Handlers handlers;
  beast::flat_buffer buffer;
  std::deque<std::string> queue;  // the front is being written
  bool open = false, ended = false;

  // Every member below runs on the strand; `self` keeps the connection alive meanwhile.
  void end(const std::string& what) {
    if (ended) return;
    ended = true;
    queue.clear();
    if (handlers.ended) handlers.ended(what);
  }
  void start(std::shared_ptr<AsyncConnection> self) {
    auto r = std::make_shared<tcp::resolver>(ws.get_executor());
    r->async_resolve(server.host, server.port, [this, self, r](beast::error_code ec, tcp::resolver::results_type res) {
      if (ec) return end("resolve: " + ec.message());
      beast::get_lowest_layer(ws).async_connect(res, [this, self](beast::error_code ec, const tcp::endpoint&) {
        if (ec) return end("connect: " + ec.message());
        beast::get_lowest_layer(ws).socket().set_option(tcp::no_delay(true));
        ws.async_handshake(server.host, target, [this, self](beast::error_code ec) {
          if (ec) return end("handshake: " + ec.message());
          open = true;
          if (handlers.opened) handlers.opened();
          if (!queue.empty()) write_next(self);
          read(self);
        });
      });
    });
  }
  void enqueue(std::shared_ptr<AsyncConnection> self, std::string text) {
    if (ended) return;
    queue.push_back(std::move(text));
    if (open && queue.size() == 1) write_next(std::move(self));
  }
  void write_next(std::shared_ptr<AsyncConnection> self) {
    ws.text(true);
    ws.async_write(net::buffer(queue.front()), [this, self](beast::error_code ec, std::size_t) {
      if (ec) return end("write: " + ec.message());
      queue.pop_front();
      if (!queue.empty()) write_next(self);
    });
  }
  void read(std::shared_ptr<AsyncConnection> self) {
    ws.async_read(buffer, [this, self](beast::error_code ec, std::size_t) {
      if (ec) return end("read: " + ec.message());
      Message m{ws.got_binary(), beast::buffers_to_string(buffer.data())};
      buffer.consume(buffer.size());
      if (handlers.message) handlers.message(std::move(m));
      read(self);  // until the connection ends
    });
  }
};

std::shared_ptr<AsyncConnection> AsyncConnection::create(Loop& loop, Endpoint server, std::string target, Handlers handlers) {
  return std::shared_ptr<AsyncConnection>(
      new AsyncConnection(std::make_unique<Impl>(loop, std::move(server), std::move(target), std::move(handlers))));
}

AsyncConnection::AsyncConnection(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
AsyncConnection::~AsyncConnection() = default;

void AsyncConnection::start() {
  net::dispatch(impl_->ws.get_executor(), [self = shared_from_this()] { self->impl_->start(self); });
}

void AsyncConnection::send(const api::Request& r) { send_text(request_text(r)); }

void AsyncConnection::send_text(std::string text) {
  net::dispatch(impl_->ws.get_executor(),
                [self = shared_from_this(), text = std::move(text)]() mutable { self->impl_->enqueue(self, std::move(text)); });
}

void AsyncConnection::at(std::chrono::steady_clock::time_point t, std::function<void()> fn) {
  auto timer = std::make_shared<net::steady_timer>(impl_->ws.get_executor(), t);
  timer->async_wait([self = shared_from_this(), timer, fn = std::move(fn)](beast::error_code ec) {
    if (!ec) fn();
  });
}

// ---------------------------------------------------------------------------------------------

HttpResponse http_get(const Endpoint& server, const std::string& target) {
  http::response<http::string_body> res = fetch(server, http::request<http::empty_body>{http::verb::get, target, 11});
  return HttpResponse{int(res.result_int()), std::move(res.body())};
}

}  // namespace cutaway::client
