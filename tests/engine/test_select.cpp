#include <doctest/doctest.h>

#include <array>
#include <cctype>
#include <random>
#include <string>

#include "mocap/engine/calibrate.hpp"
#include "mocap/engine/labeler.hpp"
#include "mocap/engine/select.hpp"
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

namespace {

/// Two rigid squares that no link joins, as two props are: each moves on its own.
Model two_unlinked_parts() {
  PartsSpec spec;
  spec.parts = {{"a", {"A1", "A2", "A3", "A4"}, {}}, {"b", {"B1", "B2", "B3", "B4"}, {}}};
  const Vec3 a[4] = {{0, 0, 0}, {130, 0, 0}, {20, 90, 0}, {50, 40, 110}};
  const Vec3 b[4] = {{0, 0, 0}, {80, 0, 0}, {0, 150, 0}, {40, 70, 60}};
  std::mt19937 rng(5);
  Trial t;
  t.labels = spec.labels();
  t.rate_hz = 100;
  for (int f = 0; f < 100; ++f) {
    const Pose pa = toy::random_pose(rng), pb = toy::random_pose(rng);
    for (const auto& p : a) t.samples.push_back(pa.apply(p));
    for (const auto& p : b) t.samples.push_back(pb.apply(p));
  }
  return calibrate(spec, {{"props", t}});
}

/// A candidate of `part` on `points` that fits its template exactly.
void add_candidate(CandidateSet& set, const Part& part, std::array<int, 4> points, double score) {
  Candidate& c = set.add(part.size());
  c.pose = Pose{};
  for (std::size_t s = 0; s < part.size(); ++s) {
    c.points[s] = points[s];
    c.positions[s] = part.shape[s];
  }
  c.observed = 4;
  c.score = score;
}

}  // namespace

TEST_CASE("parts no link joins are chosen for together where their best choices share points") {
  const Model model = two_unlinked_parts();
  REQUIRE(model.parts.size() == 2);
  REQUIRE(!model.pair_linked[1]);
  CHECK(model.part_group == std::vector<int>{0, 1});
  CHECK(toy::model().part_group == std::vector<int>{0, 0, 0});  // tip to lower to upper
  // Alone, each part's best candidate holds points 0-2. Together, the best is a's second
  // choice and b's first (3.5 + 4 against 4 + 3 the other way round).
  CandidateSet a, b;
  a.part = 0;
  b.part = 1;
  add_candidate(a, model.parts[0], {0, 1, 2, 3}, 4.0);
  add_candidate(a, model.parts[0], {4, 5, 6, 7}, 3.5);
  add_candidate(b, model.parts[1], {0, 1, 2, 8}, 4.0);
  add_candidate(b, model.parts[1], {9, 10, 11, 12}, 3.0);
  std::vector<Vec3> points(13, Vec3{1, 2, 3});
  const Cloud cloud{points.data(), points.size()};
  Labeling out;
  SelectScratch scratch;
  select(model, cloud, {&a, &b}, nullptr, out, scratch);
  for (int s = 0; s < 4; ++s) {
    CHECK(out.markers[static_cast<std::size_t>(model.find_marker("A1") + s)].point == 4 + s);
  }
  const int b_points[4] = {0, 1, 2, 8};
  for (int s = 0; s < 4; ++s) {
    CHECK(out.markers[static_cast<std::size_t>(model.find_marker("B1") + s)].point == b_points[s]);
  }

  // When the best choices share no point, each part keeps its own.
  CandidateSet c;
  c.part = 1;
  add_candidate(c, model.parts[1], {9, 10, 11, 12}, 4.0);
  add_candidate(c, model.parts[1], {0, 1, 2, 8}, 3.0);
  select(model, cloud, {&a, &c}, nullptr, out, scratch);
  CHECK(out.markers[static_cast<std::size_t>(model.find_marker("A1"))].point == 0);
  CHECK(out.markers[static_cast<std::size_t>(model.find_marker("B1"))].point == 9);
}

