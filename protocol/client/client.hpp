// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The C++ client of cutaway-server's WebSocket API: what cutaway-load, cutaway-latency and the
// server's socket tests speak through. Requests go out typed (api::Request, serialised by
// api::to_json, the parser's own counterpart), replies and frames come back as Messages.
//
// Two shapes: Connection, blocking, for one thread (a test, a latency probe), and
// AsyncConnection on a Loop, for many sessions on a few threads (the load generator). Neither
// header includes Boost: Beast stays in client.cpp, one translation unit (Beast's headers cost
// about 15 s per unit on the 2-core machine).

#pragma once

#include <chrono>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "protocol/messages.hpp"

namespace cutaway::client {

// A server address: HOST:PORT, or ws://HOST:PORT with an optional path of / or /ws (the Python
// client's and the browser's form); [IPv6]:PORT. wss:// and other paths are refused with a
// message saying what is accepted (InvalidArgument).
struct Endpoint {
  std::string host, port;
};
Endpoint parse_endpoint(const std::string& url);

// The WebSocket request target: /ws, with ?token=T when a token is given (the server compares it
// as it stands: no percent-decoding).
std::string ws_target(const std::string& token = "");

// A request of `id` with `body` (an api:: request type: Hello, SetSize, Orbit, ...).
template <class Body>
api::Request request(std::int64_t id, Body body) {
  api::Request r;
  r.id = id;
  r.body = std::move(body);
  return r;
}

// One message from the server: a text reply or event, or a binary frame.
struct Message {
  bool binary = false;
  std::string data;  // as received
  // A text message parsed (throws nlohmann::json::parse_error for text that is not JSON).
  nlohmann::json json() const;
  // A text message's "type" ("ack", "error", "event"), "" for a frame or text without one.
  std::string type() const;
  // A frame's header (throws ProtocolError for a short or foreign one) and its payload (the
  // JPEG or PNG after the header).
  api::FrameHeader header() const;
  std::string_view payload() const;
};

// The connection could not be made: no TCP connection (http_status 0), or the server refused the
// upgrade (http_status: its status, 401 for a wrong token, 400 for a bad session key, 503 over a
// cap; 0 where it could not be learnt).
class ConnectError : public std::runtime_error {
 public:
  ConnectError(const std::string& what, int http_status) : std::runtime_error(what), http_status_(http_status) {}
  int http_status() const { return http_status_; }

 private:
  int http_status_;
};

// How a connection ended.
struct Ended {
  bool closed = false;  // by a close handshake (either side's); false: the connection broke
  int close_code = 0;   // the server's close code (1000 normal, 1001 going away, 1009 too big), 0 if none
  std::string error;    // what ended it otherwise ("" after a close)
};

// The connection ended while a blocking read waited (Connection::read and what uses it).
class ConnectionEnded : public std::runtime_error {
 public:
  explicit ConnectionEnded(Ended e)
      : std::runtime_error(e.closed ? "the server closed the connection (code " + std::to_string(e.close_code) + ")"
                                    : "the connection broke: " + e.error),
        ended(std::move(e)) {}
  Ended ended;
};

// A blocking connection, for one thread at a time. Throws ConnectError from the constructor;
// after the connection ends, reads throw ConnectionEnded and writes are ignored.
class Connection {
 public:
  explicit Connection(const Endpoint& server, const std::string& target = "/ws");
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  void send(const api::Request& r);
  template <class Body>
  void send(std::int64_t id, Body body) {
    send(request(id, std::move(body)));
  }
  // Any text or bytes, as they are (what a test of bad input sends). False when the write
  // failed (the connection then ends).
  bool send_text(std::string_view text);
  bool send_binary(std::string_view bytes);

  // The next message.
  Message read();
  // The next message within `seconds`, or nothing: none came in time (the connection is then
  // done with) or the connection ended.
  std::optional<Message> read_within(double seconds);
  // Reads until the reply (ack or error) to request `id` (id < 0: a reply without an id, as
  // the refusal of a session), skipping events and keeping frames in `frames`.
  nlohmann::json reply(std::int64_t id);
  // The next frame: the first kept one, else the next read (text met on the way is dropped).
  Message frame();
  std::optional<Message> frame_within(double seconds);
  std::deque<Message> frames;  // frames reply() read past, oldest first

  // Starts the close handshake with `code` and waits for it to end.
  void close(int code = 1000);
  // Reads (and drops) every message until the connection ends; how it ended.
  Ended wait_end();
  // The socket's descriptor (a test's watchdog shuts it down to end a blocked read).
  int native_handle();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Threads that run AsyncConnections and timers (an io_context underneath).
class Loop {
 public:
  Loop();
  ~Loop();
  Loop(const Loop&) = delete;
  Loop& operator=(const Loop&) = delete;
  // Runs on `threads` threads (the caller's one of them) until stop() or no work is left.
  void run(unsigned threads);
  void stop();
  // `fn` after `delay`, on one of the loop's threads.
  void after(std::chrono::steady_clock::duration delay, std::function<void()> fn);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  friend class AsyncConnection;
};

// A connection whose handlers run one at a time, in order (its own strand). Every member may be
// called from any thread; handlers and `at` calls run on the strand.
class AsyncConnection : public std::enable_shared_from_this<AsyncConnection> {
 public:
  struct Handlers {
    std::function<void()> opened;                      // the handshake is done
    std::function<void(Message&&)> message;            // each message, in order
    std::function<void(const std::string&)> ended;     // once: what ended it (never empty)
  };
  static std::shared_ptr<AsyncConnection> create(Loop& loop, Endpoint server, std::string target, Handlers handlers);
  ~AsyncConnection();
  // Resolves, connects (TCP_NODELAY), upgrades, then reads until the connection ends.
  void start();
  // Queued and written in order.
  void send(const api::Request& r);
  template <class Body>
  void send(std::int64_t id, Body body) {
    send(request(id, std::move(body)));
  }
  void send_text(std::string text);
  // `fn` on this connection's strand at time `t` (every call runs; the connection stays alive
  // until it has).
  void at(std::chrono::steady_clock::time_point t, std::function<void()> fn);

 private:
  struct Impl;
  explicit AsyncConnection(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// One HTTP GET on its own connection (10 s to answer): the status and the body (for /healthz,
// /metrics, ...).
struct HttpResponse {
  int status = 0;
  std::string body;
};
HttpResponse http_get(const Endpoint& server, const std::string& target);

}  // namespace cutaway::client
