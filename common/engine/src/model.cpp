#include "mocap/engine/model.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <map>
#include <unordered_map>

#include "mocap/base/error.hpp"

namespace mocap {

int Model::find_marker(const std::string& label) const {
  auto it = std::find(markers.begin(), markers.end(), label);
  return it == markers.end() ? -1 : static_cast<int>(it - markers.begin());
}

int Model::find_part(const std::string& name) const {
  for (std::size_t i = 0; i < parts.size(); ++i) {
    if (parts[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

PartsSpec Model::parts_spec() const {
  PartsSpec spec;
  for (const auto& p : parts) {
    PartSpec s;
    s.name = p.name;
    for (int m : p.markers) s.markers.push_back(markers[static_cast<std::size_t>(m)]);
    for (const auto& l : p.links) s.links.push_back(markers[static_cast<std::size_t>(l.marker)]);
    spec.parts.push_back(std::move(s));
  }
  return spec;
}

namespace {

/// Smallest altitude of a triangle: how far it is from degenerate.
double min_altitude(const Vec3& a, const Vec3& b, const Vec3& c) {
  const double area2 = norm(cross(b - a, c - a));
  const double longest = std::max({distance(a, b), distance(b, c), distance(c, a)});
  return longest > 0 ? area2 / longest : 0;
}

// Triangles thinner than this are poorly conditioned for placing a part.
constexpr double kMinSeedAltitudeMm = 8.0;
// Seeds at least this share of the part's best altitude count as well shaped.
constexpr double kWellShapedShare = 0.5;

/// How many other vertex orders of the part's own markers the seed's three side tests accept:
/// each is a triangle that the search finds, places and rejects on every frame that shows the
/// part (a near-equilateral seed on a near-regular part matches itself many times over).
int self_matches(const Part& part, const SeedTriangle& seed) {
  const int n = static_cast<int>(part.size());
  if (part.distance.size() != part.size() * part.size() ||
      part.tolerance.size() != part.distance.size())
    return 0;
  auto fits = [&](int i, int j, int a, int b) {
    return std::abs(part.dist(i, j) - part.dist(a, b)) <= part.tol(a, b);
  };
  int count = 0;
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      if (j == i || !fits(i, j, seed.a, seed.b)) continue;
      for (int k = 0; k < n; ++k) {
        if (k == i || k == j || (i == seed.a && j == seed.b && k == seed.c)) continue;
        if (fits(i, k, seed.a, seed.c) && fits(j, k, seed.b, seed.c)) ++count;
      }
    }
  }
  return count;
}

// cover_seeds() orders seeds for parts of up to this many markers (it weighs every subset of the
// slots), and at most this many of the first seeds.
constexpr std::size_t kCoverMaxSlots = 12;
constexpr std::size_t kCoverSeeds = 32;

/// Reorders the first seeds for coverage: a seed the search tries later finds the part only
/// where every earlier seed has a marker hidden, so each next one is the seed (in rank order
/// among equals) lying in the most sets of visible markers that hold no seed yet, larger sets
/// weighing more. Ranked on quality alone, every one of the first 24 seeds of an eight-marker box
/// held one of its two far corners, and with those two hidden none lay in the other six.
/// Stops once every set of four or more slots holds a seed; the rest keep their rank order.
void cover_seeds(Part& part) {
  const std::size_t n = part.size();
  if (n < 4 || n > kCoverMaxSlots || part.seeds.size() < 2) return;
  std::vector<double> weight(n + 1, 1.0);  // a set of k slots weighs 4^k
  for (std::size_t k = 1; k <= n; ++k) weight[k] = 4.0 * weight[k - 1];
  // open[m]: the set m of slots holds none of the seeds ordered so far.
  std::vector<bool> open(std::size_t{1} << n, true);
  auto slots_of = [](const SeedTriangle& s) { return (1u << s.a) | (1u << s.b) | (1u << s.c); };
  auto largest_open = [&] {
    int most = 0;
    for (std::uint32_t m = 0; m < open.size(); ++m) {
      if (open[m]) most = std::max(most, __builtin_popcount(m));
    }
    return most;
  };
  std::vector<SeedTriangle> rest = part.seeds;
  part.seeds.clear();
  while (!rest.empty() && part.seeds.size() < kCoverSeeds && largest_open() >= 4) {
    std::size_t best = 0;
    double best_weight = -1;
    for (std::size_t i = 0; i < rest.size(); ++i) {
      const std::uint32_t seed = slots_of(rest[i]);
      double w = 0;
      for (std::uint32_t m = 0; m < open.size(); ++m) {
        if (open[m] && (m & seed) == seed)
          w += weight[static_cast<std::size_t>(__builtin_popcount(m))];
      }
      if (w > best_weight) {
        best_weight = w;
        best = i;
      }
    }
    const std::uint32_t seed = slots_of(rest[best]);
    for (std::uint32_t m = 0; m < open.size(); ++m) {
      if ((m & seed) == seed) open[m] = false;
    }
    part.seeds.push_back(rest[best]);
    rest.erase(rest.begin() + static_cast<std::ptrdiff_t>(best));
  }
  part.seeds.insert(part.seeds.end(), rest.begin(), rest.end());
}

/// The part's seed triangles, in the order the search tries them: the well-shaped ones first,
/// those the part's own markers match least often before the others, then by altitude; then
/// the thinner ones by altitude; then the first of them reordered for coverage (cover_seeds).
void index_seeds(Part& part) {
  part.seeds.clear();
  if (!part.rigid() || part.shape.size() != part.size()) return;
  struct Ranked {
    double altitude;
    int matches;
    SeedTriangle seed;
  };
  std::vector<Ranked> all;
  const int n = static_cast<int>(part.size());
  double best = 0;
  for (int a = 0; a < n; ++a) {
    for (int b = a + 1; b < n; ++b) {
      for (int c = b + 1; c < n; ++c) {
        const auto& s = part.shape;
        const double h =
            min_altitude(s[static_cast<std::size_t>(a)], s[static_cast<std::size_t>(b)],
                         s[static_cast<std::size_t>(c)]);
        if (h < kMinSeedAltitudeMm) continue;
        const SeedTriangle seed{a, b, c};
        all.push_back({h, self_matches(part, seed), seed});
        best = std::max(best, h);
      }
    }
  }
  const double well_shaped = kWellShapedShare * best;
  std::stable_sort(all.begin(), all.end(), [&](const Ranked& x, const Ranked& y) {
    const bool xw = x.altitude >= well_shaped, yw = y.altitude >= well_shaped;
    if (xw != yw) return xw;
    if (xw && x.matches != y.matches) return x.matches < y.matches;
    return x.altitude > y.altitude;
  });
  for (const Ranked& r : all) part.seeds.push_back(r.seed);
  cover_seeds(part);
}

/// A part's pairwise template distances, sorted: equal (within tolerance) for two parts of one
/// shape, whatever the order of their slots.
std::vector<double> sorted_distances(const Part& part) {
  std::vector<double> d;
  for (std::size_t i = 0; i < part.size(); ++i) {
    for (std::size_t j = i + 1; j < part.size(); ++j)
      d.push_back(part.distance[i * part.size() + j]);
  }
  std::sort(d.begin(), d.end());
  return d;
}

/// Whether part q, seen whole, would be a close whole placement of part p, the kind that ends
/// p's search: its slots matched to p's (each to the one whose distances to the others are most
/// alike), q's template fitted onto p's puts every marker within p's radius of its own, and all
/// but one within kTightMisfit of it. A mirror image does not fit (the fit is a rotation), unless
/// the layout is symmetric enough to be its own mirror image.
bool same_shape(const Part& p, const Part& q, const std::vector<double>& p_sorted,
                const std::vector<double>& q_sorted) {
  const std::size_t n = p.size();
  if (n < 3 || q.size() != n || p.shape.size() != n || q.shape.size() != n) return false;
  double widest = 0;
  for (const double t : p.tolerance) widest = std::max(widest, t);
  for (std::size_t k = 0; k < p_sorted.size(); ++k) {
    if (std::abs(p_sorted[k] - q_sorted[k]) > widest) return false;
  }
  // Each slot's distances to the others, sorted: what matches q's slots to p's.
  auto profile = [n](const Part& part, std::size_t s) {
    std::vector<double> d;
    for (std::size_t o = 0; o < n; ++o) {
      if (o != s) d.push_back(part.distance[s * n + o]);
    }
    std::sort(d.begin(), d.end());
    return d;
  };
  std::vector<std::vector<double>> qp(n);
  for (std::size_t s = 0; s < n; ++s) qp[s] = profile(q, s);
  std::vector<char> taken(n, 0);
  std::vector<Vec3> from(n), to(n);
  for (std::size_t s = 0; s < n; ++s) {
    const std::vector<double> ps = profile(p, s);
    std::size_t best = n;
    double best_gap = INFINITY;
    for (std::size_t o = 0; o < n; ++o) {
      if (taken[o]) continue;
      double gap = 0;
      for (std::size_t k = 0; k + 1 < n; ++k) gap = std::max(gap, std::abs(ps[k] - qp[o][k]));
      if (gap < best_gap) {
        best_gap = gap;
        best = o;
      }
    }
    taken[best] = 1;
    from[s] = q.shape[best];
    to[s] = p.shape[s];
  }
  const Pose pose = fit_rigid(from.data(), to.data(), n);
  int loose = 0;
  for (std::size_t s = 0; s < n; ++s) {
    const double misfit = distance(pose.apply(from[s]), to[s]) / p.radius[s];
    if (!(misfit < 1)) return false;  // that marker would not be found: not whole
    if (misfit > kTightMisfit) ++loose;
  }
  return loose <= 1;
}

/// Per part, the other parts of the model that have its shape (see Model::shape_twins).
std::vector<std::vector<int>> find_shape_twins(const std::vector<Part>& parts) {
  std::vector<std::vector<double>> sorted(parts.size());
  for (std::size_t p = 0; p < parts.size(); ++p) {
    if (parts[p].rigid() && parts[p].radius.size() == parts[p].size()) {
      sorted[p] = sorted_distances(parts[p]);
    }
  }
  std::vector<std::vector<int>> twins(parts.size());
  for (std::size_t p = 0; p < parts.size(); ++p) {
    if (sorted[p].empty()) continue;
    for (std::size_t q = 0; q < parts.size(); ++q) {
      if (q != p && sorted[q].size() == sorted[p].size() &&
          same_shape(parts[p], parts[q], sorted[p], sorted[q])) {
        twins[p].push_back(static_cast<int>(q));
      }
    }
  }
  return twins;
}

/// Per part, its copies on the other groups (see Model::subject_twins): the parts there that
/// share its shape, either way round, and of those in one group the ones whose linked parts
/// share the shapes of its own linked parts most often (a left thigh may have the shape of a
/// right one too, but only the left one links to a left shank).
std::vector<std::vector<int>> find_subject_twins(const std::vector<std::vector<int>>& twins,
                                                 const std::vector<int>& group,
                                                 const std::vector<char>& linked) {
  const std::size_t n = twins.size();
  std::vector<std::vector<int>> across(n);
  auto add = [&](std::size_t a, std::size_t b) {
    auto& list = across[a];
    if (std::find(list.begin(), list.end(), static_cast<int>(b)) == list.end())
      list.push_back(static_cast<int>(b));
  };
  for (std::size_t p = 0; p < n; ++p) {
    for (const int q : twins[p]) {
      const auto u = static_cast<std::size_t>(q);
      if (group[u] == group[p]) continue;
      add(p, u);
      add(u, p);
    }
  }
  // Per part, the parts linked to it.
  std::vector<std::vector<std::size_t>> neighbours(n);
  for (std::size_t p = 0; p < n; ++p) {
    for (std::size_t r = 0; r < n; ++r) {
      if (r != p && linked[p * n + r]) neighbours[p].push_back(r);
    }
  }
  // How many parts linked to p have a twin linked to q.
  auto agree = [&](std::size_t p, std::size_t q) {
    int count = 0;
    for (const std::size_t r : neighbours[p]) {
      for (const int t : across[r]) {
        const auto u = static_cast<std::size_t>(t);
        if (u != q && linked[q * n + u]) {
          ++count;
          break;
        }
      }
    }
    return count;
  };
  std::vector<std::vector<int>> copies(n);
  std::vector<int> score, best(n, -1);  // best: per group, the highest score of p's twins there
  for (std::size_t p = 0; p < n; ++p) {
    score.clear();
    for (const int q : across[p]) {
      const auto u = static_cast<std::size_t>(q);
      score.push_back(agree(p, u));
      int& b = best[static_cast<std::size_t>(group[u])];
      b = std::max(b, score.back());
    }
    for (std::size_t i = 0; i < across[p].size(); ++i) {
      const auto u = static_cast<std::size_t>(across[p][i]);
      if (score[i] == best[static_cast<std::size_t>(group[u])]) {
        copies[p].push_back(static_cast<int>(u));
        copies[u].push_back(static_cast<int>(p));
      }
    }
    for (const int q : across[p])
      best[static_cast<std::size_t>(group[static_cast<std::size_t>(q)])] = -1;
  }
  for (auto& list : copies) {
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
  }
  return copies;
}

}  // namespace

void touch_shapes(Part& part) {
  // Process-wide, so that parts of different models never share a stamp.
  static std::atomic<std::uint64_t> last{0};
  part.shapes_stamp = ++last;
}

void Model::index() {
  marker_part.assign(markers.size(), -1);
  marker_slot.assign(markers.size(), -1);
  for (std::size_t p = 0; p < parts.size(); ++p) {
    for (std::size_t s = 0; s < parts[p].markers.size(); ++s) {
      const auto m = static_cast<std::size_t>(parts[p].markers[s]);
      marker_part[m] = static_cast<int>(p);
      marker_slot[m] = static_cast<int>(s);
    }
  }
  const std::size_t n = parts.size();
  marker_ranges.assign(markers.size(), {});
  links_to.assign(n, {});
  pair_ranges.assign(n * n, {});
  pair_linked.assign(n * n, 0);
  for (std::size_t p = 0; p < n; ++p) {
    Part& part = parts[p];
    index_seeds(part);
    touch_shapes(part);
    for (std::size_t k = 0; k < part.links.size(); ++k) {
      PartLink& link = part.links[k];
      link.other_part = marker_part[static_cast<std::size_t>(link.marker)];
      link.other_slot = marker_slot[static_cast<std::size_t>(link.marker)];
      const auto q = static_cast<std::size_t>(link.other_part);
      pair_linked[p * n + q] = pair_linked[q * n + p] = 1;
      links_to[q].push_back({static_cast<int>(p), static_cast<int>(k)});
    }
  }
  for (std::size_t i = 0; i < link_ranges.size(); ++i) {
    const auto a =
        static_cast<std::size_t>(marker_part[static_cast<std::size_t>(link_ranges[i].a)]);
    const auto b =
        static_cast<std::size_t>(marker_part[static_cast<std::size_t>(link_ranges[i].b)]);
    marker_ranges[static_cast<std::size_t>(link_ranges[i].a)].push_back(static_cast<int>(i));
    pair_ranges[a * n + b].push_back(static_cast<int>(i));
    pair_linked[a * n + b] = pair_linked[b * n + a] = 1;
  }
  shape_twins = find_shape_twins(parts);
  // Each part's subject or prop: the lowest part that a chain of linked parts reaches from it.
  part_group.assign(n, -1);
  std::vector<std::size_t> reached;
  for (std::size_t p = 0; p < n; ++p) {
    if (part_group[p] >= 0) continue;
    part_group[p] = static_cast<int>(p);
    reached.assign(1, p);
    while (!reached.empty()) {
      const std::size_t k = reached.back();
      reached.pop_back();
      for (std::size_t q = 0; q < n; ++q) {
        if (pair_linked[k * n + q] && part_group[q] < 0) {
          part_group[q] = static_cast<int>(p);
          reached.push_back(q);
        }
      }
    }
  }
  subject_twins = find_subject_twins(shape_twins, part_group, pair_linked);
  index_groups();
}

void Model::index_groups() {
  const std::size_t n = parts.size();
  marker_in_group.assign(markers.size(), -1);
  group_parts.assign(n, {});
  group_markers.assign(n, {});
  group_reach.assign(n, {});
  for (std::size_t p = 0; p < n; ++p) {
    group_parts[static_cast<std::size_t>(part_group[p])].push_back(static_cast<int>(p));
    auto& list = group_markers[static_cast<std::size_t>(part_group[p])];
    for (const int m : parts[p].markers) {
      marker_in_group[static_cast<std::size_t>(m)] = static_cast<int>(list.size());
      list.push_back(m);
    }
  }
  constexpr float kFar = std::numeric_limits<float>::infinity();
  // Every direct bound first, each kept where it joins two markers of one group.
  auto join = [&](int a, int b, double d) {
    const auto g = static_cast<std::size_t>(
        part_group[static_cast<std::size_t>(marker_part[static_cast<std::size_t>(a)])]);
    auto& reach = group_reach[g];
    if (reach.empty()) return;
    const std::size_t k = group_markers[g].size();
    const auto i = static_cast<std::size_t>(marker_in_group[static_cast<std::size_t>(a)]);
    const auto j = static_cast<std::size_t>(marker_in_group[static_cast<std::size_t>(b)]);
    const auto v = static_cast<float>(d);
    reach[i * k + j] = std::min(reach[i * k + j], v);
    reach[j * k + i] = std::min(reach[j * k + i], v);
  };
  for (std::size_t g = 0; g < n; ++g) {
    const std::size_t k = group_markers[g].size();
    // The chains are found in k^3 steps: a group larger than this is left without (its labels
    // are not held to a reach; select() checks only groups that have one).
    constexpr std::size_t kMostMarkers = 512;
    if (k == 0 || k > kMostMarkers) continue;
    group_reach[g].assign(k * k, kFar);
    for (std::size_t i = 0; i < k; ++i) group_reach[g][i * k + i] = 0;
  }
  for (const Part& part : parts) {
    const std::size_t size = part.size();
    if (part.distance.size() != size * size || part.tolerance.size() != size * size) continue;
    for (std::size_t a = 0; a < size; ++a) {
      for (std::size_t b = a + 1; b < size; ++b) {
        join(part.markers[a], part.markers[b],
             part.dist(static_cast<int>(a), static_cast<int>(b)) +
                 part.tol(static_cast<int>(a), static_cast<int>(b)));
      }
    }
  }
  for (const LinkRange& r : link_ranges) join(r.a, r.b, r.max_mm);
  // Then the shortest chains (Floyd-Warshall), group by group.
  for (std::size_t g = 0; g < n; ++g) {
    auto& reach = group_reach[g];
    const std::size_t k = group_markers[g].size();
    if (reach.empty()) continue;
    for (std::size_t via = 0; via < k; ++via) {
      for (std::size_t i = 0; i < k; ++i) {
        const float to_via = reach[i * k + via];
        if (!(to_via < kFar)) continue;
        for (std::size_t j = 0; j < k; ++j) {
          const float v = to_via + reach[via * k + j];
          if (v < reach[i * k + j]) reach[i * k + j] = v;
        }
      }
    }
  }
}

}  // namespace mocap
