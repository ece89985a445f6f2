// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// Protocol messages, bytes to reply: each line of the input is one request, handled by one
// Session over a catalog of phantoms with a small budget as the server does (handle_text:
// parse, handle, and the error reply of a refusal), and every reply serialised as the server
// sends it (api::dump). Frames are taken (scene set-up, cuts, layout) but not rendered. A reply
// that is not valid UTF-8 or does not parse back as JSON is a finding; so is any exception or
// crash. (The dictionary, session.dict, brings ill-formed UTF-8 and deep nesting.)

#include <cstdlib>
#include <string_view>

#include "kernels/core/error.hpp"
#include "kernels/core/text.hpp"
#include "protocol/messages.hpp"
#include "server/session/session.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace cutaway;
  // Phantoms up to 50^3 (a read reserves five times the volume: two float fields beside it).
  static auto catalog = std::make_shared<server::Catalog>("", std::uint64_t(1280) << 10);
  server::Session session(catalog);
  std::string_view in(reinterpret_cast<const char*>(data), size);
  std::uint64_t t = 1;
  while (!in.empty()) {
    const std::size_t nl = in.find('\n');
    const std::string_view line = in.substr(0, nl);
    in = nl == std::string_view::npos ? std::string_view() : in.substr(nl + 1);
    const nlohmann::json reply = session.handle_text(line, t += 1000);
    const std::string text = api::dump(reply);
    if (!valid_utf8(text) || !nlohmann::json::accept(text)) std::abort();
    if (session.frame_due(t)) session.take_frame(t);
  }
  return 0;
}
