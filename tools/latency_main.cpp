// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// cutaway-latency: command-to-frame latency of a running cutaway-server, one session. Sends an
// orbit step, waits for the first frame that reflects it, acknowledges it, repeats; prints p50
// and p99 of the client-side round trip and of the server's receipt-to-send time (from the
// frame headers), and writes them as JSON with --json.

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>

#include "kernels/core/quality.hpp"
#include "protocol/client/client.hpp"
#include "tools/cli.hpp"

using nlohmann::json;
using namespace cutaway;

namespace {

const char* kUsage = R"(cutaway-latency: command-to-frame latency of one session of a running cutaway-server

  --url HOST:PORT        the server, or ws://HOST:PORT (default 127.0.0.1:8080)
  --token T              the server's token, if it has one
  --volume NAME          what to open (default phantom:256)
  --size WxH             view size (default 1024x1024)
  --quality NAME         the interactive quality (default standard)
  --commands N           orbit steps timed (default 200)
  --json FILE            write the figures
)";

}  // namespace

int main(int argc, char** argv) {
  try {
    const cli::Args a(argc, argv, {"help"}, {"url", "token", "volume", "size", "quality", "commands", "json"});
    if (a.has("help")) {
      std::cout << kUsage;
      return 0;
    }
    const client::Endpoint server = client::parse_endpoint(a.get("url", "127.0.0.1:8080"));
    int w = 1024, h = 1024;
    a.size("size", w, h);
    const int n = int(a.number("commands", 200, 1, 1e6));
    const std::string q = a.get("quality", "standard");
    api::SetQuality quality;
    quality.interactive = quality.still = quality_preset(q);  // both: every frame timed is this quality
    quality.idle_s = 3600;
    client::Connection c(server, client::ws_target(a.get("token")));
    c.send(1, api::Hello{api::kProtocolVersion, "cutaway-latency"});
    c.send(2, api::SetSize{w, h});
    c.send(3, quality);
    c.send(4, api::OpenVolume{a.get("volume", "phantom:256")});
    std::vector<double> round_trip_ms, server_ms, render_ms, encode_ms;
    std::int64_t want = 4;
    auto clock = [] { return std::chrono::steady_clock::now(); };
    auto sent = clock();
    int done = -1;  // the first frame (the open) is not timed
    while (done < n) {
      const client::Message m = c.read();
      if (!m.binary) {
        if (m.type() == "error") throw std::runtime_error("server: " + m.data);
        continue;
      }
      const api::FrameHeader fh = m.header();
      c.send(1000000 + std::int64_t(fh.frame), api::AckFrame{fh.frame});
      if (fh.last_command != want) continue;
      if (done >= 0) {
        round_trip_ms.push_back(std::chrono::duration<double, std::milli>(clock() - sent).count());
        server_ms.push_back(double(fh.send_us - fh.received_us) * 1e-3);
        render_ms.push_back(double(fh.render_end_us - fh.render_start_us) * 1e-3);
        encode_ms.push_back(double(fh.encode_end_us - fh.render_end_us) * 1e-3);
      }
      ++done;
      want = 10 + done;
      sent = clock();
      c.send(want, api::Orbit{360.0 / 97, 0});
    }
    c.send(5, api::Close{});
    std::printf("%-28s %9s %9s\n", "ms (one session)", "p50", "p99");
    std::printf("%-28s %9.3f %9.3f\n", "command to frame (client)", cli::percentile(round_trip_ms, 0.5), cli::percentile(round_trip_ms, 0.99));
    std::printf("%-28s %9.3f %9.3f\n", "receipt to send (server)", cli::percentile(server_ms, 0.5), cli::percentile(server_ms, 0.99));
    std::printf("%-28s %9.3f %9.3f\n", "render", cli::percentile(render_ms, 0.5), cli::percentile(render_ms, 0.99));
    std::printf("%-28s %9.3f %9.3f\n", "encode", cli::percentile(encode_ms, 0.5), cli::percentile(encode_ms, 0.99));
    if (a.has("json")) {
      std::ofstream out(a.get("json"));
      out << json{{"volume", a.get("volume", "phantom:256")}, {"width", w}, {"height", h}, {"quality", q}, {"commands", n},
                  {"round_trip_ms_p50", cli::percentile(round_trip_ms, 0.5)}, {"round_trip_ms_p99", cli::percentile(round_trip_ms, 0.99)},
                  {"server_ms_p50", cli::percentile(server_ms, 0.5)}, {"server_ms_p99", cli::percentile(server_ms, 0.99)},
                  {"render_ms_p50", cli::percentile(render_ms, 0.5)}, {"encode_ms_p50", cli::percentile(encode_ms, 0.5)}}
                 .dump(2)
          << "\n";
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cutaway-latency: %s\n", e.what());
    return 2;
  }
}
