// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The WebSocket API's messages (protocol/PROTOCOL.md): requests as typed, range-checked values,
// replies, and the binary frame header. The server and the C++ client (protocol/client/client.hpp,
// which sends what to_json makes of a typed Request) both use this library; it knows nothing of
// sockets.

#include <array>
#include <cstdint>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "protocol/scene_json.hpp"

namespace cutaway::api {

inline constexpr int kProtocolVersion = 1;
inline constexpr std::size_t kMaxMessageBytes = 1 << 20;  // a text message larger than this is refused
// Arrays and objects nested deeper than this are refused before the message is parsed (the
// deepest valid request, a set_scene's per-part transfer function, nests 7 deep).
inline constexpr int kMaxNesting = 32;
// The largest side of an image a client may ask for, pixels: a view (`size`, times its device
// pixel ratio), an export (`render_still`), a `set_scene` document's size. Scene documents themselves
// allow kMaxImageSide (kernels/core/scene.hpp) for the tools that render them locally.
inline constexpr int kMaxViewSide = 8192;

struct Hello {
  int version = kProtocolVersion;
  std::string client;  // free text, for logs (never a patient identifier)
  bool scene_events = false;  // push a `scene` event after changes (Session::scene_event)
};
struct ListVolumes {};
struct OpenVolume {
  std::string name;    // a file inside the data directory, or phantom:N
  std::string labels;  // optional label map inside the data directory
};
// Absolute camera, as in a scene document (orbit or position/focal point).
struct SetCamera {
  CameraSpec camera;
};
// Relative moves of the current camera: degrees, fractions of the view, a factor.
struct Orbit {
  double azimuth = 0, elevation = 0;
};
struct Pan {
  double dx = 0, dy = 0;  // in view heights; +x right, +y up
};
struct Zoom {
  double factor = 1;  // > 1 moves closer (perspective) or magnifies (orthographic)
};
struct SetTransferFunction {
  TransferFunctionSpec transfer_function;  // a preset with overrides, or a full definition
};
struct SetWindow {
  double width = 400, level = 40;
};
struct SetCut {
  std::optional<CutSpec> cut;  // none: back to the whole volume
};
struct SetParts {
  std::optional<std::vector<PartLookEdit>> parts;  // looks of the cut's parts, by index or label
  std::optional<double> context_opacity;
  // "table": every part takes its labels' colour from the label table (a palette colour where
  // the table gives none, or for parts without labels); "none": every part its table's colours.
  // Applied before `parts`.
  std::optional<std::string> colors;
};
struct SetLayout {
  ExplodeSpec layout;
  int select_label = -1;
  std::optional<double> animation_s;
};
struct SetQuality {
  std::optional<Quality> interactive, still;
  std::optional<double> idle_s;  // input-free time before the still frame
};
struct SetSize {
  int width = 512, height = 512;
  double device_pixel_ratio = 1;
};
// `render_still`: the still frame now; with a size or format "png", an export instead: one frame of the
// scene as it is, at the still quality, at that size (the view's without one), sent once.
struct RenderStill {
  bool exports = false;       // a size or a format was given
  int width = 0, height = 0;  // 0: the view's size (times its device pixel ratio)
  bool png = false;
};
struct GetScene {};
struct SetScene {
  SceneDocument document;
};
struct AckFrame {
  std::uint64_t frame = 0;
};
struct Close {};
// The part under a point of the view (fractions of its width and height from the top left).
struct Pick {
  double x = 0.5, y = 0.5;
};

// A PACS search: studies (by patient ID, date or range, modality) or the series of a study.
struct SearchPacs {
  std::string level = "studies";  // studies | series
  std::string patient_id, date, modality, study;
};

using Body = std::variant<Hello, ListVolumes, OpenVolume, SetCamera, Orbit, Pan, Zoom, SetTransferFunction, SetWindow,
                          SetCut, SetParts, SetLayout, SetQuality, SetSize, RenderStill, GetScene, SetScene, AckFrame,
                          Close, Pick, SearchPacs>;

struct Request {
  std::int64_t id = 0;
  std::string type;
  Body body;
  // Old spellings the request used ("idle is deprecated: use idle_s"), for its ack.
  std::vector<std::string> deprecated;
};

// Every request type's name, in the order of Body's alternatives.
const std::vector<std::string>& request_types();

// The protocol's request registry: each type's fields (besides `id` and `type`) and which of
// them are required. The parser takes its allowed fields from here, and a test holds
// PROTOCOL.md's table, the JSON Schema and the Python client's list of read-only types to it
// (Messages.TheDocumentAndTheSchemaMatchTheRegistry, Messages.ThePythonClientsReadOnlyTypesAreTheRegistrys).
//
// Names (docs/ARCHITECTURE.md, "Names and units"): a request that sets one piece of the scene is
// named by that piece, as the scene document names it (camera, cut, quality; C++ Set<Piece>);
// every other request is a verb phrase, verb first (open_volume, get_scene, render_still; C++ the
// same words), but for the handshake, hello.
struct RequestSpec {
  std::string type;
  std::vector<std::string> fields, required;
  // Old spellings still accepted, each with the field it is now (the reply's `deprecated` says so).
  std::vector<std::pair<std::string, std::string>> renamed = {};
  // Changes nothing a restore must bring back (a client moving its session need not resend it).
  bool read_only = false;
  // The type's old name, still accepted with a note ("" for none).
  std::string old_type = {};
};
const std::vector<RequestSpec>& request_specs();  // in request_types() order

// A request that could not be parsed: the id when one was readable (else -1), the field at
// fault, and what is wrong (with the allowed range).
class RequestError : public ProtocolError {
 public:
  RequestError(std::int64_t id, const std::string& field, const std::string& what)
      : ProtocolError(field, what), id_(id) {}
  std::int64_t id() const { return id_; }
  // Old names the request used before the error (a type's, a field's): its reply says them too.
  std::vector<std::string> deprecated;

