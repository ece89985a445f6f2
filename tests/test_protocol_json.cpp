// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "kernels/io/volume_io.hpp"
#include "protocol/scene_json.hpp"

namespace cutaway {
namespace {

using nlohmann::json;

std::string field_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const ProtocolError& e) {
    return e.field();
  }
  return "(no error)";
}

TEST(TransferFunctionJson, RoundTrip) {
  const TransferFunction a = make_preset("CT-Cardiac", -1024, 3071);
  const TransferFunction b = transfer_function_from_json(to_json(a), -1024, 3071);
  EXPECT_EQ(a.digest(), b.digest());
  TransferFunction w = a;
  w.window = WindowLevel{500, 60};
  EXPECT_EQ(transfer_function_from_json(to_json(w), -1024, 3071).digest(), w.digest());
}

TEST(TransferFunctionJson, PresetWithOverrides) {
  const TransferFunction t = transfer_function_from_json(
      json{{"preset", "CT-Bone"}, {"window", {{"width", 1000}, {"level", 300}}}, {"unit_distance_mm", 2.0}}, -1024, 3071);
  EXPECT_EQ(t.name, "CT-Bone");
  ASSERT_TRUE(t.window.has_value());
  EXPECT_EQ(t.window->width, 1000);
  EXPECT_EQ(t.unit_distance_mm, 2.0);
}

TEST(TransferFunctionJson, ErrorsNameTheFieldAndRange) {
  auto parse = [](const json& j) { return [j] { transfer_function_from_json(j, 0, 1); }; };
  EXPECT_EQ(field_of(parse(json{{"preset", "Nope"}})), "transfer_function.preset");
  EXPECT_EQ(field_of(parse(json{{"preset", 7}})), "transfer_function.preset");
  EXPECT_EQ(field_of(parse(json{{"preset", "CT-Bone"}, {"colour", 1}})), "transfer_function.colour");
  EXPECT_EQ(field_of(parse(json{{"opacity", {{0, 0}, {1, 2}}}, {"color", {{0, 1, 1, 1}}}})),
            "transfer_function.opacity[1][1]");
  EXPECT_EQ(field_of(parse(json{{"opacity", {{5, 0}, {1, 1}}}, {"color", {{0, 1, 1, 1}}}})), "transfer_function.opacity[1]");
  EXPECT_EQ(field_of(parse(json{{"opacity", {{0, 0}}}})), "transfer_function");
  EXPECT_EQ(field_of(parse(json{{"preset", "CT-Bone"}, {"unit_distance_mm", 1e300}})), "transfer_function.unit_distance_mm");
  // An old spelling's error names the key given; both spellings at once are refused.
  EXPECT_EQ(field_of(parse(json{{"preset", "CT-Bone"}, {"unit_distance", 1e300}})), "transfer_function.unit_distance");
  EXPECT_EQ(field_of(parse(json{{"preset", "CT-Bone"}, {"unit_distance", 2}, {"unit_distance_mm", 2}})),
            "transfer_function.unit_distance");
  EXPECT_EQ(field_of(parse(json{{"preset", "CT-Bone"}, {"window", {{"width", -1}, {"level", 0}}}})),
            "transfer_function.window.width");
  EXPECT_EQ(field_of(parse(json::array())), "transfer_function");
  try {
    transfer_function_from_json(json{{"preset", "CT-Bone"}, {"unit_distance_mm", 0}}, 0, 1);
  } catch (const ProtocolError& e) {
    EXPECT_NE(std::string(e.what()).find("[1e-06, 1000000"), std::string::npos) << "the message gives the range: " << e.what();
  }
}

TEST(CameraJson, OrbitAndExplicitForms) {
  VolumeGeometry g;
  g.dims = {64, 64, 64};
  const Camera o = camera_from_json(json{{"orbit", {{"azimuth", 0}, {"elevation", 0}}}}, g, 1.0);
  EXPECT_LT(o.position.y, g.center().y);  // anterior
  const Camera e = camera_from_json(to_json(o), g, 1.0);
  EXPECT_DOUBLE_EQ(e.position.y, o.position.y);
  EXPECT_EQ(field_of([&] { camera_from_json(json{{"position", {0, 0, 0}}, {"focal_point", {0, 0, 0}}}, g, 1.0); }), "camera");
  EXPECT_EQ(field_of([&] { camera_from_json(json{{"orbit", {{"elevation", 120}}}}, g, 1.0); }), "camera.orbit.elevation");
  EXPECT_EQ(field_of([&] { camera_from_json(json{{"position", {0, 0}}, {"focal_point", {0, 0, 1}}}, g, 1.0); }), "camera.position");
  EXPECT_EQ(field_of([&] { camera_from_json(json{{"orbit", json::object()}, {"projection", "fisheye"}}, g, 1.0); }), "camera.projection");
}

