#include <doctest/doctest.h>

#include <algorithm>
#include <cstdint>
#include <vector>

#include "mocap/engine/calibrate.hpp"
#include "mocap/engine/search.hpp"
#include "mocap/engine/trial.hpp"
#include "toy_body.hpp"

using namespace mocap;

namespace {

struct Frame {
  std::vector<Vec3> points;
  std::vector<int> truth;  // model marker per point, -1 ghost
};

/// Frame f of a fresh toy trial, reversed (so order carries no information), minus `drop`.
Frame frame_of(std::size_t f, std::vector<int> drop = {}, std::vector<Vec3> ghosts = {}) {
  const Trial t = toy::trial(f + 1, 77);
  Frame out;
  for (std::size_t m = t.marker_count(); m-- > 0;) {
    if (std::find(drop.begin(), drop.end(), static_cast<int>(m)) != drop.end()) continue;
    out.points.push_back(t.at(f, m));
    out.truth.push_back(static_cast<int>(m));
  }
  for (const auto& g : ghosts) {
    out.points.push_back(g);
    out.truth.push_back(-1);
  }
  return out;
}

bool matches_truth(const Model& model, int part, const Candidate& c, const Frame& fr) {
  const Part& p = model.parts[static_cast<std::size_t>(part)];
  for (std::size_t s = 0; s < p.size(); ++s) {
    if (c.points[s] >= 0 && fr.truth[static_cast<std::size_t>(c.points[s])] != p.markers[s])
      return false;
  }
  return true;
}

}  // namespace

TEST_CASE("the best candidate of each rigid part is the true placement") {
  const Model model = toy::model();
  for (std::size_t f : {0u, 5u, 9u}) {
    const Frame fr = frame_of(f, {}, {{0, 0, 1000}, {50, 50, 1050}});
    DistanceTable table;
    table.build(fr.points.data(), fr.points.size(), longest_seed_side(model));
    for (int part = 0; part < 2; ++part) {
      CandidateSet set;
      search_part(model, part, {fr.points.data(), fr.points.size()}, table, set);
      REQUIRE(!set.empty());
      CHECK(set[0].observed == 4);
      CHECK(matches_truth(model, part, set[0], fr));
      CHECK(set[0].residual_mm < 1e-3);
      for (std::size_t i = 1; i < set.size(); ++i) CHECK(set[i].score <= set[i - 1].score);
    }
  }
}

TEST_CASE("three seen markers place a part and the fourth is estimated") {
  const Model model = toy::model();
  const Trial t = toy::trial(4, 77);
  const Frame fr = frame_of(3, {1});  // U2 hidden
  DistanceTable table;
  table.build(fr.points.data(), fr.points.size(), longest_seed_side(model));
  CandidateSet set;
  search_part(model, 0, {fr.points.data(), fr.points.size()}, table, set);
  REQUIRE(!set.empty());
  const Candidate& c = set[0];
  CHECK(c.observed == 3);
  CHECK(c.points[1] == -1);
  CHECK(distance(c.positions[1], t.at(3, 1)) < 1e-3);
}

TEST_CASE("loose groups and too few points give no candidates") {
  const Model model = toy::model();
  const Frame fr = frame_of(0);
  DistanceTable table;
  table.build(fr.points.data(), fr.points.size(), longest_seed_side(model));
  CandidateSet set;
  search_part(model, 2, {fr.points.data(), fr.points.size()}, table, set);
  CHECK(set.empty());
  table.build(fr.points.data(), 2, longest_seed_side(model));
  search_part(model, 0, {fr.points.data(), 2}, table, set);
  CHECK(set.empty());
}

TEST_CASE("a copy of three markers elsewhere is a candidate only while the part is not whole") {
  const Model model = toy::model();
  const Part& upper = model.parts[0];
  const Trial t = toy::trial(4, 77);
  // The first seed's three markers again, 600 mm away, with nothing where the fourth would be.
  const SeedTriangle& seed = upper.seeds[0];
  const Vec3 shift{600, 0, 0};
  std::vector<Vec3> copy;
  for (const int s : {seed.a, seed.b, seed.c}) {
    copy.push_back(t.at(3, static_cast<std::size_t>(upper.markers[static_cast<std::size_t>(s)])) +
                   shift);
  }
  const int fourth = 6 - seed.a - seed.b - seed.c;
  auto holds_copy = [](const CandidateSet& set, const Frame& fr) {
    for (std::size_t i = 0; i < set.size(); ++i) {
      for (const int p : set[i].points) {
        if (p >= 0 && fr.truth[static_cast<std::size_t>(p)] < 0) return true;
      }
    }
    return false;
  };
  for (const bool whole : {true, false}) {
    CAPTURE(whole);
    const std::vector<int> drop = {upper.markers[static_cast<std::size_t>(fourth)]};
    const Frame fr = frame_of(3, whole ? std::vector<int>{} : drop, copy);
    DistanceTable table;
    table.build(fr.points.data(), fr.points.size(), longest_seed_side(model));
    CandidateSet set;
    search_part(model, 0, {fr.points.data(), fr.points.size()}, table, set);
    REQUIRE(!set.empty());
    CHECK(matches_truth(model, 0, set[0], fr));
    CHECK(set[0].observed == (whole ? 4 : 3));
    CHECK(holds_copy(set, fr) == !whole);
  }
}