TEST_CASE("a point another reading fits almost as well is left unlabeled and flagged ambiguous") {
  const Model model = two_unlinked_parts();
  const auto a1 = static_cast<std::size_t>(model.find_marker("A1"));
  const auto b1 = static_cast<std::size_t>(model.find_marker("B1"));
  std::vector<Vec3> points(13, Vec3{1, 2, 3});
  const Cloud cloud{points.data(), points.size()};
  Labeling out;
  SelectScratch scratch;
  CandidateSet b;
  b.part = 1;
  add_candidate(b, model.parts[1], {9, 10, 11, 12}, 4.0);
  // A's two readings differ only in which of points 2 and 3 is A3 and which A4.
  for (const double second : {3.95, 3.0}) {
    CAPTURE(second);
    CandidateSet a;
    a.part = 0;
    add_candidate(a, model.parts[0], {0, 1, 2, 3}, 4.0);
    add_candidate(a, model.parts[0], {0, 1, 3, 2}, second);
    select(model, cloud, {&a, &b}, nullptr, out, scratch);
    for (std::size_t s = 0; s < 2; ++s) {
      CHECK(out.markers[a1 + s].status == MarkerStatus::observed);
      CHECK(out.markers[a1 + s].source == MarkerSource::fit);
      CHECK(out.markers[a1 + s].confidence >= 0.9f);
    }
    // B has no other reading: full confidence for its 4 markers.
    CHECK(out.markers[b1].confidence >= 0.9f);
    if (second > 3.9) {
      for (std::size_t s = 2; s < 4; ++s) {
        CHECK(out.markers[a1 + s].status == MarkerStatus::missing);
        CHECK(out.markers[a1 + s].source == MarkerSource::ambiguous);
        CHECK(out.markers[a1 + s].point == -1);
        CHECK(out.markers[a1 + s].confidence == 0.f);
      }
      CHECK(out.unlabeled == std::vector<int>{2, 3, 4, 5, 6, 7, 8});
    } else {
      // A clear margin: labeled, but less trusted than the markers no reading disputes.
      for (std::size_t s = 2; s < 4; ++s) {
        CHECK(out.markers[a1 + s].status == MarkerStatus::observed);
        CHECK(out.markers[a1 + s].confidence > 0.5f);
        CHECK(out.markers[a1 + s].confidence < out.markers[a1].confidence);
      }
    }
  }
}

TEST_CASE("every label says what placed it, and estimates from old hints become missing") {
  const Model model = toy::model();
  const Trial t = toy::trial(1, 21);
  std::vector<int> truth;
  const auto first = reversed_frame(t, 0, truth);
  Labeler labeler(model);
  labeler.label(first);
  // Then U2 and U3 hidden for 12 frames, everything moving 2 mm a frame: upper is kept from the
  // previous frames' pose, its hidden markers estimated from it until that hint is 10 frames old.
  for (int k = 1; k <= 13; ++k) {
    CAPTURE(k);
    const bool hidden = k <= 12;
    std::vector<Vec3> next;
    for (std::size_t i = 0; i < first.size(); ++i) {
      if (hidden && (truth[i] == 1 || truth[i] == 2)) continue;
      next.push_back(first[i] + Vec3{2.0 * k, 0, 0});
    }
    const Labeling& l = labeler.label(next);
    for (const auto& m : l.markers) {
      if (m.status == MarkerStatus::missing) {
        CHECK(m.confidence == 0.f);
        continue;
      }
      CHECK(m.confidence > 0.f);
      CHECK(m.confidence <= 1.f);
      CHECK(m.source != MarkerSource::none);
      CHECK(m.source != MarkerSource::ambiguous);
    }
    for (std::size_t m = 4; m < 8; ++m) CHECK(l.markers[m].source == MarkerSource::fit);
    if (!hidden) {
      // Seen again: fitted, and moving from where the withheld estimate had it.
      CHECK(l.markers[1].source == MarkerSource::fit);
      CHECK(l.markers[1].status == MarkerStatus::observed);
      CHECK(is_finite(l.markers[1].velocity));
      continue;
    }
    CHECK(l.parts[0].from_hint);
    CHECK(l.parts[0].hint_age == k);
    CHECK(l.markers[0].source == MarkerSource::hint);
    CHECK(l.markers[0].status == MarkerStatus::observed);
    if (k <= 10) {
      CHECK(l.markers[1].status == MarkerStatus::estimated);
      CHECK(l.markers[1].source == MarkerSource::hint);
    } else {
      CHECK(l.markers[1].status == MarkerStatus::missing);
      CHECK(!is_finite(l.markers[1].position));
      CHECK(is_finite(l.markers[1].withheld));
    }
  }
}

