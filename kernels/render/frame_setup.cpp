// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// A frame's parameters (kernels/render/frame_setup.hpp): the camera's rays and their far-scene
// start, the sample grid and modes, the scene's tables in order, and its parts compiled into
// groups, planes and label maps for the ray caster. The tables and skipping are frame_tables.cpp.
#include "kernels/render/frame_setup.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "kernels/core/error.hpp"
#include "kernels/parts/labels.hpp"
#include "kernels/parts/polyhedron.hpp"
#include "kernels/render/progressive.hpp"
#include "kernels/render/renderer.hpp"

namespace cutaway {

Scene reference_scene(const Scene& s) {
  Scene r = s;
  r.quality = quality_preset("reference");
  r.quality.shading = s.quality.shading;
  return r;
}

void internal_size(const Scene& s, int& w, int& h) {
  w = std::max(1, int(std::lround(s.width * s.quality.resolution_scale)));
  h = std::max(1, int(std::lround(s.height * s.quality.resolution_scale)));
}

namespace {

Affine<double> compose(const Affine<double>& a, const Affine<double>& b) {  // a after b
  return {a.linear * b.linear, a.linear * b.offset + a.offset};
}

void grow(Vec3d& lo, Vec3d& hi, const Vec3d& p) {
  for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a]);
}

// The eight corners of an index-space box in patient space, moved by `m`.
void grow_box(Vec3d& lo, Vec3d& hi, const Vec3d& blo, const Vec3d& bhi, const Affine<double>& m) {
  for (int c = 0; c < 8; ++c)
    grow(lo, hi, m.apply({c & 1 ? bhi.x : blo.x, c & 2 ? bhi.y : blo.y, c & 4 ? bhi.z : blo.z}));
}

// A far eye (up to 1e9 mm away): in float, distances along the ray that large have no digits
// left for steps of a millimetre, and a march from there samples nothing or never ends. When the
// scene's centre is more than 16 bounding radii ahead, the rays start instead on a plane across
// the view 2 radii before it (computed here in double), which changes nothing else: orthographic
// rays keep their lines and, the shift being whole steps, their sample grid; perspective rays
// keep their lines and shift their grid's phase. The bound is the volume's box at rest and where
// each part's motion takes it: cheap, and it holds everything drawn.
template <class R>
void start_rays_before_a_far_scene(const Scene& s, const Vec3d& forward, double step, RayCamera<R>& cam) {
  const VolumeGeometry& g = s.volume->geometry();
  const Affine<double> i2p = g.index_to_patient();
  const Vec3d box_lo{-0.5, -0.5, -0.5}, box_hi{g.dims[0] - 0.5, g.dims[1] - 0.5, g.dims[2] - 0.5};
  Vec3d lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  grow_box(lo, hi, box_lo, box_hi, i2p);
  for (const ScenePart& p : s.parts) grow_box(lo, hi, box_lo, box_hi, compose(p.motion(), i2p));
  const Camera& c = s.camera;
  const double radius = 0.5 * length(hi - lo), ahead = dot((lo + hi) * 0.5 - c.position, forward);
  if (!(ahead > 16 * radius)) return;
  double shift = ahead - 2 * radius;
  if (c.projection == Projection::Orthographic) shift = std::floor(shift / step) * step;
  cam.eye = Vec3<R>(c.position + forward * shift);
  cam.near_clip = R(std::max(0.0, c.near_clip - shift));
  if (c.projection == Projection::Perspective) cam.shift = R(shift);
}

}  // namespace