namespace {

/// Two toy bodies in one model, "a" and "b" (labels A:..., B:...): the same marker set worn twice,
/// or with `mirrored` the second one's markers placed as the mirror image of the first's. The
/// second body is 1500 mm away and moves on its own.
Model twin_model(bool mirrored, Trial* last_frame = nullptr) {
  const Trial a = toy::trial(200, 1), b = toy::trial(200, 2);
  PartsSpec spec;
  for (const char* who : {"A:", "B:"}) {
    for (PartSpec p : toy::parts().parts) {
      p.name = std::string(who[0] == 'A' ? "a_" : "b_") + p.name;
      for (auto& m : p.markers) m = who + m;
      for (auto& m : p.links) m = who + m;
      spec.parts.push_back(p);
    }
  }
  Trial both;
  for (const char* who : {"A:", "B:"}) {
    for (const auto& l : a.labels) both.labels.push_back(who + l);
  }
  for (std::size_t f = 0; f < a.frame_count(); ++f) {
    for (std::size_t m = 0; m < a.marker_count(); ++m) both.samples.push_back(a.at(f, m));
    for (std::size_t m = 0; m < b.marker_count(); ++m) {
      Vec3 p = b.at(f, m);
      if (mirrored) p.x = -p.x;
      both.samples.push_back(p + Vec3{1500, 0, 0});
    }
  }
  if (last_frame) *last_frame = slice(both, {199, 199});
  return calibrate(spec, {{"twins", both}});
}

}  // namespace

TEST_CASE("parts of one shape are twins, but not a mirror image or another shape") {
  const Model twins = twin_model(false);
  REQUIRE(twins.shape_twins.size() == 6);
  for (const char* name : {"a_upper", "a_lower", "b_upper", "b_lower"}) {
    CAPTURE(name);
    const auto& of = twins.shape_twins[static_cast<std::size_t>(twins.find_part(name))];
    REQUIRE(of.size() == 1);
    const std::string other = std::string(name[0] == 'a' ? "b" : "a") + (name + 1);
    CHECK(of[0] == twins.find_part(other));
  }
  CHECK(twins.shape_twins[static_cast<std::size_t>(twins.find_part("a_tip"))].empty());
  // The toy's parts are not flat: their mirror images fit no rotation of them.
  const Model mirrored = twin_model(true);
  for (const auto& t : mirrored.shape_twins) CHECK(t.empty());
  for (const auto& t : toy::model().shape_twins) CHECK(t.empty());
}

TEST_CASE("a part with a twin is looked for on every instance, though one of them is whole") {
  Trial frame;
  const Model model = twin_model(false, &frame);
  const int part = model.find_part("b_upper");
  const Part& upper = model.parts[static_cast<std::size_t>(part)];
  // Body A whole; body B without one marker of its upper part, so that only A's upper part is a
  // whole placement of b_upper, found first or not as the seeds fall.
  for (std::size_t hidden = 0; hidden < upper.size(); ++hidden) {
    CAPTURE(hidden);
    std::vector<Vec3> points;
    std::vector<int> truth;
    for (std::size_t m = 0; m < frame.marker_count(); ++m) {
      if (static_cast<int>(m) == upper.markers[hidden]) continue;
      points.push_back(frame.at(0, m));
      truth.push_back(static_cast<int>(m));
    }
    DistanceTable table;
    table.build(points.data(), points.size(), longest_seed_side(model));
    CandidateSet set;
    search_part(model, part, {points.data(), points.size()}, table, set);
    const Part& twin_part = model.parts[static_cast<std::size_t>(model.find_part("a_upper"))];
    bool own = false, twin = false;
    for (std::size_t i = 0; i < set.size(); ++i) {
      bool own_seen = true, twin_whole = true;
      for (std::size_t s = 0; s < upper.size(); ++s) {
        const int p = set[i].points[s];
        const int m = p < 0 ? -1 : truth[static_cast<std::size_t>(p)];
        // The hidden marker's slot may hold a point of the other part nearby: the selection
        // sorts that out.
        own_seen &= s == hidden || m == upper.markers[s];
        twin_whole &= m == twin_part.markers[s];
      }
      own |= own_seen;
      twin |= twin_whole;
    }
    CHECK(own);   // its own instance, on the three markers seen
    CHECK(twin);  // and its twin's, whole
  }
}

TEST_CASE("equal scores are ranked by their points, whatever order they were added in") {
  for (const bool reversed : {false, true}) {
    CandidateSet set;
    const std::vector<std::vector<int>> points = {{4, 1, -1}, {2, 7, 3}, {2, 5, 9}};
    for (std::size_t k = 0; k < points.size(); ++k) {
      Candidate& c = set.add(3);
      c.points = points[reversed ? points.size() - 1 - k : k];
      c.score = c.points[0] == 4 ? 3.0 : 2.5;
    }
    set.sort_and_trim(16);
    REQUIRE(set.size() == 3);
    CHECK(set[0].points == points[0]);
    CHECK(set[1].points == points[2]);
    CHECK(set[2].points == points[1]);
  }
}