TEST(QualityJson, PresetsAndKnobs) {
  const Quality q = quality_from_json(json{{"preset", "interactive"}, {"shading", true}, {"step_voxels", 0.8}});
  EXPECT_EQ(q.name, "interactive");
  EXPECT_TRUE(q.shading);
  EXPECT_EQ(q.step_voxels, 0.8);
  EXPECT_EQ(q.resolution_scale, 0.5);
  EXPECT_EQ(to_json(q).at("step_voxels"), 0.8);
  EXPECT_FALSE(to_json(q).contains("step"));
  EXPECT_EQ(field_of([] { quality_from_json(json{{"step_voxels", 0}}); }), "quality.step_voxels");
  EXPECT_EQ(field_of([] { quality_from_json(json{{"step_voxels", "fast"}}); }), "quality.step_voxels");
  // The old name: read, its errors under its own path; both at once an error.
  EXPECT_EQ(quality_from_json(json{{"step", 0.3}}).step_voxels, 0.3);
  EXPECT_EQ(field_of([] { quality_from_json(json{{"step", 0}}); }), "quality.step");
  EXPECT_EQ(field_of([] { quality_from_json(json{{"step", 0.3}, {"step_voxels", 0.3}}); }), "quality.step");
  EXPECT_EQ(field_of([] { quality_from_json(json{{"preset", "ultra"}}); }), "quality.preset");
  EXPECT_EQ(field_of([] { quality_from_json(json{{"interpolation", "cubic"}}); }), "quality.interpolation");
  EXPECT_EQ(q.classification, Classification::Auto);
  EXPECT_EQ(quality_from_json(json{{"preset", "reference"}}).classification, Classification::Post);
  for (const char* c : {"post", "pre-integrated", "auto"}) {
    const Quality k = quality_from_json(json{{"classification", c}});
    EXPECT_EQ(to_json(k).at("classification"), c);
    EXPECT_EQ(quality_from_json(to_json(k)).classification, k.classification);
  }
  EXPECT_EQ(field_of([] { quality_from_json(json{{"classification", "pre"}}); }), "quality.classification");
  EXPECT_EQ(field_of([] { quality_from_json(json{{"classification", 1}}); }), "quality.classification");
}

TEST(SceneJson, EveryExampleParsesAndRoundTrips) {
  int n = 0;
  for (const auto& entry : std::filesystem::directory_iterator(std::string(CUTAWAY_SOURCE_DIR) + "/protocol/examples")) {
    std::ifstream f(entry.path());
    const json j = json::parse(f);
    const std::string name = entry.path().filename().string();
    if (name.find("scene") != std::string::npos) {
      const SceneDocument d = scene_document_from_json(j);
      // Documents with cuts are made on their own volume (the cut planes are in its mm).
      const Scene s = make_scene(d, open_volume(d.cut ? d.volume : "phantom:16"));
      EXPECT_NO_THROW(validate(s)) << name;
      const SceneDocument again = scene_document_from_json(to_json(s, d.volume));
      const Scene s2 = make_scene(again, s.volume);
      EXPECT_EQ(s2.transfer_function.digest(), s.transfer_function.digest()) << name;
      EXPECT_DOUBLE_EQ(s2.camera.position.x, s.camera.position.x) << name;
      EXPECT_EQ(s2.width, s.width) << name;
      ASSERT_EQ(s2.parts.size(), s.parts.size()) << name;
      for (std::size_t i = 0; i < s.parts.size(); ++i) {
        EXPECT_DOUBLE_EQ(s2.parts[i].offset.z, s.parts[i].offset.z) << name;
        EXPECT_EQ(s2.parts[i].region.size(), s.parts[i].region.size()) << name;
        EXPECT_EQ(bool(s2.parts[i].transfer_function), bool(s.parts[i].transfer_function)) << name;
      }
    } else {
      EXPECT_NO_THROW(transfer_function_from_json(j, -1024, 3071)) << name;
    }
    ++n;
  }
  EXPECT_GE(n, 4);
}