namespace {

/// Two bodies that wear one marker set, "X:" and "Y:" (parts x_a ... y_c): a chain of three
/// rigid parts a - b - c, each linked to the next, bending at two hinges. Y is 1500 mm away
/// and moves on its own; without `second`, X alone.
struct Chains {
  Model model;
  Trial trial;
};

Chains two_chains(bool second = true) {
  const Vec3 shapes[3][4] = {{{0, 0, 0}, {110, 15, 0}, {35, 85, 10}, {60, 30, -140}},
                             {{0, 20, 30}, {95, -25, 10}, {25, 65, 75}, {55, 0, 150}},
                             {{0, 0, 0}, {70, 40, 5}, {-30, 55, 40}, {20, -10, 95}}};
  const Vec3 hinge_ab{60, 30, -160}, hinge_bc{55, 0, 170};
  const char* names = "abc";
  Chains out;
  PartsSpec spec;
  for (const std::string who : {"X", "Y"}) {
    if (who == "Y" && !second) break;
    auto marker = [&](int part, int k) { return who + ":" + names[part] + std::to_string(k); };
    for (int p = 0; p < 3; ++p) {
      PartSpec part;
      part.name = std::string(1, static_cast<char>(std::tolower(who[0]))) + "_" + names[p];
      for (int k = 1; k <= 4; ++k) {
        part.markers.push_back(marker(p, k));
        out.trial.labels.push_back(marker(p, k));
      }
      if (p > 0) part.links.push_back(marker(p - 1, 4));
      if (p < 2) part.links.push_back(marker(p + 1, 1));
      spec.parts.push_back(part);
    }
  }
  out.trial.rate_hz = 100;
  std::mt19937 rng_x(1), rng_y(2);
  std::uniform_real_distribution<double> angle(-0.5, 0.5);
  auto bend = [](double a) {
    Mat3 r;
    r.m = {1, 0, 0, 0, std::cos(a), -std::sin(a), 0, std::sin(a), std::cos(a)};
    return r;
  };
  for (std::size_t f = 0; f < 200; ++f) {
    for (std::mt19937* rng : {&rng_x, &rng_y}) {
      if (rng == &rng_y && !second) break;
      const Pose a = toy::random_pose(*rng);
      const Mat3 ab = bend(angle(*rng)), bc = bend(angle(*rng));
      const Vec3 shift = rng == &rng_y ? Vec3{1500, 0, 0} : Vec3{0, 0, 0};
      for (const Vec3& s : shapes[0]) out.trial.samples.push_back(a.apply(s) + shift);
      for (const Vec3& s : shapes[1])
        out.trial.samples.push_back(a.apply(hinge_ab + ab * s) + shift);
      for (const Vec3& s : shapes[2])
        out.trial.samples.push_back(a.apply(hinge_ab + ab * (hinge_bc + bc * s)) + shift);
    }
  }
  out.model = calibrate(spec, {{"chains", out.trial}});
  return out;
}

}  // namespace

