// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// The JSON forms of transfer functions, cameras, quality and whole scene documents
// (protocol/TRANSFER_FUNCTION.md and protocol/SCENE.md). Every parser validates and throws
// ProtocolError naming the field ("transfer_function.opacity[2]") and the allowed range.

#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "kernels/core/error.hpp"
#include "kernels/core/scene.hpp"
#include "kernels/parts/scene_document.hpp"

namespace cutaway {

// The protocol's errors are FieldErrors (kernels/core/error.hpp): the field at fault, rooted at
// the request, and what is wrong with it.
using ProtocolError = FieldError;

// The typed values these read and write (TransferFunctionSpec, CameraSpec, PartLookEdit,
// SceneDocument) and their resolution against a volume (make_scene) are
// kernels/parts/scene_document.hpp: a request is parsed once, here, and resolved there.

// {"preset": NAME, ...overrides} or a full {"opacity": [[v, a], ...], "color": [[v, r, g, b], ...]}.
// A preset's name is checked here; the preset is made once the volume's range is known.
TransferFunctionSpec transfer_function_spec_from_json(const nlohmann::json& j, const std::string& field = "transfer_function");
nlohmann::json to_json(const TransferFunctionSpec& tf);  // the fields given
// Parsed and resolved at once (vmin/vmax: the volume's value range; MIP and MinIP presets span it).
TransferFunction transfer_function_from_json(const nlohmann::json& j, double vmin, double vmax,
                                             const std::string& field = "transfer_function");
nlohmann::json to_json(const TransferFunction& tf);  // a full definition

// Either explicit {"position", "focal_point", "view_up", ...} or {"orbit": {"azimuth", "elevation"}}
// (framed on the volume's geometry for the view's aspect once resolved).
CameraSpec camera_spec_from_json(const nlohmann::json& j, const std::string& field = "camera");
nlohmann::json to_json(const CameraSpec& c);
Camera camera_from_json(const nlohmann::json& j, const VolumeGeometry& g, double aspect,
                        const std::string& field = "camera");
nlohmann::json to_json(const Camera& c);  // explicit

// {"preset": "standard", "step_voxels": 0.5, "resolution_scale": 1, "shading": false, "jitter": false,
//  "interpolation": "hardware"|"software", "termination": 0.996, "empty_space_skipping": true,
//  "lut_size": 2048, "classification": "post"|"pre-integrated"|"auto"}; every key optional.
Quality quality_from_json(const nlohmann::json& j, const std::string& field = "quality");
nlohmann::json to_json(const Quality& q);

// A whole scene document (protocol/SCENE.md); to_json writes what the document gives.
SceneDocument scene_document_from_json(const nlohmann::json& j);
nlohmann::json to_json(const SceneDocument& d);
// The "cut" and "layout" objects of a scene document (errors name `field`).
CutSpec cut_from_json(const nlohmann::json& j, const std::string& field);
nlohmann::json to_json(const CutSpec& c);
// A layout object; select_label > 0 names the selection by label when no part index is set.
nlohmann::json layout_to_json(const ExplodeSpec& ex, int select_label = -1);
void layout_from_json(const nlohmann::json& j, const std::string& field, ExplodeSpec& ex, int& select_label);
// [{"part": i | "label": L, "visible", "opacity", "transfer_function", "color"}]: looks for a
// cut's parts (an index is checked against the parts when applied, apply_part_looks).
std::vector<PartLookEdit> part_looks_from_json(const nlohmann::json& looks, const std::string& field);
nlohmann::json to_json(const std::vector<PartLookEdit>& looks);
// The scene as a document with explicit parts (offsets included): restoring it gives the same
// image without re-running the layout (document_of, written).
nlohmann::json to_json(const Scene& s, const std::string& volume_name, const std::string& labels_name = "");

}  // namespace cutaway
