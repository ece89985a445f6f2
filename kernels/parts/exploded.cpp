// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/parts/exploded.hpp"

#include <algorithm>
#include <cmath>

#include "kernels/core/error.hpp"
#include "kernels/parts/cuts.hpp"
#include "kernels/parts/polyhedron.hpp"

namespace cutaway {

namespace {

ConvexPolyhedron shape_of(const VolumeGeometry& g, const std::vector<HalfSpace>& region) {
  ConvexPolyhedron p = ConvexPolyhedron::volume_box(g);
  for (const HalfSpace& h : region) p.clip(h);
  return p;
}

std::vector<ScenePart> split(const VolumeGeometry& g, const std::vector<ScenePart>& in, const std::vector<Cell>& cells,
                             const std::string& what) {
  // Each pair is a polyhedron clipped and tested: bound the work before any of it (256 slabs
  // times the 4096 cells of 12 planes took seconds, and mostly made empty cells).
  if (double(in.size()) * double(cells.size()) > double(kMaxCutCandidates))
    throw InvalidArgument("cut: " + std::to_string(in.size()) + " part(s) times " + std::to_string(cells.size()) + " " +
                          what + "s is " + std::to_string(in.size() * cells.size()) + " candidate parts, more than the " +
                          std::to_string(kMaxCutCandidates) + " a cut may test (use fewer slabs, planes or labels)");
  std::vector<ScenePart> out;
  for (const ScenePart& p : in)
    for (std::size_t i = 0; i < cells.size(); ++i) {
      ScenePart q = p;
      q.region.insert(q.region.end(), cells[i].begin(), cells[i].end());
      if (shape_of(g, q.region).empty()) continue;
      q.name = (p.name.empty() ? "" : p.name + " / ") + what + " " + std::to_string(i + 1);
      out.push_back(std::move(q));
      if (out.size() > std::size_t(kMaxParts))
        throw InvalidArgument("cut: more than " + std::to_string(kMaxParts) + " parts");
    }
  return out;
}

// The patient-space corners of the voxel boxes of `labels` (each voxel widened by `pad` index
// units: 0.5 gives the cells around the voxels).
std::vector<Vec3d> label_corners(const LabelPartition& partition, const std::vector<int>& labels,
                                 const Affine<double>& i2p, double pad) {
  std::vector<Vec3d> out;
  for (int l : labels)
    if (const LabelInfo* info = partition.find(l))
      for (int k = 0; k < 8; ++k)
        out.push_back(i2p.apply({k & 1 ? double(info->index_hi[0]) + pad : double(info->index_lo[0]) - pad,
                                 k & 2 ? double(info->index_hi[1]) + pad : double(info->index_lo[1]) - pad,
                                 k & 4 ? double(info->index_hi[2]) + pad : double(info->index_lo[2]) - pad}));
  return out;
}

}  // namespace

std::vector<ScenePart> cut_parts(const Volume& volume, const Volume* labels, const CutSpec& cut,
                                 const LabelNames& label_name) {
  const VolumeGeometry& g = volume.geometry();
  std::vector<ScenePart> parts(1);
  if (cut.by_label) {
    if (!labels) throw InvalidArgument("cut.labels: no label map given");
    check_aligned(g, labels->geometry(), 1e-3 * std::min({g.spacing.x, g.spacing.y, g.spacing.z}) + 1e-3);
    const auto partition = label_partition(*labels);
    std::vector<std::vector<int>> sets = cut.label_groups;
    if (sets.empty())
      for (const LabelInfo& l : partition->labels) sets.push_back({l.label});
    if (sets.size() > std::size_t(kMaxParts))
      throw InvalidArgument("cut.labels: " + std::to_string(sets.size()) + " label parts, at most " + std::to_string(kMaxParts));
    parts.clear();
    for (const auto& set : sets) {
      if (set.empty()) throw InvalidArgument("cut.labels: an empty label group");
      ScenePart p;
      p.labels = set;
      for (std::size_t i = 0; i < set.size(); ++i) {
        const std::string id = std::to_string(set[i]), n = label_name ? label_name(set[i]) : std::string();
        if (!label_name) p.name += (i ? "," : "label ") + id;  // "label 3,4"
        else p.name += (i ? ", " : "") + (n.empty() ? "label " + id : n);
      }
      parts.push_back(std::move(p));
    }
  }
  if (cut.slab_axis >= 0 || cut.slabs > 0) {
    double lo = 1e300, hi = -1e300;
    for (const Vec3d& c : g.corners()) lo = std::min(lo, c[cut.slab_axis < 0 ? 0 : cut.slab_axis]), hi = std::max(hi, c[cut.slab_axis < 0 ? 0 : cut.slab_axis]);
    parts = split(g, parts, cut_slabs(cut.slab_axis, cut.slabs, lo, hi), "slab");
  }
  if (!cut.planes.empty()) parts = split(g, parts, cut_by_planes(cut.planes), "cell");
  if (cut.box_half.x > 0 && cut.box_half.y > 0 && cut.box_half.z > 0)
    parts = split(g, parts, cut_box(cut.box_center, cut.box_half, cut.box_axes), "box");
  if (cut.block_size[0] > 0 && cut.block_size[1] > 0 && cut.block_size[2] > 0)
    parts = split(g, parts, cut_block(g, cut.block_start, cut.block_size), "block");
  if (parts.size() == 1 && parts[0].name.empty()) parts[0].name = "volume";
  return parts;
}

std::vector<LayoutBody> layout_bodies(const Volume& volume, const Volume* labels, const std::vector<ScenePart>& parts) {
  const VolumeGeometry& g = volume.geometry();
  std::shared_ptr<const LabelPartition> partition;
  const Affine<double> i2p = g.index_to_patient();
  std::vector<LayoutBody> bodies;
  for (const ScenePart& p : parts) {
    LayoutBody b;
    const ConvexPolyhedron shape = shape_of(g, p.region);
    Vec3d lo, hi;
    shape.bounds(lo, hi);
    b.rest_center = shape.centroid();
    b.radius = 0.5 * length(hi - lo);
    if (!p.labels.empty()) {
      if (!labels) throw InvalidArgument("layout: a part has labels but there is no label map");
      if (!partition) partition = label_partition(*labels);
      // The voxel-weighted centroid of the part's labels and the sphere around their boxes.
      Vec3d c{0, 0, 0};
      double n = 0;
      for (int l : p.labels)
        if (const LabelInfo* info = partition->find(l)) {
          c = c + info->centroid * double(info->voxels);
          n += double(info->voxels);
        }
      Vec3d llo{1e300, 1e300, 1e300}, lhi{-1e300, -1e300, -1e300};
      for (const Vec3d& q : label_corners(*partition, p.labels, i2p, 0.0))
        for (int a = 0; a < 3; ++a) llo[a] = std::min(llo[a], q[a]), lhi[a] = std::max(lhi[a], q[a]);
      if (n > 0) {
        b.rest_center = c / n;
        b.radius = 0.5 * length(lhi - llo);
      }
    }
    bodies.push_back(b);
  }
  return bodies;
}

LayoutResult layout_parts(const Volume& volume, std::vector<ScenePart>& parts, const std::vector<LayoutBody>& bodies,
                          const ExplodeSpec& ex, const Vec3d& eye, const std::vector<Vec3d>* start) {
  if (bodies.size() != parts.size()) throw InvalidArgument("layout: one body per part");
  if (ex.selected < -1 || ex.selected >= int(parts.size()))
    throw InvalidArgument("layout.select: no part " + std::to_string(ex.selected) + " (there are " +
                          std::to_string(parts.size()) + ")");
  const VolumeGeometry& g = volume.geometry();
  LayoutProblem prob;
  prob.bodies = bodies;
  for (const PartConstraint& c : ex.constraints) {
    if (c.part < 0 || c.part >= int(parts.size()))
      throw InvalidArgument("layout.constraints: no part " + std::to_string(c.part));
    if (c.kind != Constraint::None && c.kind != Constraint::Pinned && !(length(c.direction) > 1e-12))
      throw InvalidArgument("layout.constraints: part " + std::to_string(c.part) + " needs a non-zero direction");
    prob.bodies[std::size_t(c.part)].constraint = c.kind;
    prob.bodies[std::size_t(c.part)].direction = c.direction;
  }
  prob.selected = ex.selected;
  prob.volume_center = g.center();
  double lo = 1e300, hi = -1e300;
  for (const Vec3d& c : g.corners()) {
    const double r = length(c - prob.volume_center);
    lo = std::min(lo, r), hi = std::max(hi, r);
  }
  prob.scale = std::max(1e-3, hi);  // the box's circumradius, mm
  prob.eye = eye;
  prob.k = ex.k;
  LayoutResult r = solve_layout(prob, start);
  for (std::size_t i = 0; i < parts.size(); ++i) parts[i].offset = r.offsets[i];
  return r;
}

ExplodedParts explode_parts(const Volume& volume, const Volume* labels, const CutSpec& cut, const ExplodeSpec& ex,
                            const Vec3d& eye) {
  ExplodedParts out;
  out.parts = cut_parts(volume, labels, cut);
  out.bodies = layout_bodies(volume, labels, out.parts);
  out.layout = layout_parts(volume, out.parts, out.bodies, ex, eye);
  return out;
}

std::array<Vec3d, 8> parts_extent(const Volume& volume, const Volume* labels, const std::vector<ScenePart>& parts) {
  const VolumeGeometry& g = volume.geometry();
  Vec3d lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  std::shared_ptr<const LabelPartition> partition;
  const Affine<double> i2p = g.index_to_patient();
  for (const ScenePart& p : parts) {
    if (!p.visible) continue;
    const Affine<double> rigid = p.motion();
    std::vector<Vec3d> pts;
    const ConvexPolyhedron shape = shape_of(g, p.region);
    for (const auto& f : shape.faces()) pts.insert(pts.end(), f.begin(), f.end());
    if (!p.labels.empty() && labels) {
      // The label boxes instead (tighter), when they exist.
      if (!partition) partition = label_partition(*labels);
      std::vector<Vec3d> lp = label_corners(*partition, p.labels, i2p, 0.5);
      if (!lp.empty()) pts = lp;
    }
    for (const Vec3d& q : pts) {
      const Vec3d m = rigid.apply(q);
      for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], m[a]), hi[a] = std::max(hi[a], m[a]);
    }
  }
  if (!(lo.x <= hi.x)) return g.corners();
  std::array<Vec3d, 8> c;
  for (int k = 0; k < 8; ++k) c[std::size_t(k)] = {k & 1 ? hi.x : lo.x, k & 2 ? hi.y : lo.y, k & 4 ? hi.z : lo.z};
  return c;
}

