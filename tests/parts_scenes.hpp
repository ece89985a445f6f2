// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// Part scenes shared by the CPU and GPU tests (and their golden images).

#include <string>

#include "kernels/io/volume_io.hpp"
#include "kernels/parts/exploded.hpp"
#include "kernels/core/scene.hpp"
#include "tests/test_util.hpp"

namespace cutaway::test {

inline Scene phantom_parts_scene(int n, int size, const std::string& preset) {
  Scene s;
  s.volume = make_phantom(n, n, n);
  s.transfer_function = make_preset(preset, s.volume->min_value(), s.volume->max_value());
  s.quality = quality_preset("standard");
  s.width = s.height = size;
  s.camera = orbit_camera(s.volume->geometry(), 30, 20, 1.0);
  return s;
}

// AAL (116 labels) over Colin27 (ch2.nii.gz), one part per label, exploded by `factor` from the
// centre, the head ghosted at `context`.
inline Scene aal_scene(int size, double factor, double context) {
  static VolumePtr ch2, aal;
  if (!ch2) ch2 = open_volume(std::string(kMricron) + "ch2.nii.gz");
  if (!aal) aal = open_volume(std::string(kMricron) + "aal.nii.gz");
  Scene s;
  s.volume = ch2;
  s.labels = aal;
  s.transfer_function = make_preset("MR-Default", ch2->min_value(), ch2->max_value());
  s.quality = quality_preset("standard");
  s.width = s.height = size;
  CutSpec cut;
  cut.by_label = true;
  ExplodeSpec ex;
  ex.k.progress = factor;
  const Camera start = orbit_camera(ch2->geometry(), 20, 15, 1.0);
  s.parts = explode_parts(*ch2, aal.get(), cut, ex, start.position).parts;
  s.camera = orbit_camera(parts_extent(*ch2, aal.get(), s.parts), 20, 15, 1.0);
  s.context_opacity = context;
  return s;
}

// The phantom cut by two planes through its centre into four wedges, pulled apart, one hidden
// and ghosted.
inline Scene plane_cut_phantom_scene(int size) {
  Scene s = phantom_parts_scene(96, size, "CT-AAA");
  CutSpec cut;
  cut.planes = {{{0, 0, 0}, {1, 0, 0}}, {{0, 0, 0}, {0, 1, 0.3}}};
  ExplodeSpec ex;
  ex.k.progress = 1;
  s.parts = explode_parts(*s.volume, nullptr, cut, ex, s.camera.position).parts;
  s.parts[1].visible = false;
  s.context_opacity = 0.2;
  s.parts[2].transfer_function = make_preset("CT-Bone", s.volume->min_value(), s.volume->max_value());
  s.camera = orbit_camera(parts_extent(*s.volume, nullptr, s.parts), 30, 20, 1.0);
  return s;
}

// Renders the phantom cut into `slabs` slabs along `axis` at explode factors 0, 0.5 and 1, each
// `repeat` times: what a user pulling the parts apart makes a renderer do.
template <class RendererT>
void render_exploding_slabs(RendererT& r, int axis, int slabs, int repeat) {
  Scene s = phantom_parts_scene(48, 64, "CT-AAA");
  CutSpec cut;
  cut.slab_axis = axis, cut.slabs = slabs;
  ExplodeSpec ex;
  for (double f : {0.0, 0.5, 1.0}) {
    ex.k.progress = f;
    s.parts = explode_parts(*s.volume, nullptr, cut, ex, s.camera.position).parts;
    for (int i = 0; i < repeat; ++i) r.render(s);
  }
}

}  // namespace cutaway::test