TEST_CASE("two subjects of one marker set: pieces seen apart are named only where the past says") {
  const Chains chains = two_chains();
  const Model& model = chains.model;
  for (const char* name : {"x_a", "x_b", "x_c"}) {
    const auto& copies = model.subject_twins[static_cast<std::size_t>(model.find_part(name))];
    REQUIRE(copies.size() == 1);
    CHECK(model.parts[static_cast<std::size_t>(copies[0])].name == std::string("y_") + (name + 2));
  }
  // The last frame with both b parts hidden, and one marker of X's c: each body is seen as two
  // pieces, a and c, that no link joins.
  const std::size_t f = 199;
  std::vector<Vec3> points;
  std::vector<int> truth;
  for (std::size_t m = 0; m < model.marker_count(); ++m) {
    const std::string& label = model.markers[m];
    if (label[2] == 'b' || label == "X:c2") continue;
    points.push_back(chains.trial.at(f, m));
    truth.push_back(static_cast<int>(m));
  }
  // Which body each labeled marker sits on (0 X, 1 Y), -1 if not labeled.
  auto body_of = [&](const Labeling& l, const std::string& label) {
    const int p = l.markers[static_cast<std::size_t>(model.find_marker(label))].point;
    return p < 0 ? -1
           : model.markers[static_cast<std::size_t>(truth[static_cast<std::size_t>(p)])][0] == 'X'
               ? 0
               : 1;
  };
  SUBCASE("with no past, the heavier pieces name the bodies and the others are left unlabeled") {
    Labeler labeler(model);
    const Labeling& l = labeler.label(points);
    // Either naming of the two bodies is right, but one naming for both a parts.
    const int x = body_of(l, "X:a1");
    REQUIRE(x >= 0);
    for (int k = 1; k <= 4; ++k) {
      CHECK(body_of(l, "X:a" + std::to_string(k)) == x);
      CHECK(body_of(l, "Y:a" + std::to_string(k)) == 1 - x);
    }
    for (const std::string who : {"X:c", "Y:c"}) {
      for (int k = 1; k <= 4; ++k) {
        const MarkerLabel& m =
            l.markers[static_cast<std::size_t>(model.find_marker(who + std::to_string(k)))];
        CHECK(m.status == MarkerStatus::missing);
        CHECK(m.source == MarkerSource::ambiguous);
      }
    }
    CHECK(!l.parts[static_cast<std::size_t>(model.find_part("x_c"))].found);
    CHECK(!l.parts[static_cast<std::size_t>(model.find_part("y_c"))].found);
    CHECK(l.unlabeled.size() == 7);  // the c markers seen
  }
  SUBCASE("after a frame that saw each body whole, every piece keeps its body's name") {
    // The same poses a frame earlier, 4 mm away: the past predicts every marker.
    Labeler labeler(model);
    std::vector<Vec3> whole;
    for (std::size_t m = 0; m < model.marker_count(); ++m)
      whole.push_back(chains.trial.at(f, m) - Vec3{4, 0, 0});
    labeler.label(whole);
    const Labeling& l = labeler.label(points);
    for (const std::string who : {"X:", "Y:"}) {
      const int body = who == "X:" ? 0 : 1;
      for (const char part : {'a', 'c'}) {
        for (int k = 1; k <= 4; ++k) {
          const std::string label = who + part + std::to_string(k);
          if (label == "X:c2") continue;
          CAPTURE(label);
          CHECK(body_of(l, label) == body);
        }
      }
    }
  }
}

TEST_CASE("two parts too far apart for the chain between them are both left unlabeled") {
  const Chains chain = two_chains(false);
  const Model& model = chain.model;
  CHECK(model.subject_twins[0].empty());  // one subject: nothing to tell apart
  // The last frame without the middle part, the end part where the frame has it or 1 m away
  // (farther from the first part than the middle part could ever hold it).
  for (const double away : {0.0, 1000.0}) {
    CAPTURE(away);
    std::vector<Vec3> points;
    for (std::size_t m = 0; m < model.marker_count(); ++m) {
      const std::string& label = model.markers[m];
      if (label[2] == 'b') continue;
      points.push_back(chain.trial.at(199, m) + Vec3{0, 0, label[2] == 'c' ? away : 0.0});
    }
    Labeler labeler(model);
    const Labeling& l = labeler.label(points);
    for (const char* part : {"x_a", "x_c"}) {
      CAPTURE(part);
      const Part& p = model.parts[static_cast<std::size_t>(model.find_part(part))];
      for (const int m : p.markers) {
        const MarkerLabel& label = l.markers[static_cast<std::size_t>(m)];
        if (away == 0.0) {
          CHECK(label.status == MarkerStatus::observed);
        } else {
          // One of the two is wrong and nothing tells which: neither is published.
          CHECK(label.status == MarkerStatus::missing);
          CHECK(label.source == MarkerSource::ambiguous);
        }
      }
    }
    CHECK(l.unlabeled.size() == (away == 0.0 ? 0u : 8u));
  }
}
