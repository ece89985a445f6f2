// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// cutaway-render: one frame of a volume to PNG or JPEG.

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "kernels/io/dicom.hpp"
#include "kernels/io/volume_io.hpp"
#include "kernels/render/renderer.hpp"
#include "protocol/scene_json.hpp"
#include "server/encode/encode.hpp"
#include "protocol/json_checks.hpp"
#include "tools/cli.hpp"

using namespace cutaway;

namespace {

const char* kUsage = R"(cutaway-render: render one frame of a volume to PNG or JPEG

  --volume FILE          .nii .nii.gz .hdr .nrrd .nhdr .mha .mhd .dat, a DICOM folder (or DICOMDIR,
                         .dcm), or phantom:N
  --series UID           the DICOM series to open where the folder holds several
  --list-series          list the DICOM series under --volume and exit
  --phantom N            the procedural CT phantom, N^3 voxels (default 256 if no volume)
  --scene FILE           a scene document (protocol/SCENE.md); flags below override it
  --preset NAME          transfer function preset (CT-AAA, CT-Bone, CT-Cardiac, CT-Lung, CT-Muscle,
                         CT-Soft-Tissue, MR-Angio, MR-Default, MR-T2-Brain, MIP, MinIP)
  --window W,L           window width and level applied to the preset
  --quality NAME         interactive | standard | high | reference (default standard)
  --step-voxels S        override the quality's step, in units of the smallest voxel spacing
  --shading on|off       override the quality's shading (true|false too)
  --classification C     post | pre-integrated | auto: override the quality's classification
  --size WxH             output size (default 512x512)
  --backend NAME         cpu | cuda | auto | reference (default auto)
  --azimuth DEG          orbit about the volume centre; 0,0 looks at the patient's front
  --elevation DEG        positive looks from above (toward the head)
  --projection P         perspective | orthographic (default perspective)
  --labels FILE          a label map on the volume's grid (e.g. aal.nii.gz over ch2.nii.gz): one
                         part per label
  --slabs AXIS:K         cut into K slabs along patient axis x, y or z
  --plane X,Y,Z,NX,NY,NZ cut by the plane through (X,Y,Z) mm with normal N (repeatable)
  --progress F           how far the explosion has gone, in [0, 1] (the scene's layout.progress;
                         default 0: parts at rest, 1: exploded)
  --select-part N        the part to explode from, an index from 0
  --select-label L       the part to explode from, by its label (with --labels)
  --hide LIST            comma-separated parts (labels with --labels, else indices) to hide
  --context-opacity O    opacity of the context (hidden parts, unlisted labels) in [0, 10]
                         (the scene's context.opacity; default 0: not drawn; 0.1 ghosts it)
  --out FILE             .png or .jpg (default cutaway.png)
  --jpeg-quality Q       1..100 (default 90)
  --print-scene          print the scene document that was rendered

Old names, still read with a warning: --explode (now --progress), --context (--context-opacity),
--step (--step-voxels),
--select (a label with --labels, else a part index: now --select-label or --select-part).
)";

}  // namespace

