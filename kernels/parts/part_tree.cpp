// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/parts/part_tree.hpp"

#include "kernels/core/error.hpp"

namespace cutaway {

PartTree::PartTree(const VolumeGeometry& g) {
  Part root;
  root.shape = ConvexPolyhedron::volume_box(g);
  parts_.push_back(std::move(root));
}

const Part& PartTree::part(int id) const {
  if (id < 0 || std::size_t(id) >= parts_.size()) throw InvalidArgument("part " + std::to_string(id) + " does not exist");
  return parts_[std::size_t(id)];
}

Part& PartTree::part(int id) {
  if (id < 0 || std::size_t(id) >= parts_.size()) throw InvalidArgument("part " + std::to_string(id) + " does not exist");
  return parts_[std::size_t(id)];
}

std::vector<int> PartTree::split(int id, const std::vector<Cell>& cells) {
  if (!part(id).children.empty()) throw InvalidArgument("part " + std::to_string(id) + " is already cut");
  std::vector<int> made;
  for (const Cell& c : cells) {
    Part child;
    child.parent = id;
    child.region = part(id).region;
    child.region.insert(child.region.end(), c.begin(), c.end());
    child.shape = part(id).shape;
    for (const auto& h : c) child.shape.clip(h);
    if (child.shape.empty()) continue;
    child.offset = part(id).offset;
    child.visible = part(id).visible;
    child.opacity = part(id).opacity;
    child.id = int(parts_.size());
    made.push_back(child.id);
    parts_.push_back(std::move(child));
  }
  for (int m : made) parts_[std::size_t(id)].children.push_back(m);
  return made;
}

std::vector<int> PartTree::leaves() const {
  std::vector<int> out;
  for (const auto& p : parts_)
    if (p.children.empty()) out.push_back(p.id);
  return out;
}

int PartTree::leaf_at(const Vec3d& x) const {
  int at = 0;
  if (!contains(parts_[0].region, x)) return -1;
  while (!parts_[std::size_t(at)].children.empty()) {
    int next = -1;
    for (int c : parts_[std::size_t(at)].children)
      if (contains(parts_[std::size_t(c)].region, x)) {
        next = c;
        break;
      }
    if (next < 0) return -1;
    at = next;
  }
  return at;
}

}  // namespace cutaway
