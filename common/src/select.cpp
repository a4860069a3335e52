#include "mocap/select.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace mocap {

const char* to_string(MarkerStatus status) {
  switch (status) {
    case MarkerStatus::observed:
      return "observed";
    case MarkerStatus::estimated:
      return "estimated";
    case MarkerStatus::missing:
      break;
  }
  return "missing";
}

void Labeling::reset(std::size_t marker_count, std::size_t part_count) {
  markers.assign(marker_count, MarkerLabel{});
  parts.assign(part_count, PartPlacement{});
  unlabeled.clear();
  select_nodes = 0;
}

namespace {

// A link marker within this distance of a calibration exemplar costs nothing; the penalty then
// grows to its cap at kLinkScaleMm beyond. The cap stays below one marker's score, so a link
// alone never outweighs an observed marker.
constexpr double kLinkAllowanceMm = 20.0;
constexpr double kLinkScaleMm = 60.0;
constexpr double kLinkPenaltyCap = 0.5;

/// How far the link marker at `at` falls from where calibration saw it in the candidate's frame.
double exemplar_penalty(const PartLink& link, const Candidate& c, const Vec3& at) {
  if (link.exemplars.empty()) return 0;
  const Vec3 local = c.pose.rotation.transposed() * (at - c.pose.translation);
  double best = INFINITY;
  for (const auto& e : link.exemplars) best = std::min(best, squared_distance(local, e));
  const double excess = std::max(0.0, std::sqrt(best) - kLinkAllowanceMm) / kLinkScaleMm;
  return kLinkPenaltyCap * std::min(1.0, excess * excess);
}

std::size_t uz(int v) { return static_cast<std::size_t>(v); }

/// Branch and bound over the parts' candidates; all state lives in the scratch buffers.
class Chooser {
 public:
  Chooser(const Model& model, const std::vector<const CandidateSet*>& sets,
          const std::vector<std::vector<double>>& scores, SelectScratch& s, std::size_t points,
          std::size_t max_nodes)
      : model_(model), sets_(sets), scores_(scores), s_(s), max_nodes_(max_nodes) {
    const std::size_t parts = model.parts.size();
    s_.order.clear();
    for (std::size_t p = 0; p < parts; ++p) {
      if (sets[p] && !sets[p]->empty() && model.parts[p].rigid())
        s_.order.push_back(static_cast<int>(p));
    }
    // Fewest candidates first: small branching near the root prunes most.
    std::stable_sort(s_.order.begin(), s_.order.end(),
                     [&](int a, int b) { return sets[uz(a)]->size() < sets[uz(b)]->size(); });
    s_.bound.assign(s_.order.size() + 1, 0);
    for (std::size_t k = s_.order.size(); k-- > 0;) {
      const auto& sc = scores_[uz(s_.order[k])];
      s_.bound[k] = s_.bound[k + 1] + std::max(0.0, *std::max_element(sc.begin(), sc.end()));
    }
    s_.chosen.assign(parts, -1);
    s_.best.assign(parts, -1);
    s_.owner.assign(points, -1);
  }

  std::size_t run() {
    dfs(0, 0.0);
    return nodes_;
  }

 private:
  const Candidate& cand(int part, int i) const { return (*sets_[uz(part)])[uz(i)]; }

  bool points_free(const Candidate& c) const {
    for (int p : c.points) {
      if (p >= 0 && s_.owner[uz(p)] >= 0) return false;
    }
    return true;
  }

  void claim(const Candidate& c, int part) {
    for (int p : c.points) {
      if (p >= 0) s_.owner[uz(p)] = part;
    }
  }
  void release(const Candidate& c) {
    for (int p : c.points) {
      if (p >= 0) s_.owner[uz(p)] = -1;
    }
  }

  /// Link distance ranges to the chosen parts; false if one is broken.
  bool ranges_hold(int part, const Candidate& c) const {
    for (int ri : s_.ranges_by_part[uz(part)]) {
      const LinkRange& r = model_.link_ranges[uz(ri)];
      const int other = model_.marker_part[uz(r.b)];
      const int j = s_.chosen[uz(other)];
      if (j < 0) continue;
      const Vec3& pa = c.positions[uz(model_.marker_slot[uz(r.a)])];
      const Vec3& pb = cand(other, j).positions[uz(model_.marker_slot[uz(r.b)])];
      const double d = distance(pa, pb);
      if (!(d >= r.min_mm && d <= r.max_mm)) return false;
    }
    return true;
  }