TEST(SceneJson, CutsLayoutsAndParts) {
  const VolumePtr v = open_volume("phantom:48");
  json j = {{"volume", "phantom:48"},
            {"cut", {{"slabs", {{"axis", "z"}, {"count", 4}}}}},
            {"layout", {{"progress", 1}, {"select", {{"part", 2}}}}},
            {"parts", {{{"part", 0}, {"visible", false}}, {{"part", 3}, {"opacity", 0.5}}}},
            {"context", {{"opacity", 0.1}}}};
  Scene s = make_scene(scene_document_from_json(j), v);
  ASSERT_EQ(s.parts.size(), 4u);
  EXPECT_FALSE(s.parts[0].visible);
  EXPECT_DOUBLE_EQ(s.parts[3].opacity, 0.5);
  EXPECT_DOUBLE_EQ(s.context_opacity, 0.1);
  // Exploding from slab 2: the slabs below move down, the one above moves up.
  EXPECT_LT(s.parts[1].offset.z, -1);
  EXPECT_GT(s.parts[3].offset.z, 1);
  // Explicit parts restore as given.
  const Scene back = make_scene(scene_document_from_json(to_json(s, "phantom:48")), v);
  ASSERT_EQ(back.parts.size(), 4u);
  EXPECT_DOUBLE_EQ(back.parts[3].offset.z, s.parts[3].offset.z);
  EXPECT_FALSE(back.parts[0].visible);

  // Constraints: a pinned slab stays, one held to the x axis moves along x only.
  json jc = j;
  jc["layout"]["constraints"] = {{{"part", 1}, {"pin", true}}, {{"part", 3}, {"axis", {1, 0, 0}}}};
  const Scene c = make_scene(scene_document_from_json(jc), v);
  EXPECT_DOUBLE_EQ(length(c.parts[1].offset), 0.0);
  EXPECT_DOUBLE_EQ(c.parts[3].offset.y, 0.0);
  EXPECT_DOUBLE_EQ(c.parts[3].offset.z, 0.0);
  EXPECT_GT(length(c.parts[0].offset), 1.0);
  jc["layout"]["constraints"] = {{{"part", 1}, {"pin", true}, {"axis", {1, 0, 0}}}};
  EXPECT_EQ(field_of([&] { scene_document_from_json(jc); }), "scene.layout.constraints[0]");

  EXPECT_EQ(field_of([&] { make_scene(scene_document_from_json(json{{"layout", {{"progress", 1}}}}), v); }), "scene.layout");
  EXPECT_EQ(field_of([&] { scene_document_from_json(json{{"cut", {{"slabs", {{"axis", "w"}, {"count", 2}}}}}}); }),
            "scene.cut.slabs.axis");
  EXPECT_EQ(field_of([&] { scene_document_from_json(json{{"cut", {{"slabs", {{"axis", "x"}, {"count", 1000}}}}}}); }),
            "scene.cut.slabs.count");
  EXPECT_EQ(field_of([&] {
              make_scene(scene_document_from_json(json{{"cut", {{"slabs", {{"axis", "x"}, {"count", 2}}}}},
                                                       {"parts", {{{"part", 5}}}}}),
                         v);
            }),
            "scene.parts[0].part");
  EXPECT_EQ(field_of([&] {
              make_scene(scene_document_from_json(json{{"parts", {{{"region", {{{"normal", {0, 0, 0}}, {"offset", 1}}}}}}}}), v);
            }),
            "scene.parts[0].region[0].normal");
  EXPECT_EQ(field_of([&] { make_scene(scene_document_from_json(json{{"parts", {{{"opacity", 11}}}}}), v); }),
            "scene.parts[0].opacity");
}

TEST(SceneJson, BadDocuments) {
  EXPECT_EQ(field_of([] { scene_document_from_json(json{{"size", {0, 10}}}); }), "scene.size[0]");
  EXPECT_EQ(field_of([] { scene_document_from_json(json{{"size", {1e12, 10}}}); }), "scene.size[0]");
  EXPECT_EQ(field_of([] { scene_document_from_json(json{{"background", {2, 0, 0}}}); }), "scene.background[0]");
  EXPECT_EQ(field_of([] { scene_document_from_json(json{{"volumes", "x"}}); }), "scene.volumes");
}

}  // namespace
}  // namespace cutaway
