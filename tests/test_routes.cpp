// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// HTTP routing without sockets (server/http/routes.hpp): which upgrades go on, the probes'
// answers, /metrics behind the token, the probe reserve, files confined to the web root.

#include <gtest/gtest.h>

#include <unistd.h>
#include <filesystem>
#include <fstream>

#include "server/http/routes.hpp"

namespace cutaway::server {
namespace {

HttpRequest get(const std::string& target) {
  HttpRequest r;
  r.target = target;
  return r;
}

TEST(Routes, UpgradesNeedThePathTheKeyTheTokenAndAnOriginOfTheirOwn) {
  ServerConfig cfg;
  cfg.token = "s3cret";
  RouteState st{cfg};
  st.loopback = true;
  auto up = [&](HttpRequest r) {
    r.upgrade = true;
    const auto refused = refuse_upgrade(r, st);
    return refused ? refused->status : 101;
  };
  EXPECT_EQ(up(get("/api?token=s3cret")), 404);
  EXPECT_EQ(up(get("/ws?token=s3cret&session=bad%20key")), 400);
  EXPECT_EQ(up(get("/ws")), 401);
  EXPECT_EQ(up(get("/ws?token=s3cre")), 401);
  HttpRequest bearer = get("/ws");
  bearer.authorization = "Bearer s3cret";
  EXPECT_EQ(up(bearer), 101);
  // Origins: none (a script) and the server's own page go on; another site's page does not, nor
  // a rebound name on a loopback server.
  HttpRequest page = get("/ws?token=s3cret");
  page.host = "127.0.0.1:8080";
  EXPECT_EQ(up(page), 101);
  page.origin = "http://127.0.0.1:8080";
  EXPECT_EQ(up(page), 101);
  page.origin = "http://evil.example";
  EXPECT_EQ(up(page), 403);
  page.host = "evil.example:8080";
  page.origin = "http://evil.example:8080";
  EXPECT_EQ(up(page), 403) << "DNS rebinding: same-origin, but not a loopback name";
  st.loopback = false;
  EXPECT_EQ(up(page), 101) << "bound beyond loopback the Host is the server's name";
  cfg.allowed_origins = {"https://viewer.example"};
  EXPECT_EQ(up(page), 403);
  page.origin = "https://viewer.example";
  EXPECT_EQ(up(page), 101);
  HttpRequest probe = page;
  probe.probe_only = true;
  EXPECT_EQ(up(probe), 503) << "the probe reserve opens no sessions";
}

TEST(Routes, ProbesMetricsAndFiles) {
  namespace fs = std::filesystem;
  const fs::path root =
      fs::temp_directory_path() / ("cutaway-routes-" + std::to_string(::getpid()));
  fs::create_directories(root);
  std::ofstream(root / "index.html") << "<html></html>";
  std::ofstream(root.parent_path() / ("cutaway-routes-secret-" + std::to_string(::getpid())))
      << "no";
  ServerConfig cfg;
  cfg.web_root = root.string();
  cfg.render_timeout_s = 1;
  cfg.token = "t";
  std::pair<std::uint64_t, double> stalled{0, 0};
  bool ready = true;
  std::atomic<std::uint64_t> logged{0};
  RouteState st{cfg};
  st.stalled = [&] { return stalled; };
  st.ready = [&] { return ready; };
  st.metrics = [] { return std::string("cutaway_sessions 0\n"); };
  st.stuck_logged = &logged;
  EXPECT_EQ(route(get("/healthz"), st).status, 200);
  stalled = {123, 2.5};
  const HttpResponse h = route(get("/healthz"), st);
  EXPECT_EQ(h.status, 503);
  EXPECT_NE(h.body.find("no progress for 2.5 s"), std::string::npos) << h.body;
  EXPECT_EQ(logged.load(), 123u);
  EXPECT_EQ(route(get("/readyz"), st).status, 200);
  ready = false;
  EXPECT_EQ(route(get("/readyz"), st).status, 503);
  EXPECT_EQ(route(get("/metrics"), st).status, 401);
  EXPECT_EQ(route(get("/metrics?token=t"), st).status, 200);
  HttpRequest post = get("/");
  post.method = "POST";
  EXPECT_EQ(route(post, st).status, 405);
  const HttpResponse index = route(get("/"), st);
  EXPECT_EQ(index.status, 200);
  EXPECT_EQ(index.type, "text/html");
  EXPECT_EQ(route(get("/../cutaway-routes-secret-" + std::to_string(::getpid())), st).status, 404);
  // From the probe reserve: probes are answered once, anything else is 503.
  HttpRequest p = get("/healthz");
  p.probe_only = true;
  stalled = {0, 0};
  const HttpResponse ok = route(p, st);
  EXPECT_EQ(ok.status, 200);
  EXPECT_TRUE(ok.close);
  p.target = "/index.html";
  EXPECT_EQ(route(p, st).status, 503);
  fs::remove_all(root);
  fs::remove(root.parent_path() / ("cutaway-routes-secret-" + std::to_string(::getpid())));
}

TEST(Routes, QueryParameters) {
  EXPECT_EQ(query("/ws?a=1&token=x&b", "token").value_or("-"), "x");
  EXPECT_FALSE(query("/ws?tokenx=1", "token"));
  EXPECT_FALSE(query("/ws", "token"));
  EXPECT_EQ(query("/ws?token=", "token").value_or("-"), "");
}

}  // namespace
}  // namespace cutaway::server