template <class R>
FrameParams<R> make_frame_params(const Scene& s, int w, int h) {
  FrameParams<R> fp{};
  fp.width = w;
  fp.height = h;
  const Camera& c = s.camera;
  const Vec3d f = normalize(c.focal_point - c.position);
  const Vec3d r = normalize(cross(f, c.view_up));
  const Vec3d u = cross(r, f);
  const double aspect = double(w) / double(h);
  fp.camera.eye = Vec3<R>(c.position);
  fp.camera.forward = Vec3<R>(f);
  fp.camera.right = Vec3<R>(r);
  fp.camera.up = Vec3<R>(u);
  const double ty = std::tan(0.5 * c.fov_y_deg * 3.14159265358979323846 / 180);
  fp.camera.tan_y = R(ty);
  fp.camera.tan_x = R(ty * aspect);
  fp.camera.half_h = R(c.parallel_scale);
  fp.camera.half_w = R(c.parallel_scale * aspect);
  fp.camera.near_clip = R(c.near_clip);
  fp.camera.shift = R(0);
  fp.camera.orthographic = c.projection == Projection::Orthographic;

  const VolumeGeometry& g = s.volume->geometry();
  const double min_spacing = std::min({g.spacing.x, g.spacing.y, g.spacing.z});
  const double step = s.quality.step_voxels * min_spacing;
  start_rays_before_a_far_scene(s, f, step, fp.camera);

  const Affine<double> p2i = g.patient_to_index();
  fp.patient_to_index = p2i.cast<R>();
  fp.box_hi = Vec3<R>(R(g.dims[0] - 0.5), R(g.dims[1] - 0.5), R(g.dims[2] - 0.5));
  fp.index_max = Vec3<R>(R(g.dims[0] - 1), R(g.dims[1] - 1), R(g.dims[2] - 1));
  fp.step_mm = R(step);
  fp.unit_mm = R(s.transfer_function.unit_distance_mm);
  fp.jitter = s.quality.jitter;
  fp.seed = s.frame_index;
  fp.pass_phase = R(pass_phase(s.pass));
  fp.stop_transmittance = R(1.0 - s.quality.termination_opacity);
  fp.mode = int(s.transfer_function.mode);
  fp.body_floor = R(minip_body_floor(*s.volume));
  fp.shading = s.quality.shading;
  const Material& m = s.transfer_function.material;
  fp.ambient = R(m.ambient);
  fp.diffuse = R(m.diffuse);
  fp.specular = R(m.specular);
  fp.shininess = R(m.shininess);
  fp.background = Vec3<R>(s.background);
  set_skipping<R>(fp, nullptr, nullptr, nullptr);
  return fp;
}

template FrameParams<float> make_frame_params<float>(const Scene&, int, int);
template FrameParams<double> make_frame_params<double>(const Scene&, int, int);


