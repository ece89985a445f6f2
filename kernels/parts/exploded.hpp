// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

// From cuts to a scene: cut a volume (planes, slabs, a label map), lay the parts out with the
// force layout, and hand the renderer its parts. What a command-line flag, a scene document or a
// session's cut command asks for, in one place.

#include <functional>
#include <string>
#include <array>
#include <vector>

#include "kernels/core/scene.hpp"
#include "kernels/parts/labels.hpp"
#include "kernels/parts/layout.hpp"

namespace cutaway {

struct CutSpec {
  std::vector<std::pair<Vec3d, Vec3d>> planes;  // point, normal (patient space); each cuts every part
  int slab_axis = -1;                           // 0, 1, 2 = patient x, y, z; -1: no slabs
  int slabs = 0;                                // k >= 1 slabs over the volume's extent
  bool by_label = false;                        // one part per label (or per group) of Scene::labels
  std::vector<std::vector<int>> label_groups;   // with by_label: these sets (default: each label alone)
  // An oriented box (centre and half extents in mm along the columns of axes): the box first,
  // then the six cells of its outside. Active when every half extent is > 0.
  Vec3d box_center{0, 0, 0}, box_half{0, 0, 0};
  Mat3d box_axes = Mat3d::identity();
  // The seed paper's block split (index space, voxels [start, start + size)): the block and the
  // rest. Active when every size is > 0.
  std::array<std::int64_t, 3> block_start{0, 0, 0}, block_size{0, 0, 0};
};

struct PartConstraint {
  int part = 0;                      // index into the parts
  Constraint kind = Constraint::None;  // Axis: move only along direction; Plane: only across it; Pinned
  Vec3d direction{0, 0, 1};
};

struct ExplodeSpec {
  LayoutCoefficients k;
  int selected = -1;  // index into the parts, or -1: explode from the volume's centre
  std::vector<PartConstraint> constraints;
};

struct ExplodedParts {
  std::vector<ScenePart> parts;
  std::vector<LayoutBody> bodies;  // rest centre and bounding radius of each part
  LayoutResult layout;
};

// The parts of `cut` over `volume` (and `labels`, needed with by_label), first split by label,
// then by slabs, then by planes; empty parts are dropped. A label part is named by `label_name`
// of its labels ("Precentral_L", a group's joined with ", "; its cells "Precentral_L / slab 2"),
// or "label 3" where that is empty or gives "". Throws InvalidArgument for bad cuts.
using LabelNames = std::function<std::string(int label)>;
std::vector<ScenePart> cut_parts(const Volume& volume, const Volume* labels, const CutSpec& cut,
                                 const LabelNames& label_name = {});

// Layout bodies for parts: rest centre (the label centroid, or the centroid of the clipped box) and
// bounding-sphere radius.
std::vector<LayoutBody> layout_bodies(const Volume& volume, const Volume* labels, const std::vector<ScenePart>& parts);

// Cuts, lays out with the camera at `eye`, and sets each part's offset.
ExplodedParts explode_parts(const Volume& volume, const Volume* labels, const CutSpec& cut, const ExplodeSpec& ex,
                            const Vec3d& eye);

// Sets offsets on parts already cut (a re-layout: a new progress, selection or camera). `start`
// warm-starts from the previous layout.
LayoutResult layout_parts(const Volume& volume, std::vector<ScenePart>& parts, const std::vector<LayoutBody>& bodies,
                          const ExplodeSpec& ex, const Vec3d& eye, const std::vector<Vec3d>* start = nullptr);

// The box (patient space, mm) around the drawn parts where they are now (offsets applied),
// as eight corners: what an orbit camera frames.
std::array<Vec3d, 8> parts_extent(const Volume& volume, const Volume* labels, const std::vector<ScenePart>& parts);

// The index of the part that holds `label` (by_label parts), or -1.
int part_with_label(const std::vector<ScenePart>& parts, int label);

// One viewer's exploded view: the parts of one cut and their layout. The layout is solved only
// when its inputs change — the coefficients, the selection, or the eye while the viewing force is
// on — warm-started from the last solution, and offsets move from the old layout to the new one
// along a smoothstep over `animation_s` seconds.
class ExplodedView {
 public:
  ExplodedView(VolumePtr volume, VolumePtr labels, const CutSpec& cut, const LabelNames& label_name = {});

  // New layout inputs at time now_s (seconds, any monotonic clock). True when it re-solved.
  bool set_layout(const ExplodeSpec& ex, const Vec3d& eye, double now_s);
  void set_animation(double seconds) { animation_s_ = seconds > 0 ? seconds : 0; }

  // The parts with their offsets at time now_s. Their look (visible, opacity, transfer
  // function) is the caller's to set through parts().
  const std::vector<ScenePart>& parts_at(double now_s);
  std::vector<ScenePart>& parts() { return parts_; }
  // Whether the parts are still moving: within the animation's time, and going somewhere (a
  // layout that leaves every part where it was, as a fresh cut at rest does, is no animation:
  // it used to stream identical frames for the animation's length).
  bool animating(double now_s) const { return moving_ && now_s < start_s_ + animation_s_; }
  std::uint64_t solves() const { return solves_; }
  const CutSpec& cut() const { return cut_; }
  const LayoutResult& layout() const { return result_; }

 private:
  VolumePtr volume_, labels_;
  CutSpec cut_;
  std::vector<ScenePart> parts_;
  std::vector<LayoutBody> bodies_;
  ExplodeSpec spec_;
  Vec3d eye_{0, 0, 0};
  bool solved_ = false;
  LayoutResult result_;
  std::vector<Vec3d> from_, to_;
  bool moving_ = false;  // from_ and to_ differ
  double start_s_ = 0, animation_s_ = 0.4;
  std::uint64_t solves_ = 0;
};

}  // namespace cutaway