  /// Labeling-element penalties between this candidate and the chosen parts, both directions:
  /// where does each link marker fall in the frame of the part that names it?
  double link_penalty(int part, const Candidate& c) const {
    double penalty = 0;
    const Part& self = model_.parts[uz(part)];
    for (const auto& link : self.links) {
      const int j = s_.chosen[uz(link.other_part)];
      if (j >= 0) penalty += exemplar_penalty(link, c, cand(link.other_part, j).positions[uz(link.other_slot)]);
    }
    for (std::size_t q = 0; q < model_.parts.size(); ++q) {
      const int j = s_.chosen[q];
      if (j < 0) continue;
      for (const auto& link : model_.parts[q].links) {
        if (link.other_part == part) {
          penalty += exemplar_penalty(link, cand(static_cast<int>(q), j), c.positions[uz(link.other_slot)]);
        }
      }
    }
    return penalty;
  }

  void dfs(std::size_t k, double score) {
    ++nodes_;
    if (score + s_.bound[k] <= best_score_ + 1e-9) return;
    if (k == s_.order.size()) {
      best_score_ = score;
      s_.best = s_.chosen;
      return;
    }
    const int part = s_.order[k];
    const CandidateSet& set = *sets_[uz(part)];
    const auto& sc = scores_[uz(part)];
    for (std::size_t i = 0; i < set.size() && nodes_ < max_nodes_; ++i) {
      if (score + sc[i] + s_.bound[k + 1] <= best_score_ + 1e-9) continue;
      const Candidate& c = set[i];
      if (!points_free(c) || !ranges_hold(part, c)) continue;
      const double gain = sc[i] - link_penalty(part, c);
      if (score + gain + s_.bound[k + 1] <= best_score_ + 1e-9) continue;
      claim(c, part);
      s_.chosen[uz(part)] = static_cast<int>(i);
      dfs(k + 1, score + gain);
      s_.chosen[uz(part)] = -1;
      release(c);
    }
    if (nodes_ < max_nodes_) dfs(k + 1, score);
  }

