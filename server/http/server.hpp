// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// cutaway-server's network side: one port for the web client's files, the WebSocket API at /ws,
// /healthz, /readyz and /metrics (rendering is server/scheduler's). Boost.Beast stays out of this
// header: server/http's .cpp files (through server_impl.hpp) and server/pacs/dicomweb.cpp are
// the translation units that include it.

#include <atomic>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace cutaway::server {

struct ServerConfig {
  std::string bind = "127.0.0.1";
  int port = 8080;                // 0: any free port (see Server::port)
  std::string data_dir;           // volumes offered besides the phantom; empty: phantom only
  std::string web_root;           // the web client's files, served at /
  std::string backend = "auto";   // cpu | cuda | auto
  std::string token;              // when set, /ws needs ?token=... or "Authorization: Bearer ..."
  // Browser pages (Origin) that may open the API. Empty: only this server's own page (an Origin of
  // http(s)://HOST for the Host asked, a loopback name where bound to loopback) and clients that
  // send no Origin (scripts).
  std::vector<std::string> allowed_origins;
  int max_sessions = 16;
  int max_in_flight = 2;
  int max_requests_per_s = 400;   // per session; beyond it requests are refused
  double idle_timeout_s = 900;    // a session with no request for this long is closed (1000)
  double render_timeout_s = 120;  // /healthz fails while a frame has made no progress for longer (0: never)
  // The most one frame may cost (nominal samples, server/session/session.hpp's frame_samples): a
  // size, quality or volume that would cost more is refused at receipt (--max-frame-samples).
  double max_frame_samples = 4e9;
  // Replies and frames one connection may leave waiting (its client not reading); past it the
  // connection is closed and its session freed (--max-queued-mib).
  std::uint64_t max_queued_bytes = std::uint64_t(16) << 20;
  // Volume bytes loaded at once: every loaded volume has one device copy of the same size, so
  // this is the GPU memory budget for volumes (--gpu-memory-budget-mib).
  std::uint64_t memory_budget_bytes = std::uint64_t(8) << 30;
  std::string demo_scene;         // the request every new session starts with (may be empty)
  std::string jpeg = "auto";      // auto: on the GPU (nvJPEG) where the backend can, else cpu;
                                  // cpu: libjpeg-turbo on the encode threads; gpu: as auto
  int encode_threads = 0;         // CPU JPEG threads; 0: min(4, hardware threads)
  // Threads that render, each one session at a time (its own renderer and CUDA stream), so one
  // frame's host work overlaps another's kernels; 0: 4 with the CUDA backend, 1 with the CPU one
  // (whose renderer already uses every core).
  int render_threads = 0;
  // Threads running the network loop (WebSocket reads and writes, requests); 0: 2. Each
  // connection's handlers run one at a time on its strand whatever the count.
  int io_threads = 0;
  // A PACS over DICOMweb ("pacs:STUDY/SERIES" volume names, search_pacs requests); empty: none.
  // Credentials come from the config file or the environment, never from flags.
  std::string pacs_url, pacs_user, pacs_password, pacs_token;
  std::string pacs_cache_dir;                               // empty: <temp>/cutaway-pacs
  std::uint64_t pacs_cache_bytes = std::uint64_t(4) << 30;  // fetched series kept on disk
  double pacs_timeout_s = 60;                               // per HTTP exchange with the PACS
  // SIGTERM's drain (drain()): how long open sessions keep being served, told to move, before
  // the rest are closed with 1001. /readyz answers 503 from its start.
  double drain_s = 20;
  // Connections (HTTP and WebSocket) open at once, in all and per client address (0: no cap per
  // address; behind a gateway the address is the gateway's); beyond, a connection gets 503 and is
  // closed. A request's header, or a WebSocket handshake, must arrive within handshake_timeout_s
  // (slow clients holding connections open are cut off).
  int max_connections = 4096;
  int max_connections_per_ip = 64;
  double handshake_timeout_s = 10;
  std::string instance;  // this server's name in hello acks and logs (a pod's name); empty: the host name
  std::string log_format = "text", log_level = "info";  // set up by the program (setup_logging)
};

class Server {
 public:
  explicit Server(ServerConfig cfg);
  ~Server();
  // Binds, then serves on the calling thread (with its I/O, render and encode threads) until stop().
  void run();
  // Thread-safe: stop accepting, close sessions with 1001 (going away), return from run().
  void stop();
  // Thread-safe: the graceful stop (SIGTERM). /readyz turns 503 and new sessions are refused at
  // once, while the port stays open for probes; every session gets a `draining` event, so its
  // client can move it (get_scene, reconnect, set_scene) while it is still served; after
  // cfg.drain_s, or once no session is left, as stop(). A second call, or stop(), ends it now.
  void drain();
  // The bound port (after run() has started listening; blocks until then).
  int port() const;

  struct Impl;  // opaque: server.cpp

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace cutaway::server
