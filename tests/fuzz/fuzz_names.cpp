// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// File names and header strings into replies: the input's first line is a file name (any bytes
// but '/' and NUL), the rest a header string. The file is made in a data directory, listed by a
// Session as the server does, and opened by the name the listing shows; the header string is
// put into an error reply as readers quote header fields. Every reply must be UTF-8 that parses
// back, the listed name must open the file, and the text helpers must keep their contracts.

#include <cstdlib>
#include <filesystem>
#include <string_view>

#include "kernels/core/text.hpp"
#include "protocol/messages.hpp"
#include "server/session/session.hpp"
#include "tests/fuzz/fuzz_common.hpp"

namespace {

void must(bool ok) {
  if (!ok) std::abort();
}

void must_be_text(const nlohmann::json& reply) {
  const std::string text = cutaway::api::dump(reply);
  must(cutaway::valid_utf8(text) && nlohmann::json::accept(text));
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace cutaway;
  namespace fs = std::filesystem;
  const std::string_view in(reinterpret_cast<const char*>(data), size);
  const std::size_t nl = in.find('\n');
  const std::string raw_name(in.substr(0, nl));
  const std::string header(nl == std::string_view::npos ? std::string_view() : in.substr(nl + 1));

  // The text helpers' contracts, on any bytes.
  const std::string u = to_utf8(header);
  must(valid_utf8(u));
  must(!valid_utf8(header) || u == header);
  const std::string cut = utf8_prefix(header, 64);
  must(valid_utf8(cut) && cut.size() <= 64 + 3);
  must_be_text(api::error_reply(1, "open_volume", "x.nrrd: unknown encoding '" + header + "'", "volume"));

  // A file of that name (a MetaImage of 8 voxels), listed and opened as listed.
  if (raw_name.empty() || raw_name.size() > 200 || raw_name.find_first_of(std::string("/\0", 2)) != std::string::npos ||
      raw_name == "." || raw_name == ".." || raw_name.rfind("phantom:", 0) == 0 || raw_name.rfind("pacs:", 0) == 0)
    return 0;  // (names that read as the built-in ones are not listed: Catalog::list)
  static const fs::path dir = fuzz::scratch() / "data";
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string name = raw_name + ".mha";
  {
    const std::string mha = "ObjectType = Image\nNDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n";
    std::string bytes = mha + std::string(8, '\1');
    fuzz::write_file("data/" + name, reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
  }
  auto catalog = std::make_shared<server::Catalog>(dir.string());
  catalog->set_list_ttl(0);
  server::Session session(catalog);
  const nlohmann::json list = session.handle_text(R"({"id":1,"type":"list_volumes"})", 1000);
  must_be_text(list);
  std::string shown;
  for (const auto& v : list["result"]["volumes"])
    if (v["name"].get<std::string>().rfind("phantom:", 0) != 0) shown = v["name"];
  must(shown == to_utf8(name));
  const nlohmann::json open = session.handle_text(nlohmann::json{{"id", 2}, {"type", "open_volume"}, {"name", shown}}.dump(), 2000);
  must_be_text(open);
  // A name that a listing shows opens (where two names on disk read alike, the first found).
  must(open["type"] == "ack");
  return 0;
}
