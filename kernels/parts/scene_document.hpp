// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// A scene as a document or a request gives it, before a volume is known (protocol/SCENE.md):
// typed values that the protocol parses once, at its edge (protocol/scene_json.hpp reads and
// writes them), and that are resolved here against the loaded volume: a preset needs the
// volume's value range, an orbit camera its geometry (or the parts' extent where a layout moved
// them), a part named by label the parts a cut made. make_scene builds a whole Scene from a
// document. Errors are FieldErrors naming the field from the path the caller passes
// ("scene.transfer_function.preset", "parts[2].label").

#include <optional>
#include <string>
#include <vector>

#include "kernels/core/error.hpp"
#include "kernels/core/scene.hpp"
#include "kernels/parts/exploded.hpp"

namespace cutaway {

// {"preset": NAME, ...overrides} or a full definition (protocol/TRANSFER_FUNCTION.md). Each field
// given replaces the preset's (or, without a preset, a default TransferFunction's).
struct TransferFunctionSpec {
  std::optional<std::string> preset{};
  std::optional<std::string> name{};
  std::optional<RenderMode> mode{};
  std::optional<double> unit_distance_mm{};
  std::optional<std::vector<OpacityPoint>> opacity{};
  std::optional<std::vector<ColorPoint>> color{};
  std::optional<double> ambient{}, diffuse{}, specular{}, shininess{};  // the material's
  std::optional<std::optional<WindowLevel>> window{};  // given: this window, or none (null)
};
// The transfer function of `spec` over a volume whose values span [vmin, vmax] (the MIP and
// MinIP presets' ramps span it). Throws FieldError naming `field` (`field`.preset for an
// unknown preset).
TransferFunction resolve(const TransferFunctionSpec& spec, double vmin, double vmax, const std::string& field);
// A full definition that resolves to tf again, whatever the volume.
TransferFunctionSpec spec_of(const TransferFunction& tf);

// An orbit's angles, degrees. (At namespace scope: a class nested in CameraSpec with default
// member initialisers is not yet constructible inside it for clang's std::optional.)
struct CameraOrbit {
  double azimuth = 0, elevation = 0;
};

// Either an orbit (degrees about the volume's centre, framed for the view's aspect) or an
// explicit camera.
struct CameraSpec {
  using Orbit = CameraOrbit;
  std::optional<Orbit> orbit;
  Projection projection = Projection::Perspective;
  double fov_y_deg = 30;
  Vec3d position{0, 0, 0}, focal_point{0, 0, 0}, view_up{0, 0, 1};  // without an orbit
  std::optional<double> parallel_scale{}, near_clip{};
};
Camera resolve(const CameraSpec& spec, const VolumeGeometry& g, double aspect, const std::string& field);
CameraSpec spec_of(const Camera& c);  // explicit
// An orbit camera frames the parts where they are drawn (the layout moved them); any other
// camera, or no parts, gives c, the camera resolved from spec, as it is.
Camera frame_parts(const CameraSpec& spec, const Camera& c, const Volume& v, const Volume* labels,
                   const std::vector<ScenePart>& parts, double aspect);

// The look of a part: each field given replaces the part's.
struct PartLook {
  std::optional<bool> visible;
  std::optional<double> opacity;                     // in [0, 10], scales the extinction
  std::optional<std::optional<Vec3d>> color;         // given: this colour, or none (the table's again)
  std::optional<TransferFunctionSpec> transfer_function;
};
void apply(const PartLook& look, ScenePart& part, const Volume& v, const std::string& field);

// A look for one of a cut's parts, named by index (part >= 0) or else by label (label >= 1).
struct PartLookEdit {
  int part = -1;
  int label = 0;
  PartLook look;
};
// Applies the looks in order, all or nothing: a bad entry (an index past the parts, a label no
// part holds) changes nothing. Entry i's errors name `field`[i].
void apply_part_looks(const std::vector<PartLookEdit>& looks, const std::string& field, std::vector<ScenePart>& parts,
                      const Volume& v);

// An explicit part of a document without a cut: its geometry as given, its look resolved.
struct PartSpec {
  ScenePart geometry;  // name, region, labels, offset, rotation, pivot (its look fields unused)
  PartLook look;
};

// A whole scene document as saved and restored. The volume is named, not embedded: a file path
// or "phantom:N" (N^3, 8 <= N <= 1024).
struct SceneDocument {
  std::string volume = "phantom:256";
  TransferFunctionSpec transfer_function{"CT-Bone"};  // the preset
  CameraSpec camera{CameraOrbit{}};                  // an orbit from the front
  Quality quality;
  int width = 512, height = 512;
  bool has_size = false, has_quality = false;  // given by the document (a session keeps its own otherwise)
  Vec3d background{0, 0, 0};
  // Parts: a label map, then either a cut with a layout (parts made here, `looks` then set their
  // look by index or label) or explicit parts.
  std::string labels;  // a label map file on the volume's grid, or empty
  std::optional<CutSpec> cut;
  ExplodeSpec layout;
  int select_label = -1;  // layout.select.label: resolved to a part once cut
  std::vector<PartLookEdit> looks;  // with a cut
  std::vector<PartSpec> parts;      // without one
  double context_opacity = 0;
  std::optional<TransferFunctionSpec> context_transfer_function;  // none: the scene's
};

// The document against a loaded volume (and the label map its `labels` names): transfer
// function and camera resolved, parts cut and laid out (or made explicit), looks applied, an
// orbit camera framing the parts where the layout put them. Errors name fields under "scene".
Scene make_scene(const SceneDocument& doc, VolumePtr volume, VolumePtr labels = nullptr);

// The scene as a document with explicit parts (offsets included, every look given): made again
// by make_scene, it gives the same image without re-running the layout.
SceneDocument document_of(const Scene& s, const std::string& volume_name, const std::string& labels_name = "");
// The look a part has, every field given (its colour only where it has one).
PartLook look_of(const ScenePart& p);

// A layout's selection by label (select_label > 0) resolved to a part index and checked against
// the parts; errors name `field`.select.label or .select.part.
void resolve_selection(ExplodeSpec& ex, int select_label, const std::vector<ScenePart>& parts, const std::string& field);

}  // namespace cutaway