  const Model& model_;
  const std::vector<const CandidateSet*>& sets_;
  const std::vector<std::vector<double>>& scores_;
  SelectScratch& s_;
  std::size_t max_nodes_;
  std::size_t nodes_ = 0;
  double best_score_ = -std::numeric_limits<double>::infinity();
};

bool labeled(const MarkerLabel& m) { return m.status != MarkerStatus::missing; }

/// Cost of giving loose marker `m` the position `at`: the summed normalised deviation from the
/// middle of every link range to a labeled marker; infinity if a range is broken, or if no
/// range can be checked at all (a loose marker is only ever placed through its links).
double link_cost(const Model& model, const SelectScratch& s, const Labeling& out, int m,
                 const Vec3& at) {
  double cost = 0;
  int checked = 0;
  const int part = model.marker_part[uz(m)];
  for (int ri : s.ranges_by_part[uz(part)]) {
    const LinkRange& r = model.link_ranges[uz(ri)];
    if (r.a != m || !labeled(out.markers[uz(r.b)])) continue;
    const double d = distance(at, out.markers[uz(r.b)].position);
    if (!(d >= r.min_mm && d <= r.max_mm)) return std::numeric_limits<double>::infinity();
    const double mid = 0.5 * (r.min_mm + r.max_mm), half = 0.5 * (r.max_mm - r.min_mm);
    cost += std::abs(d - mid) / std::max(half, 1.0);
    ++checked;
  }
  return checked ? cost / checked : std::numeric_limits<double>::infinity();
}

/// Places a loose group (1 or 2 markers) on unused points through its links.
bool place_loose(const Model& model, const Cloud& cloud, int part_index, SelectScratch& s,
                 Labeling& out) {
  const Part& part = model.parts[uz(part_index)];
  const std::size_t n = part.size();
  int best[2] = {-1, -1};
  double best_cost = std::numeric_limits<double>::infinity();
  int best_count = 0;
  // Per marker, the feasible points; then the best joint choice (pairs must keep their distance).
  auto cost_of = [&](std::size_t slot, std::size_t point) {
    if (s.owner[point] >= 0 || !is_finite(cloud.points[point])) {
      return std::numeric_limits<double>::infinity();
    }
    return link_cost(model, s, out, part.markers[slot], cloud.points[point]);
  };
  if (n == 1) {
    for (std::size_t i = 0; i < cloud.size; ++i) {
      const double c = cost_of(0, i);
      if (c < best_cost) {
        best_cost = c;
        best[0] = static_cast<int>(i);
        best_count = 1;
      }
    }
  } else {
    const double d = part.dist(0, 1), tol = part.tol(0, 1);
    for (std::size_t i = 0; i < cloud.size; ++i) {
      const double ci = cost_of(0, i);
      if (std::isfinite(ci) && (best_count < 1 || (best_count == 1 && ci < best_cost))) {
        best_cost = ci;
        best[0] = static_cast<int>(i);
        best[1] = -1;
        best_count = 1;
      }
      for (std::size_t j = 0; j < cloud.size; ++j) {
        if (j == i) continue;
        const double cj = cost_of(1, j);
        if (!std::isfinite(cj)) continue;
        if (best_count < 1 || (best_count == 1 && cj < best_cost && best[0] < 0)) {
          best_cost = cj;
          best[0] = -1;
          best[1] = static_cast<int>(j);
          best_count = 1;
        }
        if (!std::isfinite(ci)) continue;
        if (std::abs(distance(cloud.points[i], cloud.points[j]) - d) > tol) continue;
        const double c = ci + cj;
        if (best_count < 2 || c < best_cost) {
          best_cost = c;
          best[0] = static_cast<int>(i);
          best[1] = static_cast<int>(j);
          best_count = 2;
        }
      }
    }
  }
  if (best_count == 0) return false;
  PartPlacement& placement = out.parts[uz(part_index)];
  placement.found = true;
  placement.observed = best_count;
  for (std::size_t slot = 0; slot < n; ++slot) {
    const int p = best[slot];
    if (p < 0) continue;
    s.owner[uz(p)] = part_index;
    MarkerLabel& m = out.markers[uz(part.markers[slot])];
    m.position = cloud.points[uz(p)];
    m.status = MarkerStatus::observed;
    m.point = p;
  }
  placement.pose.translation = out.markers[uz(part.markers[best[0] >= 0 ? 0 : 1])].position;
  return true;
}

/// A rigid part seen on fewer than 3 markers: look for its markers near where they were in the
/// previous frame, check them against the links, and carry the rest along as estimates.
void keep_from_hint(const Model& model, const Cloud& cloud, int part_index,
                    const Labeling& previous, SelectScratch& s, Labeling& out) {
  const Part& part = model.parts[uz(part_index)];
  const PartPlacement& before = previous.parts[uz(part_index)];
  if (!before.found || before.observed == 0) return;
  int found = 0;
  Vec3 shift;
  for (std::size_t slot = 0; slot < part.size(); ++slot) {
    const MarkerLabel& prev = previous.markers[uz(part.markers[slot])];
    if (!labeled(prev)) continue;
    int best = -1;
    double best_d2 = std::pow(2 * part.radius[slot], 2);
    for (std::size_t i = 0; i < cloud.size; ++i) {
      if (s.owner[i] >= 0) continue;
      const double d2 = squared_distance(cloud.points[i], prev.position);
      if (d2 < best_d2 &&
          std::isfinite(link_cost(model, s, out, part.markers[slot], cloud.points[i]))) {
        best_d2 = d2;
        best = static_cast<int>(i);
      }
    }
    if (best < 0) continue;
    s.owner[uz(best)] = part_index;
    MarkerLabel& m = out.markers[uz(part.markers[slot])];
    m.position = cloud.points[uz(best)];
    m.status = MarkerStatus::observed;
    m.point = best;
    shift += m.position - prev.position;
    ++found;
  }
  if (found == 0) return;
  shift = shift / found;
  PartPlacement& placement = out.parts[uz(part_index)];
  placement.found = true;
  placement.from_hint = true;
  placement.observed = found;
  placement.pose = before.pose;
  placement.pose.translation += shift;
  for (std::size_t slot = 0; slot < part.size(); ++slot) {
    MarkerLabel& m = out.markers[uz(part.markers[slot])];
    if (labeled(m)) continue;
    m.position = placement.pose.apply(part.shape[slot]);
    m.status = MarkerStatus::estimated;
  }
}

void index_ranges(const Model& model, SelectScratch& s) {
  if (s.ranges_by_part.size() == model.parts.size()) return;
  s.ranges_by_part.assign(model.parts.size(), {});
  for (std::size_t i = 0; i < model.link_ranges.size(); ++i) {
    const int part = model.marker_part[uz(model.link_ranges[i].a)];
    s.ranges_by_part[uz(part)].push_back(static_cast<int>(i));
  }
}

}  // namespace

