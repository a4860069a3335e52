#include <doctest/doctest.h>

#include "mocap/labeler.hpp"
#include "toy_body.hpp"

using namespace mocap;

namespace {

std::vector<Vec3> reversed_frame(const Trial& t, std::size_t f, std::vector<int>& truth) {
  std::vector<Vec3> pts;
  truth.clear();
  for (std::size_t m = t.marker_count(); m-- > 0;) {
    if (!t.seen(f, m)) continue;
    pts.push_back(t.at(f, m));
    truth.push_back(static_cast<int>(m));
  }
  return pts;
}

}  // namespace

TEST_CASE("selection labels every marker, the loose one through its links") {
  const Model model = toy::model();
  const Trial t = toy::trial(20, 5);
  Labeler labeler(model);
  std::vector<int> truth;
  for (std::size_t f = 0; f < t.frame_count(); ++f) {
    auto pts = reversed_frame(t, f, truth);
    pts.push_back({0, 0, 5000});  // a ghost far away stays unlabeled
    const Labeling& l = labeler.label(pts);
    for (std::size_t m = 0; m < model.marker_count(); ++m) {
      REQUIRE(l.markers[m].point >= 0);
      CHECK(truth[static_cast<std::size_t>(l.markers[m].point)] == static_cast<int>(m));
      CHECK(l.markers[m].status == MarkerStatus::observed);
    }
    CHECK(l.unlabeled == std::vector<int>{static_cast<int>(pts.size() - 1)});
    for (const auto& p : l.parts) CHECK(p.found);
  }
}

TEST_CASE("a point is never given two labels") {
  const Model model = toy::model();
  Trial t = toy::trial(30, 6);
  // Hide U4 and put a ghost where a mistaken search could take it for either part.
  Labeler labeler(model);
  std::vector<int> truth;
  for (std::size_t f = 0; f < t.frame_count(); ++f) {
    t.at(f, 3) = nan_vec();
    auto pts = reversed_frame(t, f, truth);
    const Labeling& l = labeler.label(pts);
    std::vector<int> uses(pts.size(), 0);
    for (const auto& m : l.markers) {
      if (m.point >= 0) ++uses[static_cast<std::size_t>(m.point)];
    }
    for (int u : uses) CHECK(u <= 1);
    CHECK(l.markers[3].status == MarkerStatus::estimated);
  }
}

TEST_CASE("a broken link range rejects the combination") {
  Model model = toy::model();
  for (auto& r : model.link_ranges) {
    r.min_mm = 1e5;  // no distance can satisfy it
    r.max_mm = 2e5;
  }
  const Trial t = toy::trial(1, 9);
  std::vector<int> truth;
  const auto pts = reversed_frame(t, 0, truth);
  Labeler labeler(model);
  const Labeling& l = labeler.label(pts);
  // Upper and lower are linked: both together can never be chosen, one alone can.
  CHECK(l.parts[0].found != l.parts[1].found);
  CHECK(!l.parts[2].found);
}

TEST_CASE("a part seen on two markers is kept from the previous frame") {
  const Model model = toy::model();
  const Trial t = toy::trial(1, 21);
  std::vector<int> truth;
  const auto first = reversed_frame(t, 0, truth);
  Labeler labeler(model);
  labeler.label(first);
  // The next frame: everything moved 4 mm, and U2 and U3 hidden.
  std::vector<Vec3> next;
  std::vector<int> next_truth;
  for (std::size_t i = 0; i < first.size(); ++i) {
    if (truth[i] == 1 || truth[i] == 2) continue;
    next.push_back(first[i] + Vec3{4, 0, 0});
    next_truth.push_back(truth[i]);
  }
  const Labeling& l = labeler.label(next);
  for (int m : {0, 3}) {
    REQUIRE(l.markers[static_cast<std::size_t>(m)].point >= 0);
    CHECK(next_truth[static_cast<std::size_t>(l.markers[static_cast<std::size_t>(m)].point)] == m);
  }
  CHECK(l.parts[0].found);
  CHECK(l.parts[0].from_hint);
  CHECK(l.markers[1].status == MarkerStatus::estimated);
  CHECK(distance(l.markers[1].position, t.at(0, 1) + Vec3{4, 0, 0}) < 5.0);
  for (std::size_t m = 4; m < model.marker_count(); ++m) {
    REQUIRE(l.markers[m].point >= 0);
    CHECK(next_truth[static_cast<std::size_t>(l.markers[m].point)] == static_cast<int>(m));
  }
}

TEST_CASE("without a previous frame two markers are labeled only when unambiguous") {
  const Model model = toy::model();
  const Trial t = toy::trial(1, 22);
  std::vector<int> truth;
  auto pts = reversed_frame(t, 0, truth);
  std::vector<Vec3> kept;
  std::vector<int> kept_truth;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    if (truth[i] == 1 || truth[i] == 2) continue;  // upper seen on U1 and U4 only
    kept.push_back(pts[i]);
    kept_truth.push_back(truth[i]);
  }
  Labeler labeler(model);
  const Labeling& l = labeler.label(kept);
  CHECK(!l.parts[0].found);  // two points do not fix a pose
  for (std::size_t m = 0; m < model.marker_count(); ++m) {
    if (l.markers[m].point < 0) continue;
    CHECK(kept_truth[static_cast<std::size_t>(l.markers[m].point)] == static_cast<int>(m));
  }
}