int main(int argc, char** argv) {
  try {
    const cli::Args a(argc, argv, {"help", "print-scene", "list-series"},
                      {"volume", "series", "phantom", "scene", "preset", "window", "quality", "step-voxels", "shading", "classification", "size",
                       "backend", "azimuth", "elevation", "projection", "out", "jpeg-quality", "labels", "slabs", "plane",
                       "progress", "select-part", "select-label", "select", "hide", "context-opacity"},
                      {{"explode", "progress"}, {"context", "context-opacity"}, {"step", "step-voxels"}});
    if (a.has("help")) {
      std::cout << kUsage;
      return 0;
    }
    SceneDocument doc;
    if (a.has("scene")) {
      nlohmann::json j;
      try {
        j = nlohmann::json::parse(cli::read_text(a.get("scene")));
      } catch (const nlohmann::json::parse_error& e) {
        throw Error(a.get("scene") + ": not valid JSON: " + e.what());
      }
      json_checks::DeprecationNotes old_names;  // the file's renamed fields (fov_y, unit_distance)
      doc = scene_document_from_json(j);
      for (const std::string& n : old_names.notes) std::fprintf(stderr, "cutaway-render: %s: %s\n", a.get("scene").c_str(), n.c_str());
    }
    if (a.has("volume")) doc.volume = a.get("volume");
    if (a.has("list-series")) {
      for (const DicomSeriesInfo& s : list_dicom_series(doc.volume))
        std::printf("%s  %s  %d slice(s) of %dx%d  %s\n", s.uid.c_str(), s.modality.c_str(), s.slices, s.columns, s.rows,
                    s.description.c_str());
      return 0;
    }
    if (a.has("series")) doc.volume += "?series=" + a.get("series");
    if (a.has("phantom")) doc.volume = "phantom:" + a.get("phantom");
    a.size("size", doc.width, doc.height);
    if (a.has("quality")) doc.quality = quality_from_json(nlohmann::json{{"preset", a.get("quality")}});
    if (a.has("step-voxels")) doc.quality.step_voxels = a.number("step-voxels", 0.5, 1e-3, 16);
    if (a.has("shading")) doc.quality.shading = a.boolean("shading", true);
    if (a.has("classification")) doc.quality.classification = classification_from_name(a.get("classification"));

    const VolumePtr volume = open_volume(doc.volume);
    if (a.has("labels")) doc.labels = a.get("labels");
    const VolumePtr labels = doc.labels.empty() ? nullptr : open_volume(doc.labels);
    if (a.has("labels") || a.has("slabs") || a.has("plane")) {
      CutSpec cut;
      cut.by_label = a.has("labels");
      if (a.has("slabs")) {
        const auto v = cli::split(a.get("slabs"), ':');
        if (v.size() != 2 || v[0].size() != 1 || std::string("xyz").find(v[0][0]) == std::string::npos)
          throw InvalidArgument("--slabs must be AXIS:K with AXIS x, y or z");
        cut.slab_axis = int(std::string("xyz").find(v[0][0]));
        cut.slabs = std::stoi(v[1]);
      }
      for (const std::string& pl : a.all("plane")) {
        const auto v = cli::split(pl, ',');
        if (v.size() != 6) throw InvalidArgument("--plane must be X,Y,Z,NX,NY,NZ");
        cut.planes.push_back({{std::stod(v[0]), std::stod(v[1]), std::stod(v[2])}, {std::stod(v[3]), std::stod(v[4]), std::stod(v[5])}});
      }
      doc.cut = cut;
    }
    if (a.has("progress")) doc.layout.k.progress = a.number("progress", 0, 0, 1);
    if (int(a.has("select-part")) + int(a.has("select-label")) + int(a.has("select")) > 1)
      throw InvalidArgument("give one of --select-part and --select-label");
    // The old --select is --select-label with --labels, else --select-part.
    const bool by_label = doc.cut && doc.cut->by_label;
    if (a.has("select"))
      std::fprintf(stderr, "cutaway-render: --select is deprecated, use --select-label (with --labels) or --select-part\n");
    const std::string part_flag = a.has("select") && !by_label ? "select" : "select-part";
    const std::string label_flag = a.has("select") && by_label ? "select" : "select-label";
    if (a.has(part_flag)) doc.layout.selected = int(a.number(part_flag, 0, 0, kMaxParts - 1));
    if (a.has(label_flag)) {
      if (!by_label) throw InvalidArgument("--select-label needs a cut by label (--labels)");
      doc.select_label = int(a.number(label_flag, 1, 1, 65535));
    }
    if (a.has("context-opacity")) doc.context_opacity = a.number("context-opacity", 0, 0, 10);
    if (a.has("hide")) {
      if (!doc.cut) throw InvalidArgument("--hide needs a cut (--labels, --slabs or --plane)");
      for (const std::string& h : cli::split(a.get("hide"), ',')) {
        PartLookEdit e;
        const int n = std::stoi(h);
        if (n < (doc.cut->by_label ? 1 : 0))
          throw InvalidArgument("--hide takes part indices from 0 (labels from 1 with --labels), not " + h);
        (doc.cut->by_label ? e.label : e.part) = n;
        e.look.visible = false;
        doc.looks.push_back(e);
      }
    }
    if (a.has("preset") || !a.has("scene")) {
      const std::string preset = a.get("preset", volume->units() == "HU" ? "CT-AAA" : "MR-Default");
      doc.transfer_function = TransferFunctionSpec{preset};  // an unknown name fails in make_scene, naming it
    }
    if (a.has("window")) {
      const auto parts = cli::split(a.get("window"), ',');
      if (parts.size() != 2) throw InvalidArgument("--window must be W,L");
      doc.transfer_function.window = WindowLevel{std::stod(parts[0]), std::stod(parts[1])};
    }
    if (a.has("azimuth") || a.has("elevation") || a.has("projection") || !a.has("scene")) {
      nlohmann::json cam = {{"orbit", {{"azimuth", a.number("azimuth", 0, -1e6, 1e6)}, {"elevation", a.number("elevation", 0, -90, 90)}}}};
      if (a.has("projection")) cam["projection"] = a.get("projection");
      doc.camera = camera_spec_from_json(cam);
    }
    const Scene scene = make_scene(doc, volume, labels);
    auto renderer = make_renderer(a.get("backend", "auto"));
    FrameStats st;
    const Image img = renderer->render(scene, &st);
    const std::string out = a.get("out", "cutaway.png");
    write_image(out, img, int(a.number("jpeg-quality", 90, 1, 100)));
    const auto& d = volume->dims();
    std::printf("%s: %s %lldx%lldx%lld %s, %s, quality %s, %dx%d, %zu parts, on %s in %.2f ms (%.1f M samples)\n",
                out.c_str(), volume->name().c_str(), (long long)d[0], (long long)d[1], (long long)d[2],
                to_string(volume->type()), scene.transfer_function.name.c_str(), scene.quality.name.c_str(), scene.width,
                scene.height, std::max<std::size_t>(1, scene.parts.size()), renderer->name().c_str(), st.render_ms,
                double(st.samples) * 1e-6);
    if (a.has("print-scene")) std::cout << to_json(scene, doc.volume, doc.labels).dump(2) << "\n";
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "cutaway-render: %s\n", e.what());
    return 2;
  }
}
