// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The API's messages: every request type round-trips; bad input gives a RequestError naming
// the field (and the id when readable), never anything else; the frame header's bytes.

#include <gtest/gtest.h>
#include <algorithm>
#include <map>
#include <set>
#include <fstream>

#include "protocol/messages.hpp"

namespace cutaway::api {
namespace {

using nlohmann::json;

// One valid example of every request type (the ones PROTOCOL.md shows).
std::vector<json> examples() {
  return {
      {{"id", 1}, {"type", "hello"}, {"version", 1}, {"client", "viewer 1.0"}, {"scene_events", true}},
      {{"id", 2}, {"type", "list_volumes"}},
      {{"id", 3}, {"type", "open_volume"}, {"name", "ch2.nii.gz"}, {"labels", "aal.nii.gz"}},
      {{"id", 4}, {"type", "camera"}, {"camera", {{"orbit", {{"azimuth", 30}, {"elevation", 10}}}}}},
      {{"id", 5}, {"type", "orbit"}, {"azimuth", 5.0}, {"elevation", -2.5}},
      {{"id", 6}, {"type", "pan"}, {"dx", 0.1}, {"dy", 0.0}},
      {{"id", 7}, {"type", "zoom"}, {"factor", 1.25}},
      {{"id", 8}, {"type", "transfer_function"}, {"transfer_function", {{"preset", "CT-Bone"}}}},
      {{"id", 9}, {"type", "window"}, {"width", 400.0}, {"level", 40.0}},
      {{"id", 10}, {"type", "cut"}, {"cut", {{"slabs", {{"axis", "z"}, {"count", 4}}}}}},
      {{"id", 11}, {"type", "parts"}, {"parts", {{{"part", 1}, {"visible", false}}}}, {"context", {{"opacity", 0.1}}}},
      {{"id", 12}, {"type", "layout"}, {"layout", {{"distance", 0.5}, {"view", 0.0}, {"spacing", 1.0}, {"return", 1.0}, {"progress", 1.0}, {"select", {{"part", 2}}}}}, {"animation_s", 0.4}},
      {{"id", 13}, {"type", "quality"}, {"interactive", {{"preset", "interactive"}}}, {"idle_s", 0.3}},
      {{"id", 14}, {"type", "size"}, {"width", 1024}, {"height", 768}, {"device_pixel_ratio", 2.0}},
      {{"id", 15}, {"type", "render_still"}},
      {{"id", 16}, {"type", "get_scene"}},
      {{"id", 17}, {"type", "set_scene"}, {"scene", {{"volume", "phantom:64"}}}},
      {{"id", 18}, {"type", "ack_frame"}, {"frame", 41}},
      {{"id", 19}, {"type", "close"}},
      {{"id", 20}, {"type", "pick"}, {"x", 0.25}, {"y", 0.5}},
      {{"id", 21}, {"type", "search_pacs"}, {"level", "series"}, {"study", "1.2.840.1"}},
  };
}

// Every request shown in PROTOCOL.md parses and round-trips; every reply there is JSON; every
// request type has an example.
TEST(Messages, EveryProtocolMdExampleRoundTrips) {
  std::ifstream in(std::string(CUTAWAY_SOURCE_DIR) + "/protocol/PROTOCOL.md");
  ASSERT_TRUE(in) << "protocol/PROTOCOL.md";
  std::string line;
  bool in_json = false;
  std::set<std::string> types;
  int requests = 0;
  while (std::getline(in, line)) {
    if (line.rfind("```", 0) == 0) {
      in_json = line == "```json";
      continue;
    }
    if (!in_json || line.empty() || line[0] != '{') continue;
    const json j = json::parse(line);
    const std::string type = j["type"];
    if (type == "ack" || type == "error" || type == "event") continue;
    const Request r = parse_request(line);
    EXPECT_EQ(to_json(parse_request(to_json(r).dump())), to_json(r)) << line;
    types.insert(type);
    ++requests;
  }
  EXPECT_GE(requests, int(request_types().size()));
  for (const std::string& t : request_types()) EXPECT_TRUE(types.count(t)) << "no PROTOCOL.md example of " << t;
}

// Issue 20: the document, the schema and the code cannot drift. The registry (request_specs) is
// what the parser allows; PROTOCOL.md's table names every field of every type, the schema's
// req_TYPE has exactly those properties and required ones, and the parser requires what the
// registry says (a missing required field is "required"; a missing optional one is not).
TEST(Messages, TheDocumentAndTheSchemaMatchTheRegistry) {
  std::ifstream sin(std::string(CUTAWAY_SOURCE_DIR) + "/protocol/cutaway-protocol.schema.json");
  ASSERT_TRUE(sin);
  const json schema = json::parse(sin);
  std::ifstream din(std::string(CUTAWAY_SOURCE_DIR) + "/protocol/PROTOCOL.md");
  std::map<std::string, std::string> rows;  // type -> its table row's fields cell
  for (std::string line; std::getline(din, line);) {
    if (line.rfind("| `", 0) != 0) continue;
    const std::size_t e = line.find("` |");
    const std::size_t cell = line.find(" | ", e + 1);
    if (e == std::string::npos || cell == std::string::npos) continue;
    const std::size_t end = line.find(" | ", cell + 3);
    rows[line.substr(3, e - 3)] = line.substr(cell + 3, end == std::string::npos ? std::string::npos : end - cell - 3);
  }
  std::set<std::string> schema_types;
  for (const auto& [k, v] : schema["$defs"].items())
    if (k.rfind("req_", 0) == 0) schema_types.insert(k.substr(4));
  const auto ex = examples();
  ASSERT_EQ(ex.size(), request_specs().size());
  for (std::size_t i = 0; i < request_specs().size(); ++i) {
    const RequestSpec& spec = request_specs()[i];
    SCOPED_TRACE(spec.type);
    EXPECT_EQ(request_types()[i], spec.type);
    ASSERT_TRUE(schema_types.count(spec.type)) << "no req_" << spec.type << " in the schema";
    schema_types.erase(spec.type);
    const json& def = schema["$defs"]["req_" + spec.type];
    std::set<std::string> props, required;
    for (const auto& [k, v] : def["properties"].items())
      if (k != "id" && k != "type") props.insert(k);
    for (const auto& k : def.value("required", json::array()))
      if (k != "id" && k != "type") required.insert(k.get<std::string>());
    // The schema lists the old spellings too, marked deprecated.
    std::set<std::string> want(spec.fields.begin(), spec.fields.end());
    for (const auto& [old_name, name] : spec.renamed) {
      want.insert(old_name);
      EXPECT_TRUE(def["properties"][old_name].value("deprecated", false)) << old_name << " is not marked deprecated";
      EXPECT_NE(std::find(spec.fields.begin(), spec.fields.end(), name), spec.fields.end()) << old_name << " -> " << name;
    }
    EXPECT_EQ(props, want) << "the schema's properties";
    EXPECT_EQ(required, std::set<std::string>(spec.required.begin(), spec.required.end())) << "the schema's required";
    ASSERT_TRUE(rows.count(spec.type)) << "no PROTOCOL.md table row";
    for (const std::string& f : spec.fields)
      EXPECT_NE(rows[spec.type].find("`" + f + "`"), std::string::npos) << "PROTOCOL.md's row does not name " << f;
    // The parser requires exactly the registry's required fields.
    json full = ex[i];
    for (const std::string& f : spec.fields) {
      json without = full;
      without.erase(f);
      const bool needed = std::count(spec.required.begin(), spec.required.end(), f) > 0;
      try {
        (void)parse_request(without.dump());
        EXPECT_FALSE(needed) << f << " is required but a request without it parsed";
      } catch (const RequestError& e) {
        EXPECT_EQ(e.message() == "required", needed) << f << ": " << e.field() << " " << e.message();
      }
    }
  }
  EXPECT_TRUE(schema_types.empty()) << "schema types the code does not know: " << *schema_types.begin();
}

TEST(Messages, EveryTypeParsesAndRoundTrips) {
  const auto ex = examples();
  ASSERT_EQ(ex.size(), request_types().size());
  for (std::size_t i = 0; i < ex.size(); ++i) {
    const Request r = parse_request(ex[i].dump());
    EXPECT_EQ(r.id, ex[i]["id"].get<std::int64_t>());
    EXPECT_EQ(r.body.index(), i) << ex[i].dump();
    const json back = to_json(r);
    const Request again = parse_request(back.dump());
    EXPECT_EQ(to_json(again), back) << ex[i].dump();
    // A C++ client sends what it built (to_json): no field the example gives is dropped (the
    // hello's scene_events once was, so a typed client could not ask for scene events).
    for (const auto& [key, value] : ex[i].items()) EXPECT_TRUE(back.contains(key)) << key << " dropped from " << ex[i].dump();
  }
  const Request s = parse_request(ex[13].dump());
  EXPECT_EQ(std::get<SetSize>(s.body).width, 1024);
  EXPECT_DOUBLE_EQ(std::get<SetLayout>(parse_request(ex[11].dump()).body).layout.k.progress, 1.0);
}

// Bodies that need the volume to resolve (a preset's range, an orbit's framing, a part's label)
// arrive typed, and go out as what they were.
TEST(Messages, SceneBodiesArriveTyped) {
  const Request c = parse_request(R"({"id":1,"type":"camera","camera":{"orbit":{"azimuth":30},"fov_y":20}})");
  const SetCamera& cam = std::get<SetCamera>(c.body);
  ASSERT_TRUE(cam.camera.orbit);
  EXPECT_EQ(cam.camera.orbit->azimuth, 30);
  EXPECT_EQ(cam.camera.orbit->elevation, 0);
  EXPECT_EQ(cam.camera.fov_y_deg, 20);
  EXPECT_EQ(c.deprecated, std::vector<std::string>{"camera.fov_y is deprecated: use fov_y_deg"});
  EXPECT_EQ(to_json(c)["camera"]["fov_y_deg"], 20);

  const Request t = parse_request(
      R"({"id":2,"type":"transfer_function","transfer_function":{"preset":"CT-Bone","window":null,"material":{"specular":0.5}}})");
  const TransferFunctionSpec& tf = std::get<SetTransferFunction>(t.body).transfer_function;
  EXPECT_EQ(tf.preset, "CT-Bone");
  ASSERT_TRUE(tf.window);
  EXPECT_FALSE(*tf.window);  // given as none: the preset's window is cleared
  EXPECT_EQ(tf.specular, 0.5);
  EXPECT_FALSE(tf.ambient);
  EXPECT_FALSE(tf.opacity);
  EXPECT_EQ(to_json(t)["transfer_function"],
            json::parse(R"({"preset":"CT-Bone","window":null,"material":{"specular":0.5}})"));

  const Request p = parse_request(R"({"id":3,"type":"parts","parts":[{"label":5,"color":null},{"part":2,"opacity":0.5}]})");
  const auto& looks = *std::get<SetParts>(p.body).parts;
  ASSERT_EQ(looks.size(), 2u);
  EXPECT_EQ(looks[0].label, 5);
  EXPECT_EQ(looks[0].part, -1);
  ASSERT_TRUE(looks[0].look.color);
  EXPECT_FALSE(*looks[0].look.color);  // null: back to the table's colour
  EXPECT_EQ(looks[1].part, 2);
  EXPECT_EQ(looks[1].look.opacity, 0.5);
  EXPECT_FALSE(looks[1].look.visible);
  EXPECT_EQ(to_json(p)["parts"], json::parse(R"([{"label":5,"color":null},{"part":2,"opacity":0.5}])"));
  EXPECT_FALSE(std::get<SetParts>(parse_request(R"({"id":4,"type":"parts","colors":"table"})").body).parts);

  // A scene document's parts are the looks of its cut's parts, or explicit parts without one.
  const Request cut = parse_request(R"({"id":5,"type":"set_scene","scene":{"cut":{"labels":true},"parts":[{"label":3,"visible":false}]}})");
  const SceneDocument& d = std::get<SetScene>(cut.body).document;
  EXPECT_TRUE(d.parts.empty());
  ASSERT_EQ(d.looks.size(), 1u);
  EXPECT_EQ(d.looks[0].label, 3);
  EXPECT_EQ(d.transfer_function.preset, "CT-Bone");  // the document's default
  const Request own = parse_request(R"({"id":6,"type":"set_scene","scene":{"parts":[{"name":"a","offset":[1,2,3]}]}})");
  const SceneDocument& e = std::get<SetScene>(own.body).document;
  ASSERT_EQ(e.parts.size(), 1u);
  EXPECT_EQ(e.parts[0].geometry.name, "a");
  EXPECT_EQ(e.parts[0].geometry.offset.z, 3);
  EXPECT_TRUE(e.looks.empty());
}

struct Bad {
  std::string text;
  std::int64_t id;
  std::string field;
};

// Issue 24's vocabulary for request names (messages.hpp, RequestSpec): a request named by a noun
// sets that piece of the scene, as the scene document names it; every other one is a verb phrase,
// verb first; hello is the handshake.
TEST(Messages, RequestNamesAreScenePiecesOrVerbPhrases) {
  std::ifstream sin(std::string(CUTAWAY_SOURCE_DIR) + "/protocol/cutaway-protocol.schema.json");
  ASSERT_TRUE(sin);
  const json schema = json::parse(sin);
  // The scene document's pieces, and the transfer function's (its window).
  const json doc = schema["$defs"]["scene"]["properties"];
  ASSERT_TRUE(doc.contains("camera") && doc.contains("transfer_function"));
  const std::set<std::string> verbs = {"list", "open", "orbit", "pan", "zoom", "render", "get", "set",
                                       "ack",  "close", "pick", "search"};
  for (const RequestSpec& spec : request_specs()) {
    SCOPED_TRACE(spec.type);
    if (spec.type == "hello") continue;
    const bool piece = doc.contains(spec.type) || schema["$defs"]["transfer_function"]["properties"].contains(spec.type);
    const std::string first = spec.type.substr(0, spec.type.find('_'));
    EXPECT_TRUE(piece != bool(verbs.count(first))) << "neither a piece of the scene document nor a verb phrase, or both";
    // A piece's request changes the scene; what a restore need not resend is a verb's.
    if (piece) EXPECT_FALSE(spec.read_only);
  }
}

// The renamed types (still, frame_ack, pacs_search) parse as the new ones, with a note.
TEST(Messages, OldTypeNamesStillParseWithANote) {
  const struct {
    const char* text;
    const char* type;
    const char* note;
  } cases[] = {
      {R"({"id":1,"type":"still","format":"png"})", "render_still", "type still is deprecated: use render_still"},
      {R"({"id":2,"type":"frame_ack","frame":3})", "ack_frame", "type frame_ack is deprecated: use ack_frame"},
      {R"({"id":3,"type":"pacs_search","level":"series","study":"1.2"})", "search_pacs",
       "type pacs_search is deprecated: use search_pacs"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.text);
    const Request r = parse_request(c.text);
    EXPECT_EQ(r.type, c.type);
    EXPECT_EQ(request_types()[r.body.index()], c.type);
    EXPECT_EQ(r.deprecated, std::vector<std::string>{c.note});
    EXPECT_EQ(to_json(r)["type"], c.type);
  }
  EXPECT_TRUE(std::get<RenderStill>(parse_request(cases[0].text).body).png);
  EXPECT_EQ(std::get<AckFrame>(parse_request(cases[1].text).body).frame, 3u);
  EXPECT_EQ(std::get<SearchPacs>(parse_request(cases[2].text).body).study, "1.2");
  EXPECT_TRUE(parse_request(R"({"id":4,"type":"render_still"})").deprecated.empty());
  // An old name's body is checked as the new one's.
  try {
    (void)parse_request(R"({"id":5,"type":"frame_ack"})");
    ADD_FAILURE() << "a frame_ack without its frame parsed";
  } catch (const RequestError& e) {
    EXPECT_EQ(e.field(), "frame");
    EXPECT_EQ(e.id(), 5);
  }
}

// The Python client's list of read-only types (not resent when it restores a moved session) is
// the registry's.
TEST(Messages, ThePythonClientsReadOnlyTypesAreTheRegistrys) {
  std::ifstream in(std::string(CUTAWAY_SOURCE_DIR) + "/protocol/python/cutaway_client/__init__.py");
  ASSERT_TRUE(in);
  std::string line, tuple;
  while (std::getline(in, line))
    if (line.find("_READ_ONLY = (") != std::string::npos) tuple = line.substr(line.find('(') + 1);
  ASSERT_FALSE(tuple.empty()) << "no _READ_ONLY in the Python client";
  std::set<std::string> python, registry;
  for (std::size_t a = tuple.find('"'); a != std::string::npos; a = tuple.find('"', tuple.find('"', a + 1) + 1))
    python.insert(tuple.substr(a + 1, tuple.find('"', a + 1) - a - 1));
  for (const RequestSpec& spec : request_specs())
    if (spec.read_only) registry.insert(spec.type);
  EXPECT_EQ(python, registry);
}

TEST(Messages, BadInputNamesTheFieldAndKeepsTheId) {
  // JSON has no NaN or Inf; "1e400" overflows the parser and is refused as not JSON.
  const std::vector<Bad> cases = {
      {"{", -1, "message"},
      {"[1,2]", -1, "message"},
      {"\"text\"", -1, "message"},
      {R"({"type":"hello","version":1})", -1, "id"},
      {R"({"id":7,"type":"search_pacs","level":"series"})", 7, "study"},
      {R"({"id":7,"type":"search_pacs","level":"patients"})", 7, "level"},
      {R"({"id":7,"type":"search_pacs","study":"1.2/../x"})", 7, "study"},
      {R"({"id":7,"type":"search_pacs","date":"yesterday"})", 7, "date"},
      {R"({"id":-4,"type":"hello","version":1})", -1, "id"},
      {R"({"id":1.5,"type":"hello","version":1})", -1, "id"},
      {R"({"id":"7","type":"hello","version":1})", -1, "id"},
      {R"({"id":7})", 7, "type"},
      {R"({"id":7,"type":"explode_everything"})", 7, "type"},
      {R"({"id":7,"type":"hello"})", 7, "version"},
      {R"({"id":7,"type":"hello","version":1,"extra":true})", 7, "extra"},
      {R"({"id":7,"type":"zoom","factor":"2"})", 7, "factor"},
      {R"({"id":7,"type":"zoom","factor":1e308})", 7, "factor"},
      {R"({"id":7,"type":"zoom","factor":0})", 7, "factor"},
      {R"({"id":7,"type":"orbit","azimuth":1e400})", -1, "message"},  // not JSON (overflow)
      {R"({"id":7,"type":"size","width":100000,"height":10})", 7, "width"},
      {R"({"id":7,"type":"size","width":5000,"height":10,"device_pixel_ratio":4})", 7, "device_pixel_ratio"},
      {R"({"id":7,"type":"cut","cut":{"slabs":{"axis":"q","count":2}}})", 7, "cut.slabs.axis"},
      {R"({"id":7,"type":"layout","layout":{"progress":3}})", 7, "layout.progress"},
      {R"({"id":7,"type":"layout","layout":{"factor":3}})", 7, "layout.factor"},  // the old name's path
      {R"({"id":7,"type":"layout","layout":{"explode":1,"distance":1}})", 7, "layout.explode"},
      {R"({"id":7,"type":"quality","still":{"step_voxels":-1}})", 7, "still.step_voxels"},
      {R"({"id":7,"type":"set_scene","scene":{"size":[0,1]}})", 7, "scene.size[0]"},
      {R"({"id":7,"type":"open_volume","name":""})", 7, "name"},
      {R"({"id":7,"type":"ack_frame","frame":-1})", 7, "frame"},
      // Camera, transfer-function and part-look bodies are parsed whole here, not when applied.
      {R"({"id":7,"type":"camera","camera":{"orbit":{"elevation":120}}})", 7, "camera.orbit.elevation"},
      {R"({"id":7,"type":"camera","camera":{"position":[0,0,1]}})", 7, "camera"},
      {R"({"id":7,"type":"camera","camera":[1,2]})", 7, "camera"},
      {R"({"id":7,"type":"transfer_function","transfer_function":{"preset":"CT-Nothing"}})", 7, "transfer_function.preset"},
      {R"({"id":7,"type":"transfer_function","transfer_function":{"opacity":[[1,0.5],[0,1]],"color":[[0,1,1,1]]}})", 7,
       "transfer_function.opacity[1]"},
      {R"({"id":7,"type":"parts","parts":[{"part":0,"opacity":11}]})", 7, "parts[0].opacity"},
      {R"({"id":7,"type":"parts","parts":[{"label":0,"visible":false}]})", 7, "parts[0].label"},
      {R"({"id":7,"type":"parts","parts":[{"visible":false}]})", 7, "parts[0]"},
      {R"({"id":7,"type":"parts","parts":[{"part":1,"transfer_function":{"mode":"xray","preset":"CT-Bone"}}]})", 7,
       "parts[0].transfer_function.mode"},
      {R"({"id":7,"type":"set_scene","scene":{"camera":{"orbit":{"azimuth":"east"}}}})", 7, "scene.camera.orbit.azimuth"},
      {R"({"id":7,"type":"set_scene","scene":{"cut":{"labels":true},"parts":[{"name":"a"}]}})", 7, "scene.parts[0].name"},
  };
  for (const Bad& c : cases) {
    try {
      parse_request(c.text);
      ADD_FAILURE() << "accepted: " << c.text;
    } catch (const RequestError& e) {
      EXPECT_EQ(e.id(), c.id) << c.text;
      EXPECT_EQ(e.field(), c.field) << c.text << ": " << e.what();
    } catch (...) {
      ADD_FAILURE() << "not a RequestError: " << c.text;
    }
  }
  // Oversize messages are refused before parsing.
  const std::string big(kMaxMessageBytes + 1, ' ');
  EXPECT_THROW(parse_request(big), RequestError);
  // Binary garbage is not JSON.
  const std::string bin("\x00\xff\xfe{", 4);
  EXPECT_THROW(parse_request(bin), RequestError);
}

TEST(Messages, RepliesCarryIdFieldAndMessage) {
  const json e = error_reply(7, "factor", "must be in [0.001, 1000]");
  EXPECT_EQ(e["type"], "error");
  EXPECT_EQ(e["id"], 7);
  EXPECT_EQ(e["field"], "factor");
  EXPECT_TRUE(error_reply(-1, "message", "x")["id"].is_null());
  EXPECT_EQ(ack(3)["type"], "ack");
  EXPECT_EQ(event("progress", {{"fraction", 0.5}})["event"], "progress");
}

TEST(Messages, FrameHeaderBytes) {
  FrameHeader h;
  h.flags = 3;
  h.frame = 0x0102030405060708ull;
  h.last_command = 42;
  h.received_us = 1000000;
  h.render_start_us = 1000100;
  h.render_end_us = 1000600;
  h.encode_end_us = 1000750;
  h.send_us = 1000800;
  h.width = 1024;
  h.height = 768;
  h.jpeg_quality = 85;
  h.resolution_percent = 50;
  const auto b = encode(h);
  // Little-endian, at the documented offsets.
  EXPECT_EQ(b[0], 'C');
  EXPECT_EQ(b[1], 'A');
  EXPECT_EQ(b[2], 'W');
  EXPECT_EQ(b[3], 'F');
  EXPECT_EQ(b[8], 0x08);
  EXPECT_EQ(b[15], 0x01);
  EXPECT_EQ(b[16], 42);
  EXPECT_EQ(b[32], 100);  // render start, microseconds after receipt
  EXPECT_EQ(b[48] | (b[49] << 8), 1024);
  EXPECT_EQ(b[52], 85);
  const FrameHeader d = decode_frame_header(b.data(), b.size());
  EXPECT_EQ(d.frame, h.frame);
  EXPECT_EQ(d.last_command, 42);
  EXPECT_EQ(d.send_us, h.send_us);
  EXPECT_EQ(d.encode_end_us, h.encode_end_us);
  EXPECT_EQ(d.height, 768);
  EXPECT_EQ(d.flags, 3);
  FrameHeader none;
  EXPECT_EQ(decode_frame_header(encode(none).data(), 64).last_command, -1);
  EXPECT_THROW(decode_frame_header(b.data(), 63), ProtocolError);
  auto wrong = b;
  wrong[0] = 'X';
  EXPECT_THROW(decode_frame_header(wrong.data(), 64), ProtocolError);
}

// A number past a double is refused as invalid JSON in the protocol's words, not the JSON
// library's ("[json.exception.out_of_range.406] number overflow ...").
TEST(Messages, AParseErrorNamesAByteOfTheMessage) {
  for (const auto& [text, want] : {std::pair<std::string, std::string>{"{", "not valid JSON (at byte 1 of 1)"},
                                   {R"({"id": 1,)", "not valid JSON (at byte 9 of 9)"},
                                   {R"({"id": x})", "not valid JSON (at byte 8 of 9)"}}) {
    try {
      (void)parse_request(text);
      FAIL() << "accepted " << text;
    } catch (const RequestError& e) {
      EXPECT_EQ(std::string(e.message()), want) << text;
    }
  }
}

TEST(Messages, ANumberBeyondADoubleIsInvalidJsonInOurWords) {
  try {
    (void)parse_request(R"({"id": 1, "type": "zoom", "factor": 1e999})");
    FAIL() << "accepted 1e999";
  } catch (const RequestError& e) {
    EXPECT_EQ(e.field(), "message");
    EXPECT_EQ(std::string(e.message()), "not valid JSON (a number beyond a double's range)");
  }
}

}  // namespace
}  // namespace cutaway::api
