// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The tools' shared command-line pieces (tools/cli.hpp): one percentile; the client library's one server address (protocol/client/client.hpp).
#include <gtest/gtest.h>

#include "kernels/core/error.hpp"
#include "protocol/client/client.hpp"
#include "tools/cli.hpp"

namespace cutaway {
namespace {

TEST(Cli, PercentilesInterpolateBetweenOrderStatistics) {
  // Position q (n - 1) of the sorted values, as NumPy's default: 1..5 unsorted.
  const std::vector<double> v = {5, 1, 4, 2, 3};
  EXPECT_DOUBLE_EQ(cli::percentile(v, 0), 1);
  EXPECT_DOUBLE_EQ(cli::percentile(v, 0.5), 3);
  EXPECT_DOUBLE_EQ(cli::percentile(v, 0.95), 4.8);
  EXPECT_DOUBLE_EQ(cli::percentile(v, 1), 5);
  EXPECT_DOUBLE_EQ(cli::percentile({7}, 0.99), 7);
  EXPECT_DOUBLE_EQ(cli::percentile({}, 0.5), 0);
  EXPECT_DOUBLE_EQ(cli::percentile({0, 10}, 0.25), 2.5);
}

TEST(Cli, TheServerIsHostPortOrAWebSocketUrl) {
  for (const std::string u : {"127.0.0.1:8080", "ws://127.0.0.1:8080", "ws://127.0.0.1:8080/", "ws://127.0.0.1:8080/ws"}) {
    const client::Endpoint e = client::parse_endpoint(u);
    EXPECT_EQ(e.host, "127.0.0.1") << u;
    EXPECT_EQ(e.port, "8080") << u;
  }
  const client::Endpoint v6 = client::parse_endpoint("ws://[::1]:9000/ws");
  EXPECT_EQ(v6.host, "::1");
  EXPECT_EQ(v6.port, "9000");
  EXPECT_EQ(client::parse_endpoint("cutaway.example:443").host, "cutaway.example");
  const auto refused = [](const std::string& u) {
    try {
      client::parse_endpoint(u);
    } catch (const InvalidArgument& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(refused("wss://h:443").find("wss:// is not spoken"), std::string::npos);
  for (const std::string u : {"http://h:80", "h", "h:", ":80", "h:0", "h:65536", "h:8o", "ws://h:80/other", "::1:80", "[::1]80"})
    EXPECT_NE(refused(u).find("HOST:PORT or ws://HOST:PORT"), std::string::npos) << u;
}

TEST(Cli, RenamedOptionsStillWorkUnderTheirNewName) {
  std::vector<std::string> words = {"cutaway-bench", "--backends", "cpu,cuda", "--tf=CT-Bone", "--qualities=high"};
  std::vector<char*> argv;
  for (auto& w : words) argv.push_back(w.data());
  const cli::Args a(int(argv.size()), argv.data(), {}, {"backend", "tf", "quality"},
                    {{"backends", "backend"}, {"qualities", "quality"}});
  EXPECT_EQ(a.get("backend"), "cpu,cuda");
  EXPECT_EQ(a.get("quality"), "high");
  EXPECT_EQ(a.get("tf"), "CT-Bone");
  EXPECT_FALSE(a.has("backends"));
  // A name neither current nor renamed is refused, naming the current ones only.
  std::vector<std::string> bad = {"cutaway-bench", "--volumes", "x"};
  std::vector<char*> bargv;
  for (auto& w : bad) bargv.push_back(w.data());
  try {
    cli::Args b(int(bargv.size()), bargv.data(), {}, {"volume"}, {{"backends", "backend"}});
    ADD_FAILURE() << "--volumes accepted";
  } catch (const InvalidArgument& e) {
    EXPECT_NE(std::string(e.what()).find("known: --volume"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace cutaway