 private:
  std::int64_t id_;
};

// Parses one text message into typed values, once: nothing of a request is read from JSON
// again (what needs the volume, a preset's range or an orbit's framing, is resolved when the
// session applies it, kernels/parts/scene_document.hpp). Throws RequestError (never anything else) for malformed JSON, a
// message over kMaxMessageBytes, an unknown type or field, a wrong type or a value out of range.
Request parse_request(std::string_view text);
nlohmann::json to_json(const Request& r);

// Replies (text messages).
// A reply or event as its text: always valid UTF-8, whatever bytes its strings hold (a byte
// that is not UTF-8 becomes U+FFFD). Every text message the server sends goes through it.
std::string dump(const nlohmann::json& j);
// The depth of the deepest array or object in a JSON text (brackets inside strings ignored),
// counted only up to `stop` (a deeper text returns stop + 1 without reading further).
int json_nesting(std::string_view text, int stop = kMaxNesting);
nlohmann::json ack(std::int64_t id, nlohmann::json result = nlohmann::json::object());
nlohmann::json error_reply(std::int64_t id, const std::string& field, const std::string& message,
                           const std::string& code = "invalid");
// The reply to a request that did not parse, with the old names it used (`deprecated`).
nlohmann::json error_reply(const RequestError& e);
nlohmann::json event(const std::string& name, nlohmann::json body);

// The binary frame message: this header (little-endian, 64 bytes), then the JPEG.
struct FrameHeader {
  static constexpr std::uint32_t kMagic = 0x46574143;  // "CAWF" as bytes C A W F
  static constexpr std::size_t kBytes = 64;
  // The flag bits (PROTOCOL.md, byte 6).
  static constexpr std::uint16_t kStill = 1;     // full quality (the still, its refinements, exports)
  static constexpr std::uint16_t kApplied = 2;   // every command up to last_command is applied
  static constexpr std::uint16_t kExport = 4;    // `render_still` with a size or format: not the view's frame
  static constexpr std::uint16_t kPng = 8;       // its payload is a PNG, not a JPEG
  static constexpr std::uint16_t kPreview = 16;  // a preview of a slow still (the standard preset)
  static constexpr std::uint16_t kRefined = 32;  // a progressive still's refinement (`pass` passes)
  std::uint16_t version = kProtocolVersion;
  std::uint16_t flags = 0;  // of the bits above
  std::uint64_t frame = 0;  // 1, 2, 3, ... per session, never repeated or reordered
  std::int64_t last_command = -1;  // id of the last request the frame reflects, -1 for none
  // Server clock (microseconds, steady): the last command's receipt, render start and end,
  // encode end, send. On the wire the last four are offsets from receipt (u32, 71 minutes).
  std::uint64_t received_us = 0, render_start_us = 0, render_end_us = 0, encode_end_us = 0, send_us = 0;
  std::uint16_t width = 0, height = 0;  // of the JPEG
  std::uint8_t jpeg_quality = 0;
  std::uint8_t resolution_percent = 0;  // the quality's resolution scale, in percent
  std::uint8_t pass = 0;  // a still's passes averaged in this frame: 1 for the still, 2..64 refined; else 0
};

std::array<std::uint8_t, FrameHeader::kBytes> encode(const FrameHeader& h);
// Throws ProtocolError for a short buffer, a wrong magic or version.
FrameHeader decode_frame_header(const std::uint8_t* data, std::size_t size);

}  // namespace cutaway::api
