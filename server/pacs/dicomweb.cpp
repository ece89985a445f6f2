// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "server/pacs/dicomweb.hpp"

#include <utility>  // before Asio (Boost 1.74)

#include <boost/asio.hpp>
#include <boost/beast.hpp>
#include <algorithm>
#include <cctype>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <random>

#include "kernels/core/error.hpp"
#include "server/pacs/multipart.hpp"

namespace cutaway::server::pacs {

namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace net = boost::asio;
namespace fs = std::filesystem;
using tcp = net::ip::tcp;
using nlohmann::json;

void check_uid(const std::string& uid, const char* what) {
  if (!is_dicom_uid(uid)) throw InvalidArgument(std::string(what) + ": not a DICOM UID (digits and dots, at most 64)");
}

std::string url_encode(const std::string& s) {
  static const char* hex = "0123456789ABCDEF";
  std::string o;
  for (unsigned char c : s) {
    if (std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~' || c == '*') o += char(c);
    else o += '%', o += hex[c >> 4], o += hex[c & 15];
  }
  return o;
}

std::string base64(const std::string& in) {
  static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string o;
  std::size_t i = 0;
  for (; i + 2 < in.size(); i += 3) {
    const unsigned v = (unsigned char)in[i] << 16 | (unsigned char)in[i + 1] << 8 | (unsigned char)in[i + 2];
    o += t[v >> 18], o += t[(v >> 12) & 63], o += t[(v >> 6) & 63], o += t[v & 63];
  }
  if (i + 1 == in.size()) {
    const unsigned v = (unsigned char)in[i] << 16;
    o += t[v >> 18], o += t[(v >> 12) & 63], o += "==";
  } else if (i + 2 == in.size()) {
    const unsigned v = (unsigned char)in[i] << 16 | (unsigned char)in[i + 1] << 8;
    o += t[v >> 18], o += t[(v >> 12) & 63], o += t[(v >> 6) & 63], o += '=';
  }
  return o;
}

// A value of a DICOM JSON model object: the first of tag's values as text, "" where absent.
std::string value_of(const json& obj, const char* tag) {
  if (!obj.is_object() || !obj.contains(tag)) return {};
  const json& e = obj[tag];
  if (!e.is_object() || !e.contains("Value") || !e["Value"].is_array() || e["Value"].empty()) return {};
  const json& v = e["Value"][0];
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number()) return v.dump();
  return {};
}

std::string values_joined(const json& obj, const char* tag) {
  std::string s;
  if (!obj.is_object() || !obj.contains(tag) || !obj[tag].contains("Value") || !obj[tag]["Value"].is_array()) return s;
  for (const json& v : obj[tag]["Value"])
    if (v.is_string()) s += (s.empty() ? "" : "/") + v.get<std::string>();
  return s;
}

int int_of(const json& obj, const char* tag) {
  const std::string v = value_of(obj, tag);
  char* end = nullptr;
  const long n = std::strtol(v.c_str(), &end, 10);
  return end == v.c_str() || n < 0 || n > 10000000 ? 0 : int(n);
}

class DicomWebClient final : public PacsSource {
 public:
  explicit DicomWebClient(DicomWebConfig cfg) : cfg_(std::move(cfg)) {
    const std::string& u = cfg_.url;
    if (u.rfind("https://", 0) == 0)
      throw InvalidArgument("pacs url: https is not built in; reach the PACS over http on loopback or the private "
                            "network (a TLS-terminating proxy in front of it)");
    if (u.rfind("http://", 0) != 0) throw InvalidArgument("pacs url: must start with http://");
    std::string rest = u.substr(7);
    const std::size_t slash = rest.find('/');
    std::string hostport = rest.substr(0, slash);
    prefix_ = slash == std::string::npos ? "" : rest.substr(slash);
    while (!prefix_.empty() && prefix_.back() == '/') prefix_.pop_back();
    const std::size_t colon = hostport.rfind(':');
    host_ = colon == std::string::npos ? hostport : hostport.substr(0, colon);
    port_ = colon == std::string::npos ? "80" : hostport.substr(colon + 1);
    if (host_.empty() || port_.empty() || port_.find_first_not_of("0123456789") != std::string::npos)
      throw InvalidArgument("pacs url: write http://HOST[:PORT]/PREFIX");
    if (cfg_.cache_dir.empty()) throw InvalidArgument("pacs cache: a folder for fetched series is needed");
    std::error_code ec;
    fs::create_directories(cfg_.cache_dir, ec);
    if (!fs::is_directory(cfg_.cache_dir, ec)) throw InvalidArgument("pacs cache " + cfg_.cache_dir + ": not a folder");
  }

