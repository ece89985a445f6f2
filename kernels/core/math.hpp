// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
#pragma once

#include <cmath>
#include <cstdint>

#include "kernels/core/hd.hpp"

namespace cutaway {

template <class T>
struct Vec3 {
  T x{}, y{}, z{};
  CUTAWAY_HD Vec3() = default;
  CUTAWAY_HD constexpr Vec3(T x_, T y_, T z_) : x(x_), y(y_), z(z_) {}
  template <class U>
  CUTAWAY_HD explicit Vec3(const Vec3<U>& o) : x(T(o.x)), y(T(o.y)), z(T(o.z)) {}
  CUTAWAY_HD T operator[](int i) const { return i == 0 ? x : (i == 1 ? y : z); }
  CUTAWAY_HD T& operator[](int i) { return i == 0 ? x : (i == 1 ? y : z); }
};

using Vec3d = Vec3<double>;
using Vec3f = Vec3<float>;

template <class T> CUTAWAY_HD Vec3<T> operator+(Vec3<T> a, Vec3<T> b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
template <class T> CUTAWAY_HD Vec3<T> operator-(Vec3<T> a, Vec3<T> b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
template <class T> CUTAWAY_HD Vec3<T> operator-(Vec3<T> a) { return {-a.x, -a.y, -a.z}; }
template <class T> CUTAWAY_HD Vec3<T> operator*(Vec3<T> a, T s) { return {a.x * s, a.y * s, a.z * s}; }
template <class T> CUTAWAY_HD Vec3<T> operator*(T s, Vec3<T> a) { return {a.x * s, a.y * s, a.z * s}; }
template <class T> CUTAWAY_HD Vec3<T> operator/(Vec3<T> a, T s) { return {a.x / s, a.y / s, a.z / s}; }
template <class T> CUTAWAY_HD Vec3<T> mul(Vec3<T> a, Vec3<T> b) { return {a.x * b.x, a.y * b.y, a.z * b.z}; }
template <class T> CUTAWAY_HD T dot(Vec3<T> a, Vec3<T> b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
template <class T> CUTAWAY_HD Vec3<T> cross(Vec3<T> a, Vec3<T> b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
template <class T> CUTAWAY_HD T length(Vec3<T> a) {
  using std::sqrt;
  return sqrt(dot(a, a));
}
template <class T> CUTAWAY_HD Vec3<T> normalize(Vec3<T> a) {
  const T l = length(a);
  return l > T(0) ? a / l : a;
}

// Row-major 3x3 matrix; m[r][c].
template <class T>
struct Mat3 {
  T m[3][3]{};
  CUTAWAY_HD static Mat3 identity() {
    Mat3 r;
    r.m[0][0] = r.m[1][1] = r.m[2][2] = T(1);
    return r;
  }
  CUTAWAY_HD static Mat3 from_columns(Vec3<T> a, Vec3<T> b, Vec3<T> c) {
    Mat3 r;
    for (int i = 0; i < 3; ++i) {
      r.m[i][0] = a[i];
      r.m[i][1] = b[i];
      r.m[i][2] = c[i];
    }
    return r;
  }
  CUTAWAY_HD Vec3<T> column(int c) const { return {m[0][c], m[1][c], m[2][c]}; }
  template <class U>
  CUTAWAY_HD Mat3<U> cast() const {
    Mat3<U> r;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) r.m[i][j] = U(m[i][j]);
    return r;
  }
};

using Mat3d = Mat3<double>;
using Mat3f = Mat3<float>;

template <class T> CUTAWAY_HD Vec3<T> operator*(const Mat3<T>& a, Vec3<T> v) {
  return {a.m[0][0] * v.x + a.m[0][1] * v.y + a.m[0][2] * v.z,
          a.m[1][0] * v.x + a.m[1][1] * v.y + a.m[1][2] * v.z,
          a.m[2][0] * v.x + a.m[2][1] * v.y + a.m[2][2] * v.z};
}
template <class T> CUTAWAY_HD Mat3<T> operator*(const Mat3<T>& a, const Mat3<T>& b) {
  Mat3<T> r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r.m[i][j] = a.m[i][0] * b.m[0][j] + a.m[i][1] * b.m[1][j] + a.m[i][2] * b.m[2][j];
  return r;
}
template <class T> CUTAWAY_HD Mat3<T> transpose(const Mat3<T>& a) {
  Mat3<T> r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) r.m[i][j] = a.m[j][i];
  return r;
}
template <class T> CUTAWAY_HD T determinant(const Mat3<T>& a) {
  return a.m[0][0] * (a.m[1][1] * a.m[2][2] - a.m[1][2] * a.m[2][1]) -
         a.m[0][1] * (a.m[1][0] * a.m[2][2] - a.m[1][2] * a.m[2][0]) +
         a.m[0][2] * (a.m[1][0] * a.m[2][1] - a.m[1][1] * a.m[2][0]);
}
// Inverse; the caller checks that the determinant is not (near) zero.
template <class T> CUTAWAY_HD Mat3<T> inverse(const Mat3<T>& a) {
  const T d = determinant(a);
  Mat3<T> r;
  r.m[0][0] = (a.m[1][1] * a.m[2][2] - a.m[1][2] * a.m[2][1]) / d;
  r.m[0][1] = (a.m[0][2] * a.m[2][1] - a.m[0][1] * a.m[2][2]) / d;
  r.m[0][2] = (a.m[0][1] * a.m[1][2] - a.m[0][2] * a.m[1][1]) / d;
  r.m[1][0] = (a.m[1][2] * a.m[2][0] - a.m[1][0] * a.m[2][2]) / d;
  r.m[1][1] = (a.m[0][0] * a.m[2][2] - a.m[0][2] * a.m[2][0]) / d;
  r.m[1][2] = (a.m[0][2] * a.m[1][0] - a.m[0][0] * a.m[1][2]) / d;
  r.m[2][0] = (a.m[1][0] * a.m[2][1] - a.m[1][1] * a.m[2][0]) / d;
  r.m[2][1] = (a.m[0][1] * a.m[2][0] - a.m[0][0] * a.m[2][1]) / d;
  r.m[2][2] = (a.m[0][0] * a.m[1][1] - a.m[0][1] * a.m[1][0]) / d;
  return r;
}

// An affine map y = linear * x + offset.
template <class T>
struct Affine {
  Mat3<T> linear = Mat3<T>::identity();
  Vec3<T> offset{};
  CUTAWAY_HD Vec3<T> apply(Vec3<T> p) const { return linear * p + offset; }
  CUTAWAY_HD Vec3<T> apply_vector(Vec3<T> v) const { return linear * v; }
  template <class U>
  CUTAWAY_HD Affine<U> cast() const {
    return {linear.template cast<U>(), Vec3<U>(offset)};
  }
};

template <class T> CUTAWAY_HD Affine<T> inverse(const Affine<T>& a) {
  const Mat3<T> li = inverse(a.linear);
  return {li, -(li * a.offset)};
}

template <class T> CUTAWAY_HD T clamp(T v, T lo, T hi) { return v < lo ? lo : (v > hi ? hi : v); }
template <class T> CUTAWAY_HD T lerp(T a, T b, T t) { return a + (b - a) * t; }

}  // namespace cutaway
