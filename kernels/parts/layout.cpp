// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#include "kernels/parts/layout.hpp"

#include <algorithm>
#include <cmath>

#include "kernels/core/error.hpp"

namespace cutaway {

namespace {

bool finite(const Vec3d& v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

void in_range(double v, double lo, double hi, const char* name) {
  if (!(v >= lo && v <= hi))
    throw InvalidArgument(std::string("layout.") + name + ": must be in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
}

// Unit vector from b to a, softened: for |a - b| below `eps` the fallback direction of `index`.
Vec3d away(const Vec3d& a, const Vec3d& b, double eps, int index) {
  const Vec3d d = a - b;
  const double r = length(d);
  if (r < eps) return fallback_direction(index);
  return d / r;
}

Vec3d constrain(const LayoutBody& b, const Vec3d& f) {
  switch (b.constraint) {
    case Constraint::None: return f;
    case Constraint::Pinned: return {0, 0, 0};
    case Constraint::Axis: {
      const Vec3d a = normalize(b.direction);
      return a * dot(f, a);
    }
    case Constraint::Plane: {
      const Vec3d n = normalize(b.direction);
      return f - n * dot(f, n);
    }
  }
  return f;
}

}  // namespace

Vec3d fallback_direction(int index) {
  const double golden = 2.39996322972865332;  // pi (3 - sqrt 5)
  const double z = 1 - 2 * (double(index % 1024) + 0.5) / 1024;
  const double r = std::sqrt(std::max(0.0, 1 - z * z));
  const double phi = golden * double(index);
  return {r * std::cos(phi), r * std::sin(phi), z};
}

void validate(const LayoutProblem& p) {
  in_range(p.k.distance, 0, 2, "distance");
  in_range(p.k.view, 0, 10, "view");
  in_range(p.k.spacing, 0, 10, "spacing");
  in_range(p.k.ret, 0.25, 10, "return");
  in_range(p.k.progress, 0, 1, "progress");
  if (!(p.scale > 0) || !std::isfinite(p.scale)) throw InvalidArgument("layout.scale: must be positive");
  if (p.selected < -1 || p.selected >= int(p.bodies.size())) throw InvalidArgument("layout.selected: no such part");
  if (p.bodies.size() > 4096) throw InvalidArgument("layout: at most 4096 parts");
  if (!finite(p.volume_center) || !finite(p.eye)) throw InvalidArgument("layout: centre and eye must be finite");
  for (const auto& b : p.bodies) {
    if (!finite(b.rest_center) || !(b.radius >= 0) || !std::isfinite(b.radius))
      throw InvalidArgument("layout: part centres and radii must be finite, radii >= 0");
    if (b.constraint == Constraint::Axis || b.constraint == Constraint::Plane)
      if (!(length(b.direction) > 0) || !finite(b.direction)) throw InvalidArgument("layout: constraint direction must be non-zero");
  }
}

namespace {

// The layout minimises an energy; each force of docs/LAYOUT.md is minus its gradient:
//   explosion + return:  k_r/2 |x_i - e_i|^2, e_i = k_e f R (direction of rest_i from the centre)
//   spacing:             k_s f/2 overlap_ij^2 for each pair of overlapping bounding spheres
//   viewing:             k_v f/2 taper_i (reach_i - dperp_i)^2 for parts in front of the selection
// The energy is continuous and bounded below, so gradient steps with a backtracking line search
// decrease it monotonically and converge for every coefficient: no oscillation by construction.
struct Energy {
  const LayoutProblem& p;
  std::vector<Vec3d> target;  // e_i
  double f, R, eps;

  double operator()(const std::vector<Vec3d>& x, std::vector<Vec3d>* grad) const {
    const std::size_t n = x.size();
    double e = 0;
    if (grad) grad->assign(n, Vec3d{0, 0, 0});
    auto add = [&](std::size_t i, const Vec3d& g) {
      if (grad) (*grad)[i] = (*grad)[i] + g;
    };
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3d d = x[i] - target[i];
      e += 0.5 * p.k.ret * dot(d, d);
      add(i, d * p.k.ret);
    }
    const auto pos = [&](std::size_t i) { return p.bodies[i].rest_center + x[i]; };
    if (p.k.spacing > 0) {
      const double ks = p.k.spacing * f, gap = 0.02 * R * f;
      for (std::size_t i = 0; i < n; ++i)
        for (std::size_t j = i + 1; j < n; ++j) {
          const Vec3d a = pos(i), b = pos(j);
          const double overlap = p.bodies[i].radius + p.bodies[j].radius + gap - length(a - b);
          if (overlap <= 0) continue;
          e += 0.5 * ks * overlap * overlap;
          const Vec3d u = away(a, b, eps, int(i * 7919 + j));
          add(i, u * (-ks * overlap));
          add(j, u * (ks * overlap));
        }
    }
    if (p.k.view > 0 && p.selected >= 0) {
      const std::size_t s = std::size_t(p.selected);
      const Vec3d target_point = pos(s);
      const Vec3d line = target_point - p.eye;
      const double len = length(line);
      if (len > eps) {
        const Vec3d u = line / len;
        const double kv = p.k.view * f;
        for (std::size_t i = 0; i < n; ++i) {
          if (i == s) continue;
          const Vec3d q = pos(i) - p.eye;
          const double along = dot(q, u);
          if (along <= 0 || along >= len) continue;
          const double taper = std::min({1.0, along / (0.1 * len), (len - along) / (0.1 * len)});
          const Vec3d perp = q - u * along;
          const double dperp = length(perp), reach = p.bodies[i].radius + p.bodies[s].radius;
          if (dperp >= reach) continue;
          const double w = reach - dperp;
          e += 0.5 * kv * taper * w * w;
          // Sideways only (the sight line is held fixed in the gradient): push off the line.
          const Vec3d side = dperp > eps ? perp / dperp : normalize(cross(u, fallback_direction(int(i))));
          add(i, side * (-kv * taper * w));
        }
      }
    }
    return e;
  }
};

}  // namespace

LayoutResult solve_layout(const LayoutProblem& p, const std::vector<Vec3d>* start, int max_iterations, double tolerance) {
  validate(p);
  const std::size_t n = p.bodies.size();
  LayoutResult r;
  r.offsets.assign(n, Vec3d{0, 0, 0});
  const double f = p.k.progress;
  if (n == 0 || f == 0) {  // at rest: exactly zero, no iteration
    r.converged = true;
    return r;
  }
  if (start && start->size() == n) r.offsets = *start;
  Energy E{p, std::vector<Vec3d>(n), f, p.scale, 1e-6 * p.scale};
  const Vec3d center = p.selected >= 0 ? p.bodies[std::size_t(p.selected)].rest_center : p.volume_center;
  for (std::size_t i = 0; i < n; ++i)
    if (int(i) != p.selected)
      E.target[i] = away(p.bodies[i].rest_center, center, E.eps, int(i)) * (p.k.distance * f * p.scale);
  // Constraints act on the gradient (and so on every step): axis and plane projections, pins.
  auto gradient = [&](const std::vector<Vec3d>& x, std::vector<Vec3d>& g) {
    const double e = E(x, &g);
    for (std::size_t i = 0; i < n; ++i) g[i] = constrain(p.bodies[i], g[i]);
    return e;
  };
  auto dotv = [](const std::vector<Vec3d>& a, const std::vector<Vec3d>& b) {
    double s = 0;
    for (std::size_t i = 0; i < a.size(); ++i) s += dot(a[i], b[i]);
    return s;
  };
  // L-BFGS with a backtracking (Armijo) line search: the energy never increases.
  constexpr int kMemory = 8;
  std::vector<std::vector<Vec3d>> S, Y;
  std::vector<double> rho;
  std::vector<Vec3d> g(n), gn(n), d(n), trial(n);
  double e = gradient(r.offsets, g);
  r.energies.push_back(e);
  // A force g left on a part means it is about g / k from its minimum, k the stiffest term.
  const double gscale = std::max({p.k.ret, p.k.spacing * f, p.k.view * f}) * p.scale;
  const double max_move = 0.25 * p.scale;
  for (int it = 0; it < max_iterations; ++it) {
    double gmax = 0;
    for (const auto& v : g) gmax = std::max(gmax, length(v));
    r.residual = gmax / gscale;
    if (r.residual < tolerance) {
      r.converged = true;
      break;
    }
    // Two-loop recursion: d = -H g.
    std::vector<Vec3d> q = g;
    std::vector<double> alpha(S.size());
    for (int k = int(S.size()) - 1; k >= 0; --k) {
      alpha[std::size_t(k)] = rho[std::size_t(k)] * dotv(S[std::size_t(k)], q);
      for (std::size_t i = 0; i < n; ++i) q[i] = q[i] - Y[std::size_t(k)][i] * alpha[std::size_t(k)];
    }
    const double gamma = S.empty() ? 1.0 / p.k.ret : dotv(S.back(), Y.back()) / dotv(Y.back(), Y.back());
    for (auto& v : q) v = v * gamma;
    for (std::size_t k = 0; k < S.size(); ++k) {
      const double beta = rho[k] * dotv(Y[k], q);
      for (std::size_t i = 0; i < n; ++i) q[i] = q[i] + S[k][i] * (alpha[k] - beta);
    }
    for (std::size_t i = 0; i < n; ++i) d[i] = constrain(p.bodies[i], -q[i]);
    double slope = dotv(g, d);
    if (!(slope < 0)) {  // not a descent direction: fall back to steepest descent
      for (std::size_t i = 0; i < n; ++i) d[i] = -g[i] / p.k.ret;
      slope = dotv(g, d);
      S.clear(), Y.clear(), rho.clear();
    }
    double dmax = 0;
    for (const auto& v : d) dmax = std::max(dmax, length(v));
    double t = std::min(1.0, max_move / std::max(dmax, 1e-300));
    double et = e;
    bool ok = false;
    for (int tries = 0; tries < 50; ++tries, t *= 0.5) {
      for (std::size_t i = 0; i < n; ++i) trial[i] = r.offsets[i] + d[i] * t;
      et = E(trial, nullptr);
      if (et <= e + 1e-4 * t * slope) {
        ok = true;
        break;
      }
    }
    if (!ok) {  // no decrease at any step: a minimum to rounding
      r.converged = true;
      break;
    }
    const double en = gradient(trial, gn);
    std::vector<Vec3d> s(n), y(n);
    for (std::size_t i = 0; i < n; ++i) s[i] = trial[i] - r.offsets[i], y[i] = gn[i] - g[i];
    const double sy = dotv(s, y);
    if (sy > 1e-12 * std::sqrt(dotv(s, s) * dotv(y, y))) {
      S.push_back(std::move(s));
      Y.push_back(std::move(y));
      rho.push_back(1.0 / sy);
      if (S.size() > kMemory) S.erase(S.begin()), Y.erase(Y.begin()), rho.erase(rho.begin());
    }
    r.offsets.swap(trial);
    g.swap(gn);
    e = en;
    r.iterations = it + 1;
    r.energies.push_back(e);
  }
  for (std::size_t i = 0; i < n; ++i)
    if (p.bodies[i].constraint == Constraint::Pinned) r.offsets[i] = Vec3d{0, 0, 0};
  return r;
}

std::vector<Vec3d> animate(const std::vector<Vec3d>& from, const std::vector<Vec3d>& to, double t, double duration) {
  std::vector<Vec3d> out = to;
  if (from.size() != to.size() || !(duration > 0)) return out;
  const double u = std::clamp(t / duration, 0.0, 1.0);
  const double s = u * u * (3 - 2 * u);  // smoothstep: zero velocity at both ends
  for (std::size_t i = 0; i < to.size(); ++i) out[i] = from[i] + (to[i] - from[i]) * s;
  return out;
}

}  // namespace cutaway