void select(const Model& model, const Cloud& cloud, const std::vector<const CandidateSet*>& sets,
            const Labeling* previous, Labeling& out, SelectScratch& scratch,
            const SelectOptions& options) {
  out.reset(model.marker_count(), model.parts.size());
  index_ranges(model, scratch);
  const bool hint =
      options.use_hint && previous && previous->markers.size() == model.marker_count();

  // Scores with the small continuity bonus of the hint.
  auto& scores = scratch.scores;
  scores.resize(model.parts.size());
  for (std::size_t p = 0; p < model.parts.size(); ++p) {
    scores[p].clear();
    if (!sets[p]) continue;
    const Part& part = model.parts[p];
    for (std::size_t i = 0; i < sets[p]->size(); ++i) {
      const Candidate& c = (*sets[p])[i];
      double score = c.score;
      if (hint) {
        for (std::size_t slot = 0; slot < part.size(); ++slot) {
          const MarkerLabel& prev = previous->markers[uz(part.markers[slot])];
          if (c.points[slot] >= 0 && labeled(prev) &&
              distance(prev.position, c.positions[slot]) < part.radius[slot]) {
            score += options.hint_bonus;
          }
        }
      }
      scores[p].push_back(score);
    }
  }

  Chooser chooser(model, sets, scores, scratch, cloud.size, options.max_nodes);
  out.select_nodes = chooser.run();

  std::fill(scratch.owner.begin(), scratch.owner.end(), -1);
  for (std::size_t p = 0; p < model.parts.size(); ++p) {
    const int i = scratch.best[p];
    if (i < 0) continue;
    const Part& part = model.parts[p];
    const Candidate& c = (*sets[p])[uz(i)];
    PartPlacement& placement = out.parts[p];
    placement.found = true;
    placement.pose = c.pose;
    placement.residual_mm = c.residual_mm;
    placement.observed = c.observed;
    for (std::size_t slot = 0; slot < part.size(); ++slot) {
      MarkerLabel& m = out.markers[uz(part.markers[slot])];
      m.position = c.positions[slot];
      m.point = c.points[slot];
      m.status = c.points[slot] >= 0 ? MarkerStatus::observed : MarkerStatus::estimated;
      if (m.point >= 0) scratch.owner[uz(m.point)] = static_cast<int>(p);
    }
  }

  if (hint) {
    for (std::size_t p = 0; p < model.parts.size(); ++p) {
      if (model.parts[p].rigid() && !out.parts[p].found) {
        keep_from_hint(model, cloud, static_cast<int>(p), *previous, scratch, out);
      }
    }
  }

  // Loose groups can link to each other: two passes let a chain of them resolve.
  for (int pass = 0; pass < 2; ++pass) {
    for (std::size_t p = 0; p < model.parts.size(); ++p) {
      if (!model.parts[p].rigid() && !out.parts[p].found) {
        place_loose(model, cloud, static_cast<int>(p), scratch, out);
      }
    }
  }

  for (std::size_t i = 0; i < cloud.size; ++i) {
    if (scratch.owner[i] < 0) out.unlabeled.push_back(static_cast<int>(i));
  }
}

}  // namespace mocap
