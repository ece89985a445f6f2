// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// A scene document's typed values resolved against a volume (kernels/parts/scene_document.hpp),
// built in C++ with no JSON: what the protocol parses is resolved here, and only here.

#include <gtest/gtest.h>

#include "kernels/io/volume_io.hpp"
#include "kernels/parts/scene_document.hpp"

namespace cutaway {
namespace {

std::string field_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const FieldError& e) {
    return e.field() + " | " + e.message();
  }
  return "(no error)";
}

TEST(SceneDocument, APresetIsMadeForTheVolumesRangeWhenResolved) {
  TransferFunctionSpec mip;
  mip.preset = "MIP";
  // The MIP preset's grey ramp spans the volume's values: one spec, two volumes, two ramps.
  const TransferFunction a = resolve(mip, 0, 100, "transfer_function");
  const TransferFunction b = resolve(mip, -1024, 3071, "transfer_function");
  EXPECT_EQ(a.opacity.front().value, 0);
  EXPECT_EQ(a.opacity.back().value, 100);
  EXPECT_EQ(b.opacity.front().value, -1024);
  EXPECT_EQ(b.opacity.back().value, 3071);
  // Overrides replace the preset's fields and keep the rest.
  TransferFunctionSpec bone;
  bone.preset = "CT-Bone";
  bone.specular = 0.75;
  bone.window = WindowLevel{400, 40};
  const TransferFunction p = make_preset("CT-Bone", 0, 1);
  const TransferFunction o = resolve(bone, 0, 1, "tf");
  EXPECT_EQ(o.material.specular, 0.75);
  EXPECT_EQ(o.material.diffuse, p.material.diffuse);
  EXPECT_EQ(o.opacity.size(), p.opacity.size());
  ASSERT_TRUE(o.window);
  EXPECT_EQ(o.window->width, 400);
  bone.window = std::optional<WindowLevel>{};  // given as none
  EXPECT_FALSE(resolve(bone, 0, 1, "tf").window);
  // spec_of is a full definition: it resolves to the same function whatever the range.
  EXPECT_EQ(resolve(spec_of(b), 5, 6, "tf").digest(), b.digest());
  EXPECT_EQ(resolve(spec_of(o), -1, 1, "tf").digest(), o.digest());
}

TEST(SceneDocument, ResolveErrorsNameTheirField) {
  TransferFunctionSpec unknown;
  unknown.preset = "CT-Nothing";
  EXPECT_EQ(field_of([&] { resolve(unknown, 0, 1, "scene.transfer_function"); }).substr(0, 31),
            "scene.transfer_function.preset ");
  TransferFunctionSpec empty;  // no preset and no points
  EXPECT_EQ(field_of([&] { resolve(empty, 0, 1, "parts[2].transfer_function"); }).substr(0, 27),
            "parts[2].transfer_function ");
  CameraSpec nowhere;  // explicit, position on the focal point
  EXPECT_EQ(field_of([&] { resolve(nowhere, make_phantom(8, 8, 8)->geometry(), 1, "camera"); }).substr(0, 7), "camera ");
}

TEST(SceneDocument, ACameraResolvesAsItsSpecSays) {
  const VolumePtr v = make_phantom(16, 16, 16);
  CameraSpec orbit;
  orbit.orbit = CameraSpec::Orbit{90, 10};
  orbit.fov_y_deg = 20;
  const Camera c = resolve(orbit, v->geometry(), 2.0, "camera");
  const Camera expect = orbit_camera(v->geometry(), 90, 10, 2.0, Projection::Perspective, 20);
  EXPECT_EQ(c.position.x, expect.position.x);
  EXPECT_EQ(c.position.y, expect.position.y);
  EXPECT_EQ(c.focal_point.z, expect.focal_point.z);
  EXPECT_EQ(c.fov_y_deg, 20);
  const Camera back = resolve(spec_of(c), make_phantom(8, 8, 8)->geometry(), 0.5, "camera");  // explicit: no framing
  EXPECT_EQ(back.position.x, c.position.x);
  EXPECT_EQ(back.view_up.z, c.view_up.z);
  EXPECT_EQ(back.parallel_scale, c.parallel_scale);
  EXPECT_EQ(back.near_clip, c.near_clip);
}