  std::vector<PacsStudy> studies(const PacsQuery& q) override {
    std::string query;
    auto add = [&](const char* key, const std::string& v) {
      if (!v.empty()) query += std::string(query.empty() ? "?" : "&") + key + "=" + url_encode(v);
    };
    add("PatientID", q.patient_id);
    add("StudyDate", q.date);
    add("ModalitiesInStudy", q.modality);
    add("includefield", "00081030");
    add("includefield", "00201206");
    const json list = get_json("/studies" + query);
    std::vector<PacsStudy> out;
    for (const json& s : list) {
      PacsStudy st{value_of(s, "0020000D"), value_of(s, "00080020"), value_of(s, "00081030"), values_joined(s, "00080061"),
                   int_of(s, "00201206")};
      if (!st.uid.empty()) out.push_back(st);
    }
    return out;
  }

  std::vector<PacsSeries> series(const std::string& study) override {
    check_uid(study, "study");
    const json list = get_json("/studies/" + study + "/series");
    std::vector<PacsSeries> out;
    for (const json& s : list) {
      PacsSeries se{value_of(s, "0020000E"), value_of(s, "00080060"), value_of(s, "0008103E"), int_of(s, "00201209")};
      if (!se.uid.empty()) out.push_back(se);
    }
    return out;
  }

  std::string fetch(const std::string& study, const std::string& series_uid,
                    const std::function<void(double)>& progress) override {
    check_uid(study, "study");
    check_uid(series_uid, "series");
    const fs::path done = fs::path(cfg_.cache_dir) / series_uid;
    std::error_code ec;
    if (fs::is_directory(done, ec)) {
      fs::last_write_time(done, fs::file_time_type::clock::now(), ec);  // most recently used
      return done.string();
    }
    const std::string base = "/studies/" + study + "/series/" + series_uid;
    std::vector<std::string> sops;
    for (const json& i : get_json(base + "/instances")) {
      const std::string sop = value_of(i, "00080018");
      check_uid(sop, "instance");
      sops.push_back(sop);
    }
    if (sops.empty()) throw PacsError("the PACS lists no instances in series " + series_uid);
    // Into a folder of its own, renamed into place only when every instance is there: a series
    // is visible complete or not at all, whatever fails midway.
    const fs::path partial = fs::path(cfg_.cache_dir) / (series_uid + ".partial-" + std::to_string(std::random_device{}()));
    fs::create_directories(partial);
    try {
      for (std::size_t k = 0; k < sops.size(); ++k) {
        std::string content_type;
        // transfer-syntax=*: as stored, decoded here (GDCM), not transcoded by the PACS.
        const std::string body =
            get(base + "/instances/" + sops[k], "multipart/related; type=\"application/dicom\"; transfer-syntax=*", &content_type);
        std::vector<Part> parts;
        try {
          parts = parse_multipart(body, multipart_boundary(content_type));
        } catch (const PacsError&) {
          throw;
        } catch (const Error& e) {
          throw PacsError(std::string("the PACS sent a malformed multipart answer: ") + e.what());
        }
        if (parts.empty()) throw PacsError("the PACS sent no DICOM part for instance " + sops[k]);
        std::ofstream f(partial / (sops[k] + ".dcm"), std::ios::binary);
        f.write(parts[0].body.data(), std::streamsize(parts[0].body.size()));
        if (!f) throw PacsError("pacs cache " + cfg_.cache_dir + ": cannot write (disk full?)");
        if (progress) progress(double(k + 1) / double(sops.size()));
      }
      std::lock_guard<std::mutex> lock(cache_mutex_);
      fs::rename(partial, done, ec);
      if (ec && !fs::is_directory(done)) throw PacsError("pacs cache: cannot move the fetched series into place: " + ec.message());
      fs::remove_all(partial, ec);  // where another fetch of it finished first
      trim_cache(done);
    } catch (...) {
      fs::remove_all(partial, ec);
      throw;
    }
    return done.string();
  }

