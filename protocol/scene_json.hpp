// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The JSON forms of transfer functions, cameras, quality and whole scene documents
// (protocol/TRANSFER_FUNCTION.md and protocol/SCENE.md). Every parser validates and throws
// ProtocolError naming the field ("transfer_function.opacity[2]") and the allowed range.

#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "kernels/core/error.hpp"
#include "kernels/core/scene.hpp"
#include "kernels/parts/exploded.hpp"

namespace cutaway {

class ProtocolError : public InvalidArgument {
 public:
  ProtocolError(const std::string& field, const std::string& what)
      : InvalidArgument(field + ": " + what), field_(field), message_(what) {}
  const std::string& field() const { return field_; }
  const std::string& message() const { return message_; }  // what() without the field

 private:
  std::string field_, message_;
};

// {"preset": NAME, ...overrides} or a full {"opacity": [[v, a], ...], "color": [[v, r, g, b], ...]}.
// vmin/vmax: the volume's value range (MIP and MinIP presets span it).
TransferFunction transfer_function_from_json(const nlohmann::json& j, double vmin, double vmax,
                                             const std::string& field = "transfer_function");
nlohmann::json to_json(const TransferFunction& tf);

// Either explicit {"position", "focal_point", "view_up", ...} or {"orbit": {"azimuth", "elevation"}}
// (framed on the volume's geometry for the given aspect).
Camera camera_from_json(const nlohmann::json& j, const VolumeGeometry& g, double aspect,
                        const std::string& field = "camera");
nlohmann::json to_json(const Camera& c);

// {"preset": "standard", "step_voxels": 0.5, "resolution_scale": 1, "shading": false, "jitter": false,
//  "interpolation": "hardware"|"software", "termination": 0.996, "empty_space_skipping": true,
//  "lut_size": 2048, "classification": "post"|"pre-integrated"|"auto"}; every key optional.
Quality quality_from_json(const nlohmann::json& j, const std::string& field = "quality");
nlohmann::json to_json(const Quality& q);

// A whole scene document as saved and restored. The volume is named, not embedded: a file path or
// "phantom:N" (N^3, 8 <= N <= 1024).
struct SceneDocument {
  std::string volume = "phantom:256";
  nlohmann::json transfer_function;  // parsed once the volume's range is known
  nlohmann::json camera;
  Quality quality;
  int width = 512, height = 512;
  bool has_size = false, has_quality = false;  // given by the document (a session keeps its own otherwise)
  Vec3d background{0, 0, 0};
  // Parts (protocol/SCENE.md): a label map, then either a cut with a layout (parts made here,
  // "parts" then overrides their look by index or label) or an explicit list of parts.
  std::string labels;  // a label map file on the volume's grid, or empty
  std::optional<CutSpec> cut;
  ExplodeSpec layout;
  int select_label = -1;  // layout.select.label: resolved to a part once cut
  nlohmann::json parts;   // null, or an array
  double context_opacity = 0;
  nlohmann::json context_transfer_function;  // null: the scene's
};
SceneDocument scene_document_from_json(const nlohmann::json& j);
// The "cut" and "layout" objects of a scene document (errors name `field`).
CutSpec cut_from_json(const nlohmann::json& j, const std::string& field);
nlohmann::json to_json(const CutSpec& c);
// A layout object; select_label > 0 names the selection by label when no part index is set.
nlohmann::json layout_to_json(const ExplodeSpec& ex, int select_label = -1);
void layout_from_json(const nlohmann::json& j, const std::string& field, ExplodeSpec& ex, int& select_label);
// Applies [{"part": i | "label": L, "visible", "opacity", "transfer_function"}] to cut parts; all
// or nothing.
void apply_part_looks(const nlohmann::json& looks, const std::string& field, std::vector<ScenePart>& parts, const Volume& v);
// Parses the document's transfer function and camera against a loaded volume (and label map,
// which the document's "labels" names), cuts and lays out its parts. An orbit camera frames the
// parts where the layout put them.
Scene make_scene(const SceneDocument& doc, VolumePtr volume, VolumePtr labels = nullptr);
// A layout's selection by label (select_label > 0) resolved to a part index and checked against
// the parts; errors name `field`.select.label or .select.part.
void resolve_selection(ExplodeSpec& ex, int select_label, const std::vector<ScenePart>& parts, const std::string& field);
// An orbit camera (`camera`, as parsed into c, has "orbit") frames the parts where they are
// drawn; any other camera, or no parts, gives c as it is.
Camera frame_parts(const nlohmann::json& camera, const Camera& c, const Volume& v, const Volume* labels,
                   const std::vector<ScenePart>& parts, double aspect);
// The scene as a document with explicit parts (offsets included): restoring it gives the same
// image without re-running the layout.
nlohmann::json to_json(const Scene& s, const std::string& volume_name, const std::string& labels_name = "");

}  // namespace cutaway