TEST(SceneDocument, MakeSceneCutsLaysOutAndAppliesLooksByIndex) {
  const VolumePtr v = make_phantom(32, 32, 32);
  SceneDocument d;
  d.volume = "phantom:32";
  d.width = d.height = 64;
  CutSpec cut;
  cut.slab_axis = 2;
  cut.slabs = 4;
  d.cut = cut;
  d.layout.k.progress = 1;
  PartLookEdit hide;
  hide.part = 1;
  hide.look.visible = false;
  PartLookEdit muscle;
  muscle.part = 2;
  muscle.look.transfer_function = TransferFunctionSpec{};
  muscle.look.transfer_function->preset = "CT-Muscle";
  muscle.look.opacity = 0.5;
  d.looks = {hide, muscle};
  const Scene s = make_scene(d, v);
  ASSERT_EQ(s.parts.size(), 4u);
  EXPECT_TRUE(s.parts[0].visible);
  EXPECT_FALSE(s.parts[1].visible);
  ASSERT_TRUE(s.parts[2].transfer_function);
  EXPECT_EQ(s.parts[2].transfer_function->name, make_preset("CT-Muscle", 0, 1).name);
  EXPECT_EQ(s.parts[2].opacity, 0.5);
  EXPECT_EQ(s.transfer_function.name, make_preset("CT-Bone", 0, 1).name);  // the document's default
  // Exploded, the parts moved apart along the slab axis; the orbit camera frames them where
  // they are drawn, so it stands further off than the one framing the volume.
  EXPECT_LT(s.parts[0].offset.z, s.parts[3].offset.z);
  const Camera whole = resolve(d.camera, v->geometry(), 1, "camera");
  EXPECT_GT(length(s.camera.position - s.camera.focal_point), length(whole.position - whole.focal_point));

  // An index past the parts, or a label on a cut without labels: an error naming the entry,
  // and nothing applied.
  std::vector<ScenePart> parts = s.parts;
  PartLookEdit past;
  past.part = 4;
  past.look.visible = false;
  PartLookEdit first;
  first.part = 0;
  first.look.visible = false;
  EXPECT_EQ(field_of([&] { apply_part_looks({first, past}, "parts", parts, *v); }),
            "parts[1].part | must be an integer in [0, 3]");
  EXPECT_TRUE(parts[0].visible);  // the first entry was not applied either
  EXPECT_EQ(field_of([&] { apply_part_looks({PartLookEdit{}}, "parts", parts, *v); }),
            "parts[0] | a part entry names its part (index) or label");  // neither named
  PartLookEdit label;
  label.label = 7;
  d.looks = {label};
  EXPECT_EQ(field_of([&] { make_scene(d, v); }), "scene.parts[0].label | no part holds that label");
  d.looks.clear();
  d.select_label = 3;
  EXPECT_EQ(field_of([&] { make_scene(d, v); }), "scene.layout.select.label | no part holds label 3");
}

TEST(SceneDocument, ASceneWrittenAsADocumentMakesItAgain) {
  const VolumePtr v = make_phantom(24, 24, 24);
  SceneDocument d;
  d.volume = "phantom:24";
  CutSpec cut;
  cut.planes.push_back({{0, 0, 0}, {1, 0, 0}});
  d.cut = cut;
  d.layout.k.progress = 1;
  PartLookEdit red;
  red.part = 0;
  red.look.color = Vec3d{1, 0, 0};
  d.looks = {red};
  d.context_opacity = 0.25;
  const Scene s = make_scene(d, v);
  ASSERT_EQ(s.parts.size(), 2u);
  // Written as explicit parts (no cut, no layout to run again), it makes the scene it came from.
  const SceneDocument back = document_of(s, "phantom:24");
  EXPECT_FALSE(back.cut);
  ASSERT_EQ(back.parts.size(), 2u);
  const Scene again = make_scene(back, v);
  ASSERT_EQ(again.parts.size(), 2u);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_EQ(again.parts[i].offset.x, s.parts[i].offset.x);
    EXPECT_EQ(again.parts[i].region.size(), s.parts[i].region.size());
    EXPECT_EQ(again.parts[i].color.has_value(), s.parts[i].color.has_value());
  }
  EXPECT_EQ(again.camera.position.y, s.camera.position.y);
  EXPECT_EQ(again.transfer_function.digest(), s.transfer_function.digest());
  EXPECT_EQ(again.context_opacity, 0.25);
}

}  // namespace
}  // namespace cutaway