int part_with_label(const std::vector<ScenePart>& parts, int label) {
  for (std::size_t i = 0; i < parts.size(); ++i)
    if (std::find(parts[i].labels.begin(), parts[i].labels.end(), label) != parts[i].labels.end()) return int(i);
  return -1;
}

namespace {
bool same_constraints(const std::vector<PartConstraint>& a, const std::vector<PartConstraint>& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i)
    if (a[i].part != b[i].part || a[i].kind != b[i].kind || a[i].direction.x != b[i].direction.x ||
        a[i].direction.y != b[i].direction.y || a[i].direction.z != b[i].direction.z)
      return false;
  return true;
}
}  // namespace

ExplodedView::ExplodedView(VolumePtr volume, VolumePtr labels, const CutSpec& cut, const LabelNames& label_name)
    : volume_(std::move(volume)), labels_(std::move(labels)), cut_(cut) {
  if (!volume_) throw InvalidArgument("exploded view: no volume");
  parts_ = cut_parts(*volume_, labels_.get(), cut, label_name);
  bodies_ = layout_bodies(*volume_, labels_.get(), parts_);
  from_.assign(parts_.size(), Vec3d{0, 0, 0});
  to_ = from_;
}

bool ExplodedView::set_layout(const ExplodeSpec& ex, const Vec3d& eye, double now_s) {
  const LayoutCoefficients& a = ex.k;
  const LayoutCoefficients& b = spec_.k;
  const bool same_inputs = solved_ && a.distance == b.distance && a.view == b.view && a.spacing == b.spacing &&
                           a.ret == b.ret && a.progress == b.progress && ex.selected == spec_.selected &&
                           same_constraints(ex.constraints, spec_.constraints);
  // The eye only matters to the viewing force.
  const bool same_eye = a.view == 0 || (eye.x == eye_.x && eye.y == eye_.y && eye.z == eye_.z);
  if (same_inputs && same_eye) return false;
  std::vector<ScenePart> scratch = parts_;
  const std::vector<Vec3d> start = to_;
  result_ = layout_parts(*volume_, scratch, bodies_, ex, eye, solved_ ? &start : nullptr);
  ++solves_;
  // The new animation starts where the parts are now (mid-way through the last one, perhaps).
  from_ = animate(from_, to_, now_s - start_s_, animation_s_);
  to_ = result_.offsets;
  moving_ = false;
  for (std::size_t i = 0; i < from_.size() && i < to_.size() && !moving_; ++i)
    moving_ = from_[i].x != to_[i].x || from_[i].y != to_[i].y || from_[i].z != to_[i].z;
  start_s_ = now_s;
  spec_ = ex;
  eye_ = eye;
  solved_ = true;
  return true;
}

const std::vector<ScenePart>& ExplodedView::parts_at(double now_s) {
  const std::vector<Vec3d> now = animate(from_, to_, now_s - start_s_, animation_s_);
  for (std::size_t i = 0; i < parts_.size(); ++i) parts_[i].offset = now[i];
  return parts_;
}

}  // namespace cutaway
