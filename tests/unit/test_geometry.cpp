#include <doctest/doctest.h>

#include <cmath>

#include "mocap/geometry.hpp"

using namespace mocap;

namespace {

Pose known_pose() {
  Pose p;
  const double half = 0.6;  // 1.2 rad about a tilted axis
  const double ax = 0.48, ay = 0.6, az = 0.64;
  p.rotation = to_matrix(
      Quat{std::cos(half), ax * std::sin(half), ay * std::sin(half), az * std::sin(half)});
  p.translation = {120, -45, 900};
  return p;
}

}  // namespace

TEST_CASE("fit_rigid recovers a known pose") {
  const Vec3 from[5] = {{0, 0, 0}, {100, 0, 0}, {0, 80, 0}, {10, 20, 60}, {-40, 30, 15}};
  const Pose truth = known_pose();
  Vec3 to[5];
  for (int i = 0; i < 5; ++i) to[i] = truth.apply(from[i]);
  const Pose fit = fit_rigid(from, to, 5);
  CHECK(rms_residual(fit, from, to, 5) < 1e-9);
  CHECK(fit.rotation.determinant() == doctest::Approx(1.0));
}

TEST_CASE("fit_triangle agrees with fit_rigid on three points") {
  const Vec3 from[3] = {{0, 0, 0}, {100, 0, 0}, {30, 70, 0}};
  const Pose truth = known_pose();
  // Perturb the target so the fit is a real least-squares problem.
  Vec3 to[3] = {truth.apply(from[0]) + Vec3{2, -1, 0.5}, truth.apply(from[1]) + Vec3{-1, 1.5, 0},
                truth.apply(from[2]) + Vec3{0.5, 0, -2}};
  const Pose a = fit_rigid(from, to, 3), b = fit_triangle(from, to);
  CHECK(rms_residual(b, from, to, 3) ==
        doctest::Approx(rms_residual(a, from, to, 3)).epsilon(1e-6));
  for (int i = 0; i < 3; ++i) CHECK(distance(a.apply(from[i]), b.apply(from[i])) < 1e-6);
}

TEST_CASE("quaternions and matrices convert both ways") {
  const Pose p = known_pose();
  const Quat q = to_quaternion(p.rotation);
  const Mat3 back = to_matrix(q);
  for (int i = 0; i < 9; ++i)
    CHECK(back.m[static_cast<std::size_t>(i)] ==
          doctest::Approx(p.rotation.m[static_cast<std::size_t>(i)]));
  CHECK(q.w >= 0);
}
