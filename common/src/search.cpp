#include "mocap/search.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>

namespace mocap {

Candidate& CandidateSet::add(std::size_t slots) {
  if (size_ == pool_.size()) pool_.emplace_back();
  Candidate& c = pool_[size_++];
  c.points.assign(slots, -1);
  c.positions.resize(slots);
  c.observed = 0;
  c.residual_mm = 0;
  c.score = 0;
  return c;
}

void CandidateSet::sort_and_trim(std::size_t limit) {
  // Sort indices' worth of objects in place; swapping keeps the inner buffers alive.
  std::sort(pool_.begin(), pool_.begin() + static_cast<std::ptrdiff_t>(size_),
            [](const Candidate& a, const Candidate& b) { return a.score > b.score; });
  size_ = std::min(size_, limit);
}

double longest_seed_side(const Model& model) {
  double longest = 0;
  for (const auto& part : model.parts) {
    for (const auto& s : part.seeds) {
      longest = std::max({longest, part.dist(s.a, s.b) + part.tol(s.a, s.b)});
    }
  }
  return longest;
}

double slot_misfit(const Part& part, const Candidate& c, std::size_t slot) {
  return distance(c.pose.apply(part.shape[slot]), c.positions[slot]) / part.radius[slot];
}

double slot_score(const Part& part, const Candidate& c, std::size_t slot) {
  const double e = slot_misfit(part, c, slot);
  return 1.0 - kMisfitWeight * std::min(1.0, e * e);
}

double candidate_score(const Part& part, const Candidate& c) {
  double score = 0;
  for (std::size_t s = 0; s < part.size(); ++s) {
    if (c.points[s] >= 0) score += slot_score(part, c, s);
  }
  return score;
}

namespace {

// A shape within this of a calibrated one (largest pairwise-distance difference, over the
// observed markers) costs nothing; the penalty then grows to its cap kShapeScaleMm beyond.
constexpr double kShapeFreeMm = 3.0;
constexpr double kShapeScaleMm = 6.0;
constexpr double kShapePenaltyCap = 1.0;

/// How unlike every shape seen in calibration the candidate's observed markers are.
double shape_penalty(const Part& part, const Candidate& c) {
  if (part.shape_exemplars.empty()) return 0;
  // The observed pairs' distances, once; then the nearest exemplar over those pairs.
  float observed[kMaxPartMarkers * (kMaxPartMarkers - 1) / 2];
  std::uint16_t index[kMaxPartMarkers * (kMaxPartMarkers - 1) / 2];
  std::size_t pairs = 0;
  for (std::size_t i = 0; i < part.size(); ++i) {
    if (c.points[i] < 0) continue;
    for (std::size_t j = i + 1; j < part.size(); ++j) {
      if (c.points[j] < 0) continue;
      observed[pairs] = static_cast<float>(distance(c.positions[i], c.positions[j]));
      index[pairs++] = static_cast<std::uint16_t>(part.pair_index(i, j));
    }
  }
  float best = INFINITY;
  for (const auto& shape : part.shape_exemplars) {
    float worst = 0;
    for (std::size_t k = 0; k < pairs; ++k) {
      worst = std::max(worst, std::abs(observed[k] - shape[index[k]]));
    }
    best = std::min(best, worst);
    if (best <= kShapeFreeMm) return 0;
  }
  const double excess = (best - kShapeFreeMm) / kShapeScaleMm;
  return kShapePenaltyCap * std::min(1.0, excess * excess);
}

bool uses(const Candidate& c, int point) {
  return std::find(c.points.begin(), c.points.end(), point) != c.points.end();
}

/// Nearest observed point to `at` within `radius`, not already in `c`; -1 if none.
/// `anchor` is a point of the candidate: by the triangle inequality a point within `radius` of
/// `at` is within `radius` of |at - anchor| from it, which the table's row answers cheaply.
int nearest_free(const Cloud& cloud, const DistanceTable& table, const Candidate& c, const Vec3& at,
                 double radius, int anchor) {
  int best = -1;
  double best_d2 = radius * radius;
  const float* row = table.row(static_cast<std::size_t>(anchor));
  const auto reach = static_cast<float>(distance(at, cloud.points[anchor]));
  const auto slack = static_cast<float>(radius) + 1e-3f;  // float rounding of the table
  // Branch-free pass over the row collecting the few points that may be near, then exact.
  constexpr std::size_t kBlock = 128;
  int near[kBlock];
  for (std::size_t start = 0; start < cloud.size; start += kBlock) {
    const std::size_t stop = std::min(cloud.size, start + kBlock);
    std::size_t count = 0;
    for (std::size_t i = start; i < stop; ++i) {
      near[count] = static_cast<int>(i);
      count += std::abs(row[i] - reach) <= slack;
    }
    for (std::size_t k = 0; k < count; ++k) {
      const double d2 = squared_distance(cloud.points[near[k]], at);
      if (d2 < best_d2 && !uses(c, near[k])) {
        best_d2 = d2;
        best = near[k];
      }
    }
  }
  return best;
}

void fit_observed(const Part& part, Candidate& c) {
  Vec3 from[64], to[64];
  std::size_t n = 0;
  for (std::size_t s = 0; s < part.size() && n < 64; ++s) {
    if (c.points[s] < 0) continue;
    from[n] = part.shape[s];
    to[n] = c.positions[s];
    ++n;
  }
  c.pose = fit_rigid(from, to, n);
  c.residual_mm = rms_residual(c.pose, from, to, n);
}

/// Completes a candidate from its seed triangle: pose, other vertices, final fit and score.
void place_from_seed(const Part& part, const Cloud& cloud, const DistanceTable& table,
                     const SeedTriangle& seed, int p, int q, int r, Candidate& c) {
  const std::size_t n = part.size();
  const auto a = static_cast<std::size_t>(seed.a), b = static_cast<std::size_t>(seed.b),
             cs = static_cast<std::size_t>(seed.c);
  c.points[a] = p;
  c.points[b] = q;
  c.points[cs] = r;
  c.positions[a] = cloud.points[p];
  c.positions[b] = cloud.points[q];
  c.positions[cs] = cloud.points[r];
  const Vec3 from[3] = {part.shape[a], part.shape[b], part.shape[cs]};
  const Vec3 to[3] = {c.positions[a], c.positions[b], c.positions[cs]};
  c.pose = fit_triangle(from, to);
  c.residual_mm = rms_residual(c.pose, from, to, 3);
  bool grew = false;
  for (std::size_t s = 0; s < n; ++s) {
    if (c.points[s] >= 0) continue;
    const int found = nearest_free(cloud, table, c, c.pose.apply(part.shape[s]), part.radius[s], p);
    if (found < 0) continue;
    c.points[s] = found;
    c.positions[s] = cloud.points[found];
    grew = true;
  }
  if (grew) {
    fit_observed(part, c);
    // A point taken on the triangle's rough pose may not survive the better fit.
    bool dropped = false;
    for (std::size_t s = 0; s < n; ++s) {
      if (c.points[s] < 0 || s == a || s == b || s == cs) continue;
      if (slot_misfit(part, c, s) > 1.0) {
        c.points[s] = -1;
        dropped = true;
      }
    }
    if (dropped) fit_observed(part, c);
  }
  c.observed = 0;
  for (std::size_t s = 0; s < n; ++s) {
    if (c.points[s] >= 0) {
      ++c.observed;
    } else {
      c.positions[s] = c.pose.apply(part.shape[s]);
    }
  }
  c.score = candidate_score(part, c) - shape_penalty(part, c);
}

bool same_assignment(const Candidate& x, const Candidate& y) { return x.points == y.points; }

// A fit is tight when all its observed markers but one are within this share of their radius
// (one marker may sit on a deforming spot, such as a toe).
constexpr double kTightMisfit = 0.5;

bool tight(const Part& part, const Candidate& c) {
  int loose = 0;
  for (std::size_t s = 0; s < part.size(); ++s) {
    if (c.points[s] >= 0 && slot_misfit(part, c, s) > kTightMisfit) ++loose;
  }
  return loose <= 1;
}

}  // namespace

void search_part(const Model& model, int part_index, const Cloud& cloud, const DistanceTable& table,
                 CandidateSet& out, const SearchOptions& options) {
  out.clear();
  out.part = part_index;
  const Part& part = model.parts[static_cast<std::size_t>(part_index)];
  if (!part.rigid() || cloud.size < 3) return;
  const std::size_t n = part.size();
  const std::size_t seeds = std::min(options.max_seeds, part.seeds.size());
  for (std::size_t k = 0; k < seeds; ++k) {
    // Later seeds exist for when earlier ones are occluded or deformed; once some placement
    // holds every marker of the part, close to the template, they can only find it again.
    // (A loose fit of every marker may be the part shifted onto its neighbours' points.)
    bool complete = false;
    for (std::size_t i = 0; i < out.size() && !complete; ++i) {
      complete = out[i].observed == static_cast<int>(n) && tight(part, out[i]);
    }
    if (complete) break;
    const SeedTriangle& seed = part.seeds[k];
    const double dab = part.dist(seed.a, seed.b), tab = part.tol(seed.a, seed.b);
    const double dac = part.dist(seed.a, seed.c), tac = part.tol(seed.a, seed.c);
    const double dbc = part.dist(seed.b, seed.c), tbc = part.tol(seed.b, seed.c);
    const auto sa = static_cast<std::size_t>(seed.a), sb = static_cast<std::size_t>(seed.b),
               sc = static_cast<std::size_t>(seed.c);
    const auto fac = static_cast<float>(dac), ftac = static_cast<float>(tac);
    const auto fbc = static_cast<float>(dbc), ftbc = static_cast<float>(tbc);
    // Triangle p-q-r placed on the seed a-b-c, vertex order as given.
    auto try_triangle = [&](int p, int q, int r) {
      if (r == p || r == q) return;
      // Another seed of this part already found the placement holding this triangle.
      for (std::size_t i = 0; i < out.size(); ++i) {
        const auto& pts = out[i].points;
        if (pts[sa] == p && pts[sb] == q && pts[sc] == r) return;
      }
      Candidate& c = out.add(n);
      place_from_seed(part, cloud, table, seed, p, q, r, c);
      for (std::size_t i = 0; i + 1 < out.size(); ++i) {
        if (same_assignment(out[i], c)) {
          out.pop();
          return;
        }
      }
    };
    table.for_each_in_range(dab - tab, dab + tab, [&](const DistanceTable::Pair& pr) {
      // Third vertices of both orientations of the pair in one branch-free pass over the two
      // table rows (the search's hot loop), then the few hits one by one.
      const float* ri = table.row(pr.i);
      const float* rj = table.row(pr.j);
      constexpr std::size_t kBlock = 128;
      int forward[kBlock], backward[kBlock];
      for (std::size_t start = 0; start < cloud.size; start += kBlock) {
        const std::size_t stop = std::min(cloud.size, start + kBlock);
        std::size_t nf = 0, nb = 0;
        for (std::size_t r = start; r < stop; ++r) {
          const float x = ri[r], y = rj[r];
          forward[nf] = backward[nb] = static_cast<int>(r);
          nf += (std::abs(x - fac) <= ftac) & (std::abs(y - fbc) <= ftbc);
          nb += (std::abs(y - fac) <= ftac) & (std::abs(x - fbc) <= ftbc);
        }
        for (std::size_t h = 0; h < nf; ++h) try_triangle(pr.i, pr.j, forward[h]);
        for (std::size_t h = 0; h < nb; ++h) try_triangle(pr.j, pr.i, backward[h]);
      }
    });
  }
  out.sort_and_trim(options.max_candidates);
}

}  // namespace mocap