namespace {

// Who draws a scene part: the part itself (visible), its ghost at rest (hidden, with a visible
// context), or nobody.
struct Drawn {
  const ScenePart* part;
  bool ghost;
};

std::vector<Drawn> drawn_parts(const Scene& s) {
  std::vector<Drawn> out;
  for (const ScenePart& p : s.parts) {
    if (p.visible && p.opacity > 0) out.push_back({&p, false});
    else if (!p.visible && s.context_opacity > 0) out.push_back({&p, true});
  }
  return out;
}

bool any_labels(const Scene& s) {
  for (const ScenePart& p : s.parts)
    if (!p.labels.empty()) return true;
  return false;
}

// The context drawn beside label parts: every label no part lists.
bool draws_label_context(const Scene& s) { return s.labels && s.context_opacity > 0 && any_labels(s); }

const TransferFunction* table_of(const Scene& s, const Drawn& d) {
  if (d.ghost) return s.context_transfer_function ? &*s.context_transfer_function : &s.transfer_function;
  return d.part->transfer_function ? &*d.part->transfer_function : &s.transfer_function;
}

const TransferFunction* context_table(const Scene& s) {
  return s.context_transfer_function ? &*s.context_transfer_function : &s.transfer_function;
}

int table_index(const std::vector<const TransferFunction*>& tables, const TransferFunction* tf) {
  const std::uint64_t d = tf->digest();
  for (std::size_t i = 0; i < tables.size(); ++i)
    if (tables[i]->digest() == d) return int(i);
  return 0;
}

struct Hasher {
  std::uint64_t h = 1469598103934665603ull;
  void bytes(const void* p, std::size_t n) {
    const auto* b = static_cast<const unsigned char*>(p);
    for (std::size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 1099511628211ull;
  }
  template <class T>
  void vec(const std::vector<T>& v) {
    const std::uint64_t n = v.size();
    bytes(&n, sizeof n);
    if (!v.empty()) bytes(v.data(), v.size() * sizeof(T));
  }
};

}  // namespace

std::vector<const TransferFunction*> scene_tables(const Scene& s) {
  std::vector<const TransferFunction*> out{&s.transfer_function};
  auto add = [&](const TransferFunction* tf) {
    const std::uint64_t d = tf->digest();
    for (const TransferFunction* t : out)
      if (t->digest() == d) return;
    out.push_back(tf);
  };
  for (const Drawn& d : drawn_parts(s)) add(table_of(s, d));
  if (draws_label_context(s)) add(context_table(s));
  if (out.size() > std::size_t(kMaxTables))
    throw InvalidArgument("scene.parts: at most " + std::to_string(kMaxTables) +
                          " different transfer functions in one scene (this one draws " + std::to_string(out.size()) + ")");
  return out;
}

template <class R>
CompiledParts<R> compile_parts(const Scene& s) {
  CompiledParts<R> c;
  const VolumeGeometry& g = s.volume->geometry();
  const Affine<double> p2i = g.patient_to_index(), i2p = g.index_to_patient();
  const Vec3d box_lo(-0.5, -0.5, -0.5), box_hi(double(g.dims[0]) - 0.5, double(g.dims[1]) - 0.5, double(g.dims[2]) - 0.5);
  const std::vector<const TransferFunction*> tables = scene_tables(s);
  Hasher hash;

  auto add_group = [&](const Affine<double>& rigid, const Vec3d& lo, const Vec3d& hi, int part, int labeled) {
    RenderGroup<R> G;
    std::memset(static_cast<void*>(&G), 0, sizeof G);  // zero padding too: the key hashes bytes
    const Affine<double> inv{transpose(rigid.linear), -(transpose(rigid.linear) * rigid.offset)};
    G.to_index = compose(p2i, inv).cast<R>();
    G.lo = Vec3<R>(lo);
    G.hi = Vec3<R>(hi);
    G.plane_begin = int(c.planes.size());
    G.part = part;
    G.labeled = labeled;
    c.groups.push_back(G);
    return int(c.groups.size()) - 1;
  };
  auto add_part = [&](int table, double opacity, int group, int slot, const std::optional<Vec3d>& color = {}) {
    RenderPart<R> P;
    std::memset(static_cast<void*>(&P), 0, sizeof P);
    P.lut = table;
    P.opacity = R(opacity);
    P.group = group;
    P.slot = slot;
    if (color) {
      P.color = Vec3<R>(*color);
      P.color_mix = R(1);
      c.colored = true;
    }
    c.parts.push_back(P);
    c.groups[std::size_t(group)].tf_mask |= 1u << table;
    return int(c.parts.size()) - 1;
  };

  if (s.parts.empty()) {
    add_part(0, 1.0, add_group(Affine<double>{}, box_lo, box_hi, 0, 0), -1);
    grow_box(c.lo, c.hi, box_lo, box_hi, i2p);
  } else {
    std::shared_ptr<const LabelPartition> partition;
    if (any_labels(s)) {
      check_aligned(g, s.labels->geometry(), 1e-3 * std::min({g.spacing.x, g.spacing.y, g.spacing.z}) + 1e-3);
      partition = label_partition(*s.labels);
      c.label_voxels = label_voxels(*s.labels);
      c.labels_id = s.labels->id();
      c.label_slot.assign(std::size_t(s.labels->max_value()) + 1, std::uint16_t(kNoSlot));
    }
    // Slots: one per distinct label set. Sets must be equal or disjoint; equal sets need planes.
    std::vector<std::vector<int>> slot_sets;
    std::vector<int> slot_owner;  // the scene part index that made the slot
    auto slot_for = [&](const ScenePart& p, int index) {
      std::vector<int> set = p.labels;
      std::sort(set.begin(), set.end());
      set.erase(std::unique(set.begin(), set.end()), set.end());
      for (std::size_t k = 0; k < slot_sets.size(); ++k)
        if (slot_sets[k] == set) {
          if (p.region.empty() || s.parts[std::size_t(slot_owner[k])].region.empty())
            throw InvalidArgument("scene.parts[" + std::to_string(index) + "].labels: the same labels as part " +
                                  std::to_string(slot_owner[k]) + "; cut them with planes to tell them apart");
          return int(k);
        }
      for (int l : set) {
        if (std::size_t(l) >= c.label_slot.size()) continue;  // absent from the map: never sampled
        if (c.label_slot[std::size_t(l)] != kNoSlot)
          throw InvalidArgument("scene.parts[" + std::to_string(index) + "].labels: label " + std::to_string(l) +
                                " is already in part " + std::to_string(slot_owner[c.label_slot[std::size_t(l)]]));
        c.label_slot[std::size_t(l)] = std::uint16_t(slot_sets.size());
      }
      slot_sets.push_back(set);
      slot_owner.push_back(index);
      c.slot_part.push_back(-1);
      return int(slot_sets.size()) - 1;
    };
    // Every scene part's slot first (so the context gets the labels nobody lists).
    std::vector<int> slot_of(s.parts.size(), -1);
    for (std::size_t i = 0; i < s.parts.size(); ++i)
      if (!s.parts[i].labels.empty()) slot_of[i] = slot_for(s.parts[i], int(i));

    // The index-space box a label set's voxels lie in (empty: lo > hi).
    auto label_box = [&](const std::vector<int>& set, Vec3d& lo, Vec3d& hi) {
      lo = Vec3d(1e300, 1e300, 1e300);
      hi = Vec3d(-1e300, -1e300, -1e300);
      for (int l : set)
        if (const LabelInfo* info = partition->find(l))
          for (int a = 0; a < 3; ++a) {
            lo[a] = std::min(lo[a], double(info->index_lo[std::size_t(a)]) - 0.5);
            hi[a] = std::max(hi[a], double(info->index_hi[std::size_t(a)]) + 0.5);
          }
    };
    // Labelled parts without planes that move together share a group.
    std::vector<std::pair<Affine<double>, int>> shared;
    auto same = [](const Affine<double>& a, const Affine<double>& b) {
      for (int i = 0; i < 3; ++i) {
        if (a.offset[i] != b.offset[i]) return false;
        for (int j = 0; j < 3; ++j)
          if (a.linear.m[i][j] != b.linear.m[i][j]) return false;
      }
      return true;
    };
    auto draw = [&](const std::vector<HalfSpace>& region, int slot, const Vec3d& llo, const Vec3d& lhi,
                    const Affine<double>& rigid, int table, double opacity, const std::optional<Vec3d>& color) {
      Vec3d lo = box_lo, hi = box_hi;
      if (slot >= 0)
        for (int a = 0; a < 3; ++a) lo[a] = std::max(lo[a], llo[a]), hi[a] = std::min(hi[a], lhi[a]);
      if (!(lo.x < hi.x && lo.y < hi.y && lo.z < hi.z)) return;  // no voxels
      if (slot >= 0 && region.empty()) {
        int gi = -1;
        for (auto& [m, gid] : shared)
          if (same(m, rigid)) gi = gid;
        if (gi < 0) {
          gi = add_group(rigid, lo, hi, -1, 1);
          shared.push_back({rigid, gi});
        } else {
          RenderGroup<R>& G = c.groups[std::size_t(gi)];
          for (int a = 0; a < 3; ++a) G.lo[a] = std::min(G.lo[a], R(lo[a])), G.hi[a] = std::max(G.hi[a], R(hi[a]));
        }
        c.slot_part[std::size_t(slot)] = add_part(table, opacity, gi, slot, color);
        grow_box(c.lo, c.hi, lo, hi, compose(rigid, i2p));
        return;
      }
      const int gi = add_group(rigid, lo, hi, int(c.parts.size()), slot >= 0);
      add_part(table, opacity, gi, slot, color);
      ConvexPolyhedron shape = ConvexPolyhedron::volume_box(g);
      for (const HalfSpace& h : region) {
        shape.clip(h);
        // In index space: dot(n, i2p(p)) <= offset  <=>  dot(L^T n, p) <= offset - dot(n, i2p.offset).
        Vec3d n = transpose(i2p.linear) * h.normal;
        double off = h.offset - dot(h.normal, i2p.offset);
        const double len = length(n);
        n = n / len;
        off /= len;
        c.planes.push_back({Vec3<R>(n), R(off), h.strict ? 1 : 0});
      }
      c.groups[std::size_t(gi)].plane_count = int(region.size());
      if (!shape.empty()) {
        Vec3d slo, shi;
        shape.bounds(slo, shi);
        grow_box(c.lo, c.hi, slo, shi, rigid);
      }
    };

    for (std::size_t i = 0; i < s.parts.size(); ++i) {
      const ScenePart& p = s.parts[i];
      const bool visible = p.visible && p.opacity > 0, ghost = !p.visible && s.context_opacity > 0;
      if (!visible && !ghost) continue;
      Vec3d llo, lhi;
      if (slot_of[i] >= 0) label_box(slot_sets[std::size_t(slot_of[i])], llo, lhi);
      const Drawn d{&p, ghost};
      draw(p.region, slot_of[i], llo, lhi, ghost ? Affine<double>{} : p.motion(), table_index(tables, table_of(s, d)),
           ghost ? s.context_opacity : p.opacity, ghost ? std::nullopt : p.color);
    }
    if (draws_label_context(s)) {
      // Label 0 and every label no part lists: one more slot, drawn at rest.
      const int slot = int(slot_sets.size());
      for (auto& v : c.label_slot)
        if (v == kNoSlot) v = std::uint16_t(slot);
      slot_sets.push_back({});
      slot_owner.push_back(-1);
      c.slot_part.push_back(-1);
      draw({}, slot, box_lo, box_hi, Affine<double>{}, table_index(tables, context_table(s)), s.context_opacity, std::nullopt);
    }
    if (c.groups.empty()) {
      // Nothing drawn: one empty group keeps the arrays valid (its box is empty, no ray hits it).
      add_part(0, 0.0, add_group(Affine<double>{}, box_lo, box_lo, 0, 0), -1);
    }
  }
  for (std::size_t i = 0; i < c.groups.size(); ++i) {
    RenderGroup<R>& G = c.groups[i];
    G.same_ray = 0;
    if (i == 0) continue;
    const RenderGroup<R>& H = c.groups[i - 1];
    G.same_ray = std::memcmp(&G.to_index, &H.to_index, sizeof G.to_index) == 0 && std::memcmp(&G.lo, &H.lo, sizeof G.lo) == 0 &&
                 std::memcmp(&G.hi, &H.hi, sizeof G.hi) == 0;
  }
  // Media: single-part unlabelled groups with equal transforms, tables and opacities.
  for (std::size_t i = 0; i < c.groups.size(); ++i) {
    RenderGroup<R>& G = c.groups[i];
    G.medium = -1;
    if (G.labeled || G.part < 0) continue;
    const RenderPart<R>& P = c.parts[std::size_t(G.part)];
    for (std::size_t k = 0; k < i && G.medium < 0; ++k) {
      const RenderGroup<R>& H = c.groups[k];
      if (H.medium < 0) continue;
      const RenderPart<R>& Q = c.parts[std::size_t(H.part)];
      if (std::memcmp(&G.to_index, &H.to_index, sizeof G.to_index) == 0 && P.lut == Q.lut && P.opacity == Q.opacity &&
          P.color_mix == Q.color_mix && std::memcmp(&P.color, &Q.color, sizeof P.color) == 0 && G.tf_mask == H.tf_mask)
        G.medium = H.medium;
    }
    if (G.medium < 0) G.medium = int(i);
  }
  hash.vec(c.groups);
  hash.vec(c.planes);
  hash.vec(c.parts);
  hash.vec(c.label_slot);
  // label -> part, one lookup fewer per sample than label -> slot -> part.
  c.label_part.assign(c.label_slot.size(), -1);
  for (std::size_t l = 0; l < c.label_slot.size(); ++l)
    if (c.label_slot[l] != kNoSlot) c.label_part[l] = c.slot_part[c.label_slot[l]];
  hash.vec(c.label_part);
  hash.bytes(&c.labels_id, sizeof c.labels_id);
  c.key = hash.h;
  return c;
}

template CompiledParts<float> compile_parts<float>(const Scene&);
template CompiledParts<double> compile_parts<double>(const Scene&);

template <class R>
void set_parts(FrameParams<R>& fp, const CompiledParts<R>& c, const RenderGroup<R>* groups, const RenderPlane<R>* planes,
               const RenderPart<R>* parts, const std::uint16_t* labels, const std::uint16_t* label_slot,
               const int* label_part) {
  fp.groups = groups;
  fp.group_count = int(c.groups.size());
  fp.planes = planes;
  fp.parts = parts;
  fp.part_colors = c.colored ? 1 : 0;
  fp.labels = labels;
  fp.label_slot = label_slot;
  fp.label_count = int(c.label_slot.size());
  fp.label_part = label_part;
}

template void set_parts<float>(FrameParams<float>&, const CompiledParts<float>&, const RenderGroup<float>*,
                               const RenderPlane<float>*, const RenderPart<float>*, const std::uint16_t*,
                               const std::uint16_t*, const int*);
template void set_parts<double>(FrameParams<double>&, const CompiledParts<double>&, const RenderGroup<double>*,
                                const RenderPlane<double>*, const RenderPart<double>*, const std::uint16_t*,
                                const std::uint16_t*, const int*);

}  // namespace cutaway
