// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "protocol/messages.hpp"

#include <algorithm>
#include <cmath>
#include <set>

#include "kernels/core/text.hpp"
#include "protocol/json_checks.hpp"

namespace cutaway::api {

using nlohmann::json;
using namespace json_checks;

const std::vector<RequestSpec>& request_specs() {
  static const std::vector<RequestSpec> s = {
      {"hello", {"version", "client", "scene_events"}, {"version"}, {}, true},
      {"list_volumes", {}, {}, {}, true},
      {"open_volume", {"name", "labels"}, {"name"}},
      {"camera", {"camera"}, {"camera"}},
      {"orbit", {"azimuth", "elevation"}, {}},
      {"pan", {"dx", "dy"}, {}},
      {"zoom", {"factor"}, {"factor"}},
      {"transfer_function", {"transfer_function"}, {"transfer_function"}},
      {"window", {"width", "level"}, {"width", "level"}},
      {"cut", {"cut"}, {"cut"}},
      {"parts", {"parts", "context", "colors"}, {}, {{"context_opacity", "context"}}},
      {"layout", {"layout", "animation_s"}, {"layout"}, {{"animation", "animation_s"}}},
      {"quality", {"interactive", "still", "idle_s"}, {}, {{"idle", "idle_s"}}},
      {"size", {"width", "height", "device_pixel_ratio"}, {"width", "height"}},
      {"render_still", {"width", "height", "format"}, {}, {}, true, "still"},
      {"get_scene", {}, {}, {}, true},
      {"set_scene", {"scene"}, {"scene"}},
      {"ack_frame", {"frame"}, {"frame"}, {}, true, "frame_ack"},
      {"close", {}, {}, {}, true},
      {"pick", {"x", "y"}, {"x", "y"}, {}, true},
      {"search_pacs", {"level", "patient_id", "date", "modality", "study"}, {}, {}, true, "pacs_search"},
  };
  return s;
}

const std::vector<std::string>& request_types() {
  static const std::vector<std::string> t = [] {
    std::vector<std::string> v;
    for (const RequestSpec& r : request_specs()) v.push_back(r.type);
    return v;
  }();
  return t;
}

namespace {

Body parse_body(const std::string& type, const json& j) {
  // Field paths are rooted at the request: `factor`, `scene.parts[3].transfer_function.opacity[1][1]`.
  // The allowed fields are the registry's (request_specs), so the parser cannot drift from it.
  const RequestSpec* spec = nullptr;
  for (const RequestSpec& r : request_specs())
    if (r.type == type) spec = &r;
  auto keys = [&] {
    std::set<std::string> k(spec->fields.begin(), spec->fields.end());
    for (const auto& [old_name, name] : spec->renamed) k.insert(old_name);
    k.insert({"id", "type"});
    only_keys(j, "", std::move(k));
  };
  // A field the registry renamed, under its name or its old one (RequestSpec::renamed); `hint`
  // ends the deprecation note.
  auto renamed_field = [&](const char* name, const char* hint = nullptr) -> Named {
    for (const auto& [old_name, now] : spec->renamed)
      if (now == name) return renamed(j, "", name, old_name.c_str(), hint);
    const auto it = j.find(name);
    return it == j.end() ? Named{} : Named{&*it, name};
  };
  auto need = [&](const char* k) -> const json& {
    if (!j.contains(k)) bad(std::string(k), "required");
    return j[k];
  };
  if (type == "hello") {
    keys();
    Hello h;
    h.version = int(integer(need("version"), "version", 1, 1000));
    if (j.contains("client")) h.client = string(j["client"], "client").substr(0, 200);
    if (j.contains("scene_events")) h.scene_events = boolean(j["scene_events"], "scene_events");
    return h;
  }
  if (type == "list_volumes") {
    keys();
    return ListVolumes{};
  }
  if (type == "open_volume") {
    keys();
    OpenVolume o;
    o.name = string(need("name"), "name");
    if (j.contains("labels")) o.labels = string(j["labels"], "labels");
    if (o.name.empty() || o.name.size() > 4096) bad("name", "must be 1 to 4096 characters");
    return o;
  }
  if (type == "camera") {
    keys();
    return SetCamera{camera_spec_from_json(need("camera"), "camera")};
  }
  if (type == "orbit") {
    keys();
    Orbit o;
    if (j.contains("azimuth")) o.azimuth = number(j["azimuth"], "azimuth", -360, 360);
    if (j.contains("elevation")) o.elevation = number(j["elevation"], "elevation", -180, 180);
    return o;
  }
  if (type == "pan") {
    keys();
    Pan p;
    if (j.contains("dx")) p.dx = number(j["dx"], "dx", -100, 100);
    if (j.contains("dy")) p.dy = number(j["dy"], "dy", -100, 100);
    return p;
  }
  if (type == "search_pacs") {
    keys();
    SearchPacs q;
    auto text = [&](const char* k, std::size_t max, const char* allowed) {
      if (!j.contains(k)) return std::string();
      const std::string v = string(j[k], std::string(k));
      if (v.size() > max || (allowed && v.find_first_not_of(allowed) != std::string::npos))
        bad(std::string(k), std::string("at most ") + std::to_string(max) + " characters" + (allowed ? std::string(" of ") + allowed : ""));
      return v;
    };
    if (j.contains("level")) q.level = string(j["level"], "level");
    if (q.level != "studies" && q.level != "series") bad("level", "must be studies or series");
    q.patient_id = text("patient_id", 64, nullptr);
    q.date = text("date", 17, "0123456789-");
    q.modality = text("modality", 16, "ABCDEFGHIJKLMNOPQRSTUVWXYZ");
    q.study = text("study", 64, "0123456789.");
    if (q.level == "series" && q.study.empty()) bad("study", "required for level series");
    return q;
  }
  if (type == "pick") {
    keys();
    return Pick{number(need("x"), "x", 0, 1), number(need("y"), "y", 0, 1)};
  }
  if (type == "zoom") {
    keys();
    return Zoom{number(need("factor"), "factor", 1e-3, 1e3)};
  }
  if (type == "transfer_function") {
    keys();
    return SetTransferFunction{transfer_function_spec_from_json(need("transfer_function"), "transfer_function")};
  }
  if (type == "window") {
    keys();
    return SetWindow{number(need("width"), "width", 1e-6, 1e9), number(need("level"), "level", -1e9, 1e9)};
  }
  if (type == "cut") {
    keys();
    SetCut c;
    const json& v = need("cut");
    if (!v.is_null()) c.cut = cut_from_json(v, "cut");
    return c;
  }
  if (type == "parts") {
    keys();
    SetParts p;
    if (j.contains("parts")) p.parts = part_looks_from_json(j["parts"], "parts");
    // The context's look as a scene document gives it ({"opacity": x}); context_opacity, the old
    // spelling, is the opacity alone.
    if (const Named c = renamed_field("context", "as in a scene document: {\"opacity\": x}")) {
      if (c.key == std::string("context")) {
        only_keys(*c, "context", {"opacity"});
        if (c.value->contains("opacity")) p.context_opacity = number((*c)["opacity"], "context.opacity", 0, 10);
      } else {
        p.context_opacity = number(*c, "context_opacity", 0, 10);
      }
    }
    if (j.contains("colors")) {
      p.colors = string(j["colors"], "colors");
      if (*p.colors != "table" && *p.colors != "none") bad("colors", "must be \"table\" or \"none\"");
    }
    return p;
  }
  if (type == "layout") {
    keys();
    SetLayout l;
    layout_from_json(need("layout"), "layout", l.layout, l.select_label);
    if (const Named a = renamed_field("animation_s")) l.animation_s = number(*a, a.key, 0, 60);
    return l;
  }
  if (type == "quality") {
    keys();
    SetQuality q;
    if (j.contains("interactive")) q.interactive = quality_from_json(j["interactive"], "interactive");
    if (j.contains("still")) q.still = quality_from_json(j["still"], "still");
    if (const Named i = renamed_field("idle_s")) q.idle_s = number(*i, i.key, 0, 3600);
    return q;
  }
  if (type == "size") {
    keys();
    SetSize z;
    z.width = int(integer(need("width"), "width", 1, kMaxViewSide));
    z.height = int(integer(need("height"), "height", 1, kMaxViewSide));
    if (j.contains("device_pixel_ratio")) z.device_pixel_ratio = number(j["device_pixel_ratio"], "device_pixel_ratio", 0.25, 4);
    if (double(z.width) * z.device_pixel_ratio > kMaxViewSide || double(z.height) * z.device_pixel_ratio > kMaxViewSide)
      bad("device_pixel_ratio", "width and height times the ratio must be at most " + std::to_string(kMaxViewSide));
    return z;
  }
  if (type == "render_still") {
    keys();
    RenderStill r;
    if (j.contains("width") != j.contains("height")) bad(j.contains("width") ? "height" : "width", "required with the other (an export's size)");
    r.exports = j.contains("width") || j.contains("format");
    if (j.contains("width")) {
      r.width = int(integer(j["width"], "width", 1, kMaxViewSide));
      r.height = int(integer(j["height"], "height", 1, kMaxViewSide));
    }
    if (j.contains("format")) {
      const std::string f = string(j["format"], "format");
      if (f != "jpeg" && f != "png") bad("format", "must be jpeg or png");
      r.png = f == "png";
    }
    return r;
  }
  if (type == "get_scene") {
    keys();
    return GetScene{};
  }
  if (type == "set_scene") {
    keys();
    return SetScene{scene_document_from_json(need("scene"))};
  }
  if (type == "ack_frame") {
    keys();
    return AckFrame{std::uint64_t(integer(need("frame"), "frame", 0, 9.007199254740992e15))};
  }
  if (type == "close") {
    keys();
    return Close{};
  }
  std::string list;
  for (const auto& t : request_types()) list += (list.empty() ? "" : ", ") + t;
  bad("type", "unknown request type '" + utf8_prefix(type, 64) + "' (known: " + list + ")");
}

}  // namespace

Request parse_request(std::string_view text) {
  std::int64_t id = -1;
  DeprecationNotes notes;  // old names the request (a scene document in it too) used
  const auto error = [&](const std::string& field, const std::string& message) {
    RequestError e(id, field, message);
    e.deprecated = notes.notes;
    return e;
  };
  try {
    if (text.size() > kMaxMessageBytes)
      throw ProtocolError("message", "larger than " + std::to_string(kMaxMessageBytes) + " bytes");
    if (json_nesting(text) > kMaxNesting)
      throw ProtocolError("message", "nested deeper than " + std::to_string(kMaxNesting) + " arrays or objects");
    json j;
    try {
      j = json::parse(text.begin(), text.end());
    } catch (const json::parse_error& e) {
      // The position, not the JSON library's internal text (its byte is 1-based and one past
      // the end where the text stops short: "at byte 1 of 1" for "{").
      const std::size_t at = std::min<std::size_t>(e.byte, text.size());
      throw ProtocolError("message", "not valid JSON (at byte " + std::to_string(at) + " of " +
                                         std::to_string(text.size()) + ")");
    } catch (const json::out_of_range&) {
      throw ProtocolError("message", "not valid JSON (a number beyond a double's range)");
    }
    if (!j.is_object()) throw ProtocolError("message", "must be a JSON object");
    if (!j.contains("id")) throw ProtocolError("id", "required: an integer in [0, 2^53]");
    const json& jid = j["id"];
    if (!jid.is_number_integer() && !(jid.is_number_float() && jid.get<double>() == std::floor(jid.get<double>())))
      throw ProtocolError("id", "must be an integer in [0, 2^53]");
    constexpr std::int64_t kMaxId = std::int64_t(1) << 53;
    if (jid.is_number_unsigned() ? jid.get<std::uint64_t>() > std::uint64_t(kMaxId)
                                 : jid.is_number_integer() ? (jid.get<std::int64_t>() < 0 || jid.get<std::int64_t>() > kMaxId)
                                                           : !(jid.get<double>() >= 0 && jid.get<double>() <= double(kMaxId)))
      throw ProtocolError("id", "must be an integer in [0, 2^53]");  // compared as integers: 2^53 + 1 is out
    id = jid.is_number_integer() ? jid.get<std::int64_t>() : std::int64_t(jid.get<double>());
    if (!j.contains("type") || !j["type"].is_string()) throw ProtocolError("type", "required: a string");
    Request r;
    r.id = id;
    r.type = j["type"].get<std::string>();
    for (const RequestSpec& spec : request_specs())
      if (!spec.old_type.empty() && r.type == spec.old_type) {
        notes.notes.push_back("type " + r.type + " is deprecated: use " + spec.type);
        r.type = spec.type;
      }
    r.body = parse_body(r.type, j);
    r.deprecated = std::move(notes.notes);
    return r;
  } catch (const RequestError&) {
    throw;
  } catch (const ProtocolError& e) {
    throw error(e.field(), e.message());
  } catch (const std::exception& e) {
    throw error("message", e.what());
  }
}

json to_json(const Request& r) {
  json j = {{"id", r.id}, {"type", request_types()[r.body.index()]}};
  std::visit(
      [&](const auto& b) {
        using T = std::decay_t<decltype(b)>;
        if constexpr (std::is_same_v<T, Hello>) {
          j["version"] = b.version;
          if (!b.client.empty()) j["client"] = b.client;
          if (b.scene_events) j["scene_events"] = true;
        } else if constexpr (std::is_same_v<T, OpenVolume>) {
          j["name"] = b.name;
          if (!b.labels.empty()) j["labels"] = b.labels;
        } else if constexpr (std::is_same_v<T, SetCamera>) {
          j["camera"] = cutaway::to_json(b.camera);
        } else if constexpr (std::is_same_v<T, Orbit>) {
          j["azimuth"] = b.azimuth, j["elevation"] = b.elevation;
        } else if constexpr (std::is_same_v<T, Pan>) {
          j["dx"] = b.dx, j["dy"] = b.dy;
        } else if constexpr (std::is_same_v<T, Zoom>) {
          j["factor"] = b.factor;
        } else if constexpr (std::is_same_v<T, RenderStill>) {
          if (b.width) j["width"] = b.width, j["height"] = b.height;
          if (b.exports) j["format"] = b.png ? "png" : "jpeg";
        } else if constexpr (std::is_same_v<T, Pick>) {
          j["x"] = b.x, j["y"] = b.y;
        } else if constexpr (std::is_same_v<T, SearchPacs>) {
          j["level"] = b.level;
          for (const auto& [k, v] : {std::pair<const char*, const std::string*>{"patient_id", &b.patient_id},
                                     {"date", &b.date}, {"modality", &b.modality}, {"study", &b.study}})
            if (!v->empty()) j[k] = *v;
        } else if constexpr (std::is_same_v<T, SetTransferFunction>) {
          j["transfer_function"] = cutaway::to_json(b.transfer_function);
        } else if constexpr (std::is_same_v<T, SetWindow>) {
          j["width"] = b.width, j["level"] = b.level;
        } else if constexpr (std::is_same_v<T, SetCut>) {
          if (!b.cut) {
            j["cut"] = nullptr;
          } else {
            j["cut"] = cutaway::to_json(*b.cut);
          }
        } else if constexpr (std::is_same_v<T, SetParts>) {
          if (b.parts) j["parts"] = cutaway::to_json(*b.parts);
          if (b.context_opacity) j["context"] = {{"opacity", *b.context_opacity}};
          if (b.colors) j["colors"] = *b.colors;
        } else if constexpr (std::is_same_v<T, SetLayout>) {
          j["layout"] = layout_to_json(b.layout, b.select_label);
          if (b.animation_s) j["animation_s"] = *b.animation_s;
        } else if constexpr (std::is_same_v<T, SetQuality>) {
          if (b.interactive) j["interactive"] = cutaway::to_json(*b.interactive);
          if (b.still) j["still"] = cutaway::to_json(*b.still);
          if (b.idle_s) j["idle_s"] = *b.idle_s;
        } else if constexpr (std::is_same_v<T, SetSize>) {
          j["width"] = b.width, j["height"] = b.height, j["device_pixel_ratio"] = b.device_pixel_ratio;
        } else if constexpr (std::is_same_v<T, SetScene>) {
          j["scene"] = cutaway::to_json(b.document);
        } else if constexpr (std::is_same_v<T, AckFrame>) {
          j["frame"] = b.frame;
        }
      },
      r.body);
  return j;
}

std::string dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

int json_nesting(std::string_view text, int stop) {
  int depth = 0, deepest = 0;
  bool in_string = false, escaped = false;
  for (const char c : text) {
    if (in_string) {
      if (escaped) escaped = false;
      else if (c == '\\') escaped = true;
      else if (c == '"') in_string = false;
      continue;
    }
    if (c == '"') in_string = true;
    else if (c == '[' || c == '{') {
      if (++depth > deepest && (deepest = depth) > stop) return stop + 1;
    } else if (c == ']' || c == '}') --depth;
  }
  return deepest;
}

json ack(std::int64_t id, json result) { return {{"type", "ack"}, {"id", id}, {"result", std::move(result)}}; }

json error_reply(std::int64_t id, const std::string& field, const std::string& message, const std::string& code) {
  json j = {{"type", "error"}, {"code", code}, {"field", field}, {"message", message}};
  j["id"] = id >= 0 ? json(id) : json(nullptr);
  return j;
}

json error_reply(const RequestError& e) {
  json j = error_reply(e.id(), e.field(), e.message());
  if (!e.deprecated.empty()) j["deprecated"] = e.deprecated;
  return j;
}

json event(const std::string& name, json body) { return {{"type", "event"}, {"event", name}, {"body", std::move(body)}}; }

namespace {

template <class T>
void put(std::uint8_t* p, T v) {
  for (std::size_t i = 0; i < sizeof(T); ++i) p[i] = std::uint8_t(std::uint64_t(v) >> (8 * i));
}

template <class T>
T get(const std::uint8_t* p) {
  std::uint64_t v = 0;
  for (std::size_t i = 0; i < sizeof(T); ++i) v |= std::uint64_t(p[i]) << (8 * i);
  return T(v);
}

}  // namespace

// Byte layout (little-endian; PROTOCOL.md has the table): 0 magic u32, 4 version u16, 6 flags
// u16, 8 frame u64, 16 last_command i64, 24 received_us u64, then microseconds after receipt as
// u32: 32 render start, 36 render end, 40 encode end, 44 send; 48 width u16, 50 height u16,
// 52 JPEG quality u8, 53 resolution percent u8, 54-63 zero.
std::array<std::uint8_t, FrameHeader::kBytes> encode(const FrameHeader& h) {
  std::array<std::uint8_t, FrameHeader::kBytes> b{};
  put<std::uint32_t>(&b[0], FrameHeader::kMagic);
  put<std::uint16_t>(&b[4], h.version);
  put<std::uint16_t>(&b[6], h.flags);
  put<std::uint64_t>(&b[8], h.frame);
  put<std::uint64_t>(&b[16], std::uint64_t(h.last_command));
  // Times relative to receipt keep the header small: microseconds after received_us.
  put<std::uint64_t>(&b[24], h.received_us);
  // Past 2^32 - 1 us (71 minutes: a still long after the last command) the field holds
  // 0xFFFFFFFF, "too long ago", never a wrapped time.
  const auto after = [&](std::uint64_t t) {
    return std::uint32_t(std::min<std::uint64_t>(t - std::min(t, h.received_us), 0xFFFFFFFFu));
  };
  put<std::uint32_t>(&b[32], after(h.render_start_us));
  put<std::uint32_t>(&b[36], after(h.render_end_us));
  put<std::uint32_t>(&b[40], after(h.encode_end_us));
  put<std::uint32_t>(&b[44], after(h.send_us));
  put<std::uint16_t>(&b[48], h.width);
  put<std::uint16_t>(&b[50], h.height);
  b[52] = h.jpeg_quality;
  b[53] = h.resolution_percent;
  b[54] = h.pass;
  return b;
}

FrameHeader decode_frame_header(const std::uint8_t* data, std::size_t size) {
  if (size < FrameHeader::kBytes) throw ProtocolError("frame", "shorter than the 64-byte header");
  if (get<std::uint32_t>(data) != FrameHeader::kMagic) throw ProtocolError("frame.magic", "not a Cutaway frame");
  FrameHeader h;
  h.version = get<std::uint16_t>(data + 4);
  if (h.version != kProtocolVersion) throw ProtocolError("frame.version", "version " + std::to_string(h.version) + " is not 1");
  h.flags = get<std::uint16_t>(data + 6);
  h.frame = get<std::uint64_t>(data + 8);
  h.last_command = std::int64_t(get<std::uint64_t>(data + 16));
  h.received_us = get<std::uint64_t>(data + 24);
  h.render_start_us = h.received_us + get<std::uint32_t>(data + 32);
  h.render_end_us = h.received_us + get<std::uint32_t>(data + 36);
  h.encode_end_us = h.received_us + get<std::uint32_t>(data + 40);
  h.send_us = h.received_us + get<std::uint32_t>(data + 44);
  h.width = get<std::uint16_t>(data + 48);
  h.height = get<std::uint16_t>(data + 50);
  h.jpeg_quality = data[52];
  h.resolution_percent = data[53];
  h.pass = data[54];
  return h;
}

}  // namespace cutaway::api