TEST_CASE("trimming keeps the best candidates in rank order, and their own buffers") {
  // More candidates than the limit, in a scrambled order, with tied scores: the kept ones must
  // be the first `limit` of a full sort, each with its own points and positions.
  CandidateSet set;
  for (const std::size_t count : {std::size_t{5}, std::size_t{40}, std::size_t{200}}) {
    for (const std::size_t limit : {std::size_t{0}, std::size_t{1}, std::size_t{16}}) {
      set.clear();
      std::vector<std::pair<double, std::vector<int>>> expected;
      for (std::size_t k = 0; k < count; ++k) {
        const int id = static_cast<int>((k * 37) % count);  // every id once, out of order
        Candidate& c = set.add(3);
        c.points = {id % 7, id, -1};
        c.positions[0] = {double(id), 0, 0};
        c.score = double(id % 5);  // ties, ranked by their points
        expected.push_back({c.score, c.points});
      }
      std::sort(expected.begin(), expected.end(), [](const auto& a, const auto& b) {
        if (a.first != b.first) return a.first > b.first;
        return a.second < b.second;
      });
      set.sort_and_trim(limit);
      REQUIRE(set.size() == std::min(count, limit));
      for (std::size_t k = 0; k < set.size(); ++k) {
        CHECK(set[k].score == expected[k].first);
        CHECK(set[k].points == expected[k].second);
        CHECK(set[k].positions[0].x == double(set[k].points[1]));
      }
    }
  }
}

TEST_CASE("a set reused across frames follows exemplars that change, and other parts") {
  Model model = toy::model();
  const Frame fr = frame_of(2);
  DistanceTable table;
  table.build(fr.points.data(), fr.points.size(), longest_seed_side(model));
  const Cloud cloud{fr.points.data(), fr.points.size()};
  auto fresh_score = [&](int part) {
    CandidateSet set;
    search_part(model, part, cloud, table, set);
    REQUIRE(!set.empty());
    return set[0].score;
  };
  CandidateSet reused;
  search_part(model, 0, cloud, table, reused);
  const double calibrated = reused[0].score;
  // Every exemplar 20 mm off on one pair: the true placement now pays the full shape penalty.
  const std::vector<std::vector<float>> kept = model.parts[0].shape_exemplars;
  // Whatever writes exemplars gives them a new stamp; unchanged stamps are not read again.
  for (auto& e : model.parts[0].shape_exemplars) e[0] += 20.0f;
  touch_shapes(model.parts[0]);
  search_part(model, 0, cloud, table, reused);
  CHECK(reused[0].score == doctest::Approx(fresh_score(0)));
  CHECK(reused[0].score < calibrated - 0.5);
  model.parts[0].shape_exemplars = kept;
  touch_shapes(model.parts[0]);
  search_part(model, 0, cloud, table, reused);
  CHECK(reused[0].score == calibrated);
  // A part whose stamp is not known (0) has its exemplars compared on every search.
  model.parts[0].shapes_stamp = 0;
  for (auto& e : model.parts[0].shape_exemplars) e[0] += 20.0f;
  search_part(model, 0, cloud, table, reused);
  CHECK(reused[0].score == doctest::Approx(fresh_score(0)));
  model.parts[0].shape_exemplars = kept;
  search_part(model, 0, cloud, table, reused);
  CHECK(reused[0].score == calibrated);
  // The same set for another part of the same size.
  search_part(model, 1, cloud, table, reused);
  CHECK(reused[0].score == fresh_score(1));
}

TEST_CASE("KeyTable: entries by key, several per key, emptied by clear, growing past its start") {
  KeyTable table;
  auto values_of = [&](std::uint64_t key) {
    std::vector<std::uint32_t> values;
    table.find(key, [&](std::uint32_t v) {
      values.push_back(v);
      return false;  // go on to every entry of the key
    });
    std::sort(values.begin(), values.end());
    return values;
  };
  CHECK(!table.contains(7));  // empty, never grown
  table.insert(7, 1);
  table.insert(7, 2);
  table.insert(9, 3);
  CHECK(values_of(7) == std::vector<std::uint32_t>{1, 2});
  CHECK(values_of(9) == std::vector<std::uint32_t>{3});
  CHECK(values_of(8).empty());
  CHECK(table.contains(9));
  CHECK(!table.contains(8));
  CHECK(table.find(7, [](std::uint32_t v) { return v == 2; }));
  table.clear();
  CHECK(values_of(7).empty());
  // Far more entries than its first room for 128, keys that share their low bits.
  for (std::uint32_t i = 0; i < 1000; ++i) table.insert(std::uint64_t{i} << 40, i);
  for (std::uint32_t i = 0; i < 1000; ++i) {
    REQUIRE(values_of(std::uint64_t{i} << 40) == std::vector<std::uint32_t>{i});
  }
  table.clear();
  table.insert(5, 4);
  CHECK(values_of(5) == std::vector<std::uint32_t>{4});
  CHECK(values_of(std::uint64_t{3} << 40).empty());
}
