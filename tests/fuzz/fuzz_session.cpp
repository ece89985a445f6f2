// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Protocol messages: each line of the input is one request, parsed (api::parse_request) and, when
// it parses, handled by one Session over a catalog of phantoms with a small budget, as the server
// does. Frames are taken (scene set-up, cuts, layout) but not rendered. A RequestError is a
// refusal; anything else is a finding.

#include <string_view>

#include "kernels/core/error.hpp"
#include "protocol/messages.hpp"
#include "server/session/session.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace cutaway;
  static auto catalog = std::make_shared<server::Catalog>("", std::uint64_t(256) << 10);  // phantoms up to 50^3
  server::Session session(catalog);
  std::string_view in(reinterpret_cast<const char*>(data), size);
  std::uint64_t t = 1;
  while (!in.empty()) {
    const std::size_t nl = in.find('\n');
    const std::string_view line = in.substr(0, nl);
    in = nl == std::string_view::npos ? std::string_view() : in.substr(nl + 1);
    try {
      const api::Request r = api::parse_request(line);
      session.handle(r, t += 1000);
      if (session.frame_due(t)) session.take_frame(t);
    } catch (const api::RequestError&) {
    }
  }
  return 0;
}