 private:
  // Oldest fetched series go until the cache is within its bound; `keep` stays.
  void trim_cache(const fs::path& keep) {
    std::error_code ec;
    std::vector<std::pair<fs::file_time_type, fs::path>> dirs;
    std::uint64_t total = 0;
    for (const auto& e : fs::directory_iterator(cfg_.cache_dir, ec)) {
      if (!e.is_directory(ec) || e.path().filename().string().find(".partial-") != std::string::npos) continue;
      std::uint64_t bytes = 0;
      for (const auto& f : fs::recursive_directory_iterator(e.path(), ec))
        if (f.is_regular_file(ec)) bytes += f.file_size(ec);
      total += bytes;
      dirs.push_back({fs::last_write_time(e.path(), ec), e.path()});
    }
    std::sort(dirs.begin(), dirs.end());
    for (const auto& [t, p] : dirs) {
      if (total <= cfg_.cache_bytes) break;
      if (p == keep) continue;
      std::uint64_t bytes = 0;
      for (const auto& f : fs::recursive_directory_iterator(p, ec))
        if (f.is_regular_file(ec)) bytes += f.file_size(ec);
      fs::remove_all(p, ec);
      total -= std::min(total, bytes);
    }
  }

  json get_json(const std::string& path) {
    const std::string body = get(path, "application/dicom+json", nullptr);
    if (body.empty()) return json::array();  // some servers answer 204 for no match
    json j = json::parse(body, nullptr, false);
    if (j.is_discarded() || !j.is_array())
      throw PacsError("the PACS answered " + path.substr(0, std::min<std::size_t>(60, path.find('?'))) +
                  " with something else than a DICOM JSON array");
    return j;
  }

  // One GET; the body, or Error naming the status.
  std::string get(const std::string& path, const std::string& accept, std::string* content_type) {
    net::io_context ioc;
    tcp::resolver resolver(ioc);
    beast::tcp_stream stream(ioc);
    const auto timeout = std::chrono::milliseconds(std::int64_t(cfg_.timeout_s * 1000));
    beast::error_code ec;
    const auto endpoints = resolver.resolve(host_, port_, ec);
    if (ec) throw PacsError("PACS " + host_ + ": " + ec.message());
    // Beast's timeouts hold for asynchronous operations only: each step is one, run to its end.
    auto run = [&](const char* step) {
      ioc.restart();
      ioc.run();
      if (ec == beast::error::timeout)
        throw PacsError("PACS " + host_ + ":" + port_ + ": " + step + " timed out after " + std::to_string(int(cfg_.timeout_s)) + " s");
      if (ec) throw PacsError("PACS " + host_ + ":" + port_ + ": " + step + ": " + ec.message());
    };
    stream.expires_after(timeout);
    stream.async_connect(endpoints, [&](beast::error_code e, const tcp::endpoint&) { ec = e; });
    run("connecting");
    http::request<http::empty_body> req{http::verb::get, prefix_ + path, 11};
    req.set(http::field::host, host_);
    req.set(http::field::accept, accept);
    req.set(http::field::user_agent, "cutaway");
    if (!cfg_.token.empty()) req.set(http::field::authorization, "Bearer " + cfg_.token);
    else if (!cfg_.user.empty()) req.set(http::field::authorization, "Basic " + base64(cfg_.user + ":" + cfg_.password));
    stream.expires_after(timeout);
    http::async_write(stream, req, [&](beast::error_code e, std::size_t) { ec = e; });
    run("sending the request");
    beast::flat_buffer buffer;
    http::response_parser<http::string_body> parser;
    parser.body_limit(std::uint64_t(2) << 30);
    stream.expires_after(timeout);
    http::async_read(stream, buffer, parser, [&](beast::error_code e, std::size_t) { ec = e; });
    run("reading the answer");
    stream.socket().shutdown(tcp::socket::shutdown_both, ec);
    auto& res = parser.get();
    const unsigned status = res.result_int();
    if (status == 401 || status == 403)
      throw PacsError("the PACS refused the credentials (HTTP " + std::to_string(status) + ")");
    if (status == 204) return {};
    // The path without its query: a query may hold a patient ID, which must not reach a log.
    if (status != 200)
      throw PacsError("the PACS answered HTTP " + std::to_string(status) + " to " + path.substr(0, std::min<std::size_t>(80, path.find('?'))));
    if (content_type) *content_type = std::string(res[http::field::content_type]);
    return std::move(res.body());
  }

  DicomWebConfig cfg_;
  std::string host_, port_, prefix_;
  std::mutex cache_mutex_;
};

}  // namespace

std::shared_ptr<PacsSource> make_dicomweb(const DicomWebConfig& cfg) { return std::make_shared<DicomWebClient>(cfg); }

}  // namespace cutaway::server::pacs
