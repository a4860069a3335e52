#include "mocap/engine/search.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>

#if defined(__SSE2__)
#include <xmmintrin.h>
#endif

namespace mocap {

namespace {

/// Makes room for `n` elements, with as much again to spare, so that a buffer sized from each
/// frame stops growing soon.
template <typename T>
void make_room(std::vector<T>& v, std::size_t n) {
  if (v.capacity() < n) v.reserve(2 * n);
}

}  // namespace

void KeyTable::start_table() {
  reserve();
  if (++stamp_ == 0) {  // the stamp came round: forget every old entry
    for (Slot& slot : slots_) slot.stamp = 0;
    stamp_ = 1;
  }
  for (std::size_t i = 0; i < count_; ++i) put(list_[i].key, list_[i].value);
  hashed_ = true;
}

void KeyTable::insert_slowly(std::uint64_t key, std::uint32_t value) {
  if (!hashed_) start_table();
  if (2 * (count_ + 1) > slots_.size()) {  // grow, moving the current entries over
    spare_.swap(slots_);
    slots_.assign(2 * spare_.size(), Slot{});
    const std::uint32_t stamp = stamp_;
    stamp_ = 1;
    for (const Slot& slot : spare_) {
      if (slot.stamp == stamp) put(slot.key, slot.value);
    }
  }
  put(key, value);
  ++count_;
}

void CandidateSet::reserve(std::size_t candidates, std::size_t slots) {
  if (pool_.size() >= candidates) return;
  const std::size_t had = pool_.size();
  pool_.resize(candidates);
  // sort_and_trim()'s indices, made with the pool rather than when a frame first needs them.
  rank_.reserve(candidates);
  at_.reserve(candidates);
  where_.reserve(candidates);
  for (std::size_t i = had; i < pool_.size(); ++i) {
    pool_[i].points.reserve(slots);
    pool_[i].positions.reserve(slots);
  }
}

Candidate& CandidateSet::add(std::size_t slots) {
  // Grown in steps that double it, each candidate's buffers sized for this part.
  if (size_ == pool_.size()) reserve(std::max<std::size_t>(64, 2 * pool_.size()), slots);
  Candidate& c = pool_[size_++];
  c.points.assign(slots, -1);
  c.positions.resize(slots);
  c.observed = 0;
  c.residual_mm = 0;
  c.score = 0;
  return c;
}

void CandidateSet::sort_and_trim(std::size_t limit) {
  // Ranked on a total order: equal scores by their points, so the order does not depend on the
  // order the search found them in (no two candidates have the same points). Indices are ranked,
  // only as far as the best `limit`, and only those candidates are then swapped into place
  // (swapping keeps their inner buffers alive): in an occluded crowd a part has dozens.
  auto before = [](const Candidate& a, const Candidate& b) {
    if (a.score != b.score) return a.score > b.score;
    return a.points < b.points;
  };
  if (size_ <= limit) {  // none dropped: sorted in place
    std::sort(pool_.begin(), pool_.begin() + static_cast<std::ptrdiff_t>(size_), before);
    return;
  }
  const std::size_t keep = limit;
  rank_.resize(size_);
  for (std::size_t i = 0; i < size_; ++i) rank_[i] = static_cast<std::uint32_t>(i);
  auto ranks_before = [&](std::uint32_t x, std::uint32_t y) { return before(pool_[x], pool_[y]); };
  const auto first = rank_.begin(), kept = first + static_cast<std::ptrdiff_t>(keep);
  std::nth_element(first, kept, rank_.end(), ranks_before);
  std::sort(first, kept, ranks_before);
  // at_[position]: the candidate there now; where_[candidate]: its position now.
  at_.resize(size_);
  where_.resize(size_);
  for (std::size_t i = 0; i < size_; ++i) at_[i] = where_[i] = static_cast<std::uint32_t>(i);
  for (std::size_t k = 0; k < keep; ++k) {
    const std::uint32_t wanted = rank_[k];
    const std::uint32_t from = where_[wanted];
    if (from == k) continue;
    std::swap(pool_[k], pool_[from]);
    const std::uint32_t displaced = at_[k];
    at_[from] = displaced;
    where_[displaced] = from;
    at_[k] = wanted;
    where_[wanted] = static_cast<std::uint32_t>(k);
  }
  size_ = keep;
}

namespace {
// Widening of a range query so that float rounding of the table never drops a pair.
constexpr double kIndexSlackMm = 0.5;
}  // namespace

namespace {

double longest_side(const Part& part) {
  double longest = 0;
  for (const auto& s : part.seeds) {
    longest = std::max({longest, part.dist(s.a, s.b) + part.tol(s.a, s.b),
                        part.dist(s.a, s.c) + part.tol(s.a, s.c),
                        part.dist(s.b, s.c) + part.tol(s.b, s.c)});
  }
  return longest;
}

}  // namespace

double longest_seed_side(const Model& model) {
  double longest = 0;
  for (const auto& part : model.parts) longest = std::max(longest, longest_side(part));
  return longest + kIndexSlackMm;
}

double longest_seed_side(const Model& model, const std::vector<int>& parts) {
  double longest = 0;
  for (const int p : parts) {
    longest = std::max(longest, longest_side(model.parts.at(static_cast<std::size_t>(p))));
  }
  // The end of the bucket that holds the longest side: that bucket whole, as in the model's.
  const double bucket = DistanceTable::kBucketMm;
  const double whole = (std::floor((longest + kIndexSlackMm) / bucket) + 1) * bucket;
  return std::min(whole, longest_seed_side(model));
}

double slot_misfit(const Part& part, const Candidate& c, std::size_t slot) {
  return distance(c.pose.apply(part.shape[slot]), c.positions[slot]) / part.radius[slot];
}

namespace {

/// What an observed marker at misfit `e` (as slot_misfit() measures it) adds to a score.
double misfit_score(double e) { return 1.0 - kMisfitWeight * std::min(1.0, e * e); }

}  // namespace

double slot_score(const Part& part, const Candidate& c, std::size_t slot) {
  return misfit_score(slot_misfit(part, c, slot));
}

namespace {

// A shape within this of a calibrated one (largest pairwise-distance difference, over the
// observed markers) costs nothing; the penalty then grows to its cap kShapeScaleMm beyond.
constexpr double kShapeFreeMm = 3.0;
constexpr double kShapeScaleMm = 6.0;
constexpr double kShapePenaltyCap = 1.0;

/// The part's shape exemplars by pair, as scratch.columns[pair * exemplars + e], so that the
/// distance to every exemplar is one loop over contiguous floats. Exemplars change between
/// frames (with adaptation, the run-time one every few frames): unless the part's stamp says the
/// columns were made from these very exemplars, each is compared with the copy the columns were
/// made from, and only those that differ are written again.
void gather_exemplars(const Part& part, CandidateSet::Scratch& scratch) {
  const std::size_t shapes = part.shape_exemplars.size();
  const std::size_t pairs = part.size() * (part.size() - 1) / 2;
  // Another count of exemplars or of markers (a part of another model): all are written.
  const bool all = scratch.made_from.size() != shapes * pairs ||
                   scratch.columns.size() != shapes * pairs || scratch.worst.size() != shapes;
  if (all) {
    make_room(scratch.made_from, shapes * pairs);
    make_room(scratch.columns, shapes * pairs);
    make_room(scratch.worst, shapes);
    scratch.made_from.resize(shapes * pairs);
    scratch.columns.resize(shapes * pairs);
    scratch.worst.resize(shapes);
  }
  // The stamp spares reading the exemplars (scattered on the heap, and cold by now).
  if (!all && part.shapes_stamp != 0 && part.shapes_stamp == scratch.made_from_stamp) return;
  scratch.made_from_stamp = part.shapes_stamp;
  for (std::size_t e = 0; e < shapes; ++e) {
    const float* shape = part.shape_exemplars[e].data();
    float* copy = &scratch.made_from[e * pairs];
    if (!all && std::memcmp(shape, copy, pairs * sizeof(float)) == 0) continue;
    for (std::size_t k = 0; k < pairs; ++k) {
      copy[k] = shape[k];
      scratch.columns[k * shapes + e] = shape[k];
    }
  }
}

/// The smallest of `n` > 0 finite floats. Without a branch on each (std::min_element's compare
/// follows no pattern here), four at a time where SSE2 is there.
float smallest(const float* v, std::size_t n) {
  std::size_t k = 0;
  float least = v[0];
#if defined(__SSE2__)
  if (n >= 4) {
    __m128 m = _mm_loadu_ps(v);
    for (k = 4; k + 4 <= n; k += 4) m = _mm_min_ps(m, _mm_loadu_ps(v + k));
    m = _mm_min_ps(m, _mm_shuffle_ps(m, m, _MM_SHUFFLE(1, 0, 3, 2)));
    m = _mm_min_ps(m, _mm_shuffle_ps(m, m, _MM_SHUFFLE(2, 3, 0, 1)));
    least = _mm_cvtss_f32(m);
  }
#endif
  for (; k < n; ++k) least = std::min(least, v[k]);
  return least;
}

/// How unlike every shape seen in calibration the candidate's observed markers are: over the
/// exemplars, the smallest of the largest pairwise-distance difference.
double shape_penalty(const Part& part, const Candidate& c, const DistanceTable& table,
                     CandidateSet::Scratch& scratch) {
  const std::size_t shapes = part.shape_exemplars.size();
  if (shapes == 0) return 0;
  float* worst = scratch.worst.data();
  std::fill(worst, worst + shapes, 0.0f);
  for (std::size_t i = 0; i < part.size(); ++i) {
    if (c.points[i] < 0) continue;
    for (std::size_t j = i + 1; j < part.size(); ++j) {
      if (c.points[j] < 0) continue;
      // The table's distance is the same float as one computed from the two points.
      const float d =
          table.at(static_cast<std::size_t>(c.points[i]), static_cast<std::size_t>(c.points[j]));
      const float* column = &scratch.columns[part.pair_index(i, j) * shapes];
      for (std::size_t e = 0; e < shapes; ++e) {
        worst[e] = std::max(worst[e], std::abs(d - column[e]));
      }
    }
  }
  const float best = smallest(worst, shapes);
  if (best <= kShapeFreeMm) return 0;
  const double excess = (best - kShapeFreeMm) / kShapeScaleMm;
  return kShapePenaltyCap * std::min(1.0, excess * excess);
}

bool uses(const Candidate& c, int point) {
  return std::find(c.points.begin(), c.points.end(), point) != c.points.end();
}

/// Nearest observed point to `at` within `radius`, not already in `c`; -1 if none. Among
/// points equally near, the lowest index (as a pass over the points in order would find).
int nearest_free(const DistanceTable& table, const Cloud& cloud, const Candidate& c, const Vec3& at,
                 double radius) {
  int best = -1;
  double best_d2 = radius * radius;
  table.for_each_near(at, radius, [&](std::uint32_t i) {
    const int pi = static_cast<int>(i);
    const double d2 = squared_distance(cloud.points[i], at);
    if ((d2 < best_d2 || (d2 == best_d2 && best >= 0 && pi < best)) && !uses(c, pi)) {
      best_d2 = d2;
      best = pi;
    }
  });
  return best;
}

/// The pose of the observed points; the residual is left to finish_candidate(). `from` and `to`
/// hold part.size() points each (reused, so that nothing is set up per call).
void fit_observed(const Part& part, Candidate& c, Vec3* from, Vec3* to) {
  std::size_t n = 0;
  for (std::size_t s = 0; s < part.size(); ++s) {
    if (c.points[s] < 0) continue;
    from[n] = part.shape[s];
    to[n] = c.positions[s];
    ++n;
  }
  c.pose = fit_rigid(from, to, n);
}

/// From the final pose: the observed count, the residual, the estimates of unseen markers and the
/// score, each observed marker's misfit computed once for all of them (the residual summed in slot
/// order, as rms_residual() sums it). Returns whether the fit is tight.
bool finish_candidate(const Part& part, const DistanceTable& table, CandidateSet::Scratch& scratch,
                      Candidate& c) {
  int loose = 0;
  double sum = 0, score = 0;
  c.observed = 0;
  for (std::size_t s = 0; s < part.size(); ++s) {
    const Vec3 at = c.pose.apply(part.shape[s]);
    if (c.points[s] < 0) {
      c.positions[s] = at;
      continue;
    }
    ++c.observed;
    const double d2 = squared_distance(at, c.positions[s]);
    sum += d2;
    const double e = std::sqrt(d2) / part.radius[s];
    score += misfit_score(e);
    if (e > kTightMisfit) ++loose;
  }
  c.residual_mm = c.observed > 0 ? std::sqrt(sum / c.observed) : 0;
  c.score = score - shape_penalty(part, c, table, scratch);
  return loose <= 1;
}

/// Whether the triangle p-q-r, placed at `pose`, finds another marker of the part: a point other
/// than its three within the marker's radius of where the pose puts it (what place_from_seed()
/// would take). `others` are the part's slots off the seed.
bool reaches_another(const Part& part, const Cloud& cloud, const DistanceTable& table,
                     const std::vector<std::size_t>& others, const Pose& pose, int p, int q,
                     int r) {
  for (const std::size_t s : others) {
    const Vec3 at = pose.apply(part.shape[s]);
    const double r2 = part.radius[s] * part.radius[s];
    bool found = false;
    table.for_each_near(at, part.radius[s], [&](std::uint32_t i) {
      const int pi = static_cast<int>(i);
      found |= pi != p && pi != q && pi != r && squared_distance(cloud.points[i], at) < r2;
    });
    if (found) return true;
  }
  return false;
}

/// Completes a candidate from its seed triangle, placed at `pose`: other vertices, final fit and
/// score (the slots to look up are scratch.others). A bare triangle, one that reaches_another()
/// found reaching no other marker at this pose, skips the look-ups: they would find nothing.
/// Returns whether the fit is tight.
bool place_from_seed(const Part& part, const Cloud& cloud, const DistanceTable& table,
                     const SeedTriangle& seed, const Pose& pose, int p, int q, int r, bool bare,
                     CandidateSet::Scratch& scratch, Candidate& c) {
  const auto a = static_cast<std::size_t>(seed.a), b = static_cast<std::size_t>(seed.b),
             cs = static_cast<std::size_t>(seed.c);
  c.points[a] = p;
  c.points[b] = q;
  c.points[cs] = r;
  c.positions[a] = cloud.points[p];
  c.positions[b] = cloud.points[q];
  c.positions[cs] = cloud.points[r];
  c.pose = pose;
  if (bare) return finish_candidate(part, table, scratch, c);
  bool grew = false;
  for (const std::size_t s : scratch.others) {
    const int found = nearest_free(table, cloud, c, c.pose.apply(part.shape[s]), part.radius[s]);
    if (found < 0) continue;
    c.points[s] = found;
    c.positions[s] = cloud.points[found];
    grew = true;
  }
  if (grew) {
    fit_observed(part, c, scratch.from.data(), scratch.to.data());
    // A point taken on the triangle's rough pose may not survive the better fit.
    bool dropped = false;
    for (const std::size_t s : scratch.others) {
      if (c.points[s] < 0) continue;
      if (slot_misfit(part, c, s) > 1.0) {
        c.points[s] = -1;
        dropped = true;
      }
    }
    if (dropped) fit_observed(part, c, scratch.from.data(), scratch.to.data());
  }
  return finish_candidate(part, table, scratch, c);
}

bool same_assignment(const Candidate& x, const Candidate& y) { return x.points == y.points; }

/// Hash of a candidate's points: most different assignments differ in it.
std::uint64_t points_key(const std::vector<int>& points) {
  std::uint64_t h = 1469598103934665603ull;
  for (const int p : points) h = (h ^ static_cast<std::uint32_t>(p)) * 1099511628211ull;
  return h;
}

/// Three point indices (or -1) in one word; indices are below 65535.
std::uint64_t triple_key(int p, int q, int r) {
  auto bits = [](int v) { return static_cast<std::uint64_t>(static_cast<std::uint16_t>(v)); };
  return bits(p) << 32 | bits(q) << 16 | bits(r);
}

/// Per point, the points whose distance d from it has |d - length| <= tol (float, as the table
/// holds it), from the pairs in the range query [lo, hi] (already widened for rounding), as lists
/// in scratch.head / scratch.next / scratch.neighbours. Linked lists cost
/// one fill of the heads and two entries a pair; offsets by point would cost passes over every
/// point, and a large cloud has many more points than pairs at one length.
void index_neighbours(const DistanceTable& table, std::size_t points, double lo, double hi,
                      float length, float tol, CandidateSet::Scratch& scratch) {
  auto& head = scratch.head;
  auto& next = scratch.next;
  auto& nb = scratch.neighbours;
  make_room(head, points);
  head.assign(points, CandidateSet::Scratch::kNoEntry);
  // Sized for every pair the range holds, so that entries are written without a check (and
  // with room to spare from the first frame, as the count varies from frame to frame).
  const std::size_t at_most = 2 * table.count_in_range(lo, hi);
  if (next.size() < at_most) {
    make_room(next, std::max(at_most, 8 * points));
    make_room(nb, std::max(at_most, 8 * points));
    next.resize(at_most);
    nb.resize(at_most);
  }
  std::uint32_t* next_of = next.data();
  std::uint16_t* point_of = nb.data();
  std::uint32_t entries = 0;
  auto link = [&](std::uint16_t from, std::uint16_t to) {
    next_of[entries] = head[from];
    point_of[entries] = to;
    head[from] = entries++;
  };
  table.for_each_in_range(lo, hi, [&](const DistanceTable::Pair& p) {
    if (std::abs(p.length - length) > tol) return;
    link(p.i, p.j);
    link(p.j, p.i);
  });
}

/// A seed's three sides, and which of them the search walks, lists and checks. A side matches a
/// length when |length - distance| <= tolerance, in float as the table holds lengths.
struct SidePlan {
  struct Side {
    int u = 0, v = 0;     ///< its ends, as vertices 0, 1, 2 of the seed
    double d = 0, t = 0;  ///< template distance and tolerance
    float length = 0, tol = 0;
    DistanceTable::Band band;  ///< the same length and tolerance, for DistanceTable::within()
    double lo() const { return d - t - kIndexSlackMm; }  ///< range query, widened for rounding
    double hi() const { return d + t + kIndexSlackMm; }
    bool matches(float l) const { return std::abs(l - length) <= tol; }
  };
  Side walked, listed, checked;
  /// The seed vertex the walked and listed sides share, the walked side's other end, the listed
  /// side's other end.
  int first = 0, second = 0, third = 0;
};

/// The side with the fewest pairs of that length is walked, the next fewest gives each pair its
/// third vertices (a list per point from the range index), and the third side checks them: the
/// same triangles in any case, found with the least work.
SidePlan plan_sides(const Part& part, const SeedTriangle& seed, const DistanceTable& table) {
  const int corner[3] = {seed.a, seed.b, seed.c};
  const int ends[3][2] = {{0, 1}, {0, 2}, {1, 2}};
  SidePlan::Side sides[3];
  std::size_t pairs_at[3];
  for (int e = 0; e < 3; ++e) {
    SidePlan::Side& side = sides[e];
    side.u = ends[e][0];
    side.v = ends[e][1];
    side.d = part.dist(corner[side.u], corner[side.v]);
    side.t = part.tol(corner[side.u], corner[side.v]);
    side.length = static_cast<float>(side.d);
    side.tol = static_cast<float>(side.t);
    side.band = DistanceTable::Band(side.length, side.tol);
    pairs_at[e] = table.count_in_range(side.lo(), side.hi());
  }
  int walk = 0;
  for (int e = 1; e < 3; ++e) {
    if (pairs_at[e] < pairs_at[walk]) walk = e;
  }
  int list = walk == 0 ? 1 : 0;
  for (int e = 0; e < 3; ++e) {
    if (e != walk && pairs_at[e] < pairs_at[list]) list = e;
  }
  SidePlan plan;
  plan.walked = sides[walk];
  plan.listed = sides[list];
  plan.checked = sides[3 - walk - list];
  const SidePlan::Side& w = plan.walked;
  const SidePlan::Side& l = plan.listed;
  plan.first = w.u == l.u || w.u == l.v ? w.u : w.v;
  plan.second = w.u == plan.first ? w.v : w.u;
  plan.third = l.u == plan.first ? l.v : l.u;
  return plan;
}

/// One rigid part's search in one frame, the steps of search_part(): the seeds in turn, each
/// seed's triangles found through the range index (find_triangles) and placed (try_triangle),
/// its bare triangles finished last (finish_bare), until some placement holds the whole part.
class PartSearch {
 public:
  PartSearch(const Part& part, const Cloud& cloud, const DistanceTable& table, std::size_t kept,
             std::size_t wanted, CandidateSet& out)
      : part_(part),
        cloud_(cloud),
        table_(table),
        out_(out),
        s_(out.scratch),
        n_(part.size()),
        kept_(kept),
        wanted_(wanted) {
    s_.assignments.clear();
    s_.assignments.reserve();
    s_.triples.reserve();
    make_room(s_.others, n_);
    gather_exemplars(part_, s_);
    if (s_.from.size() < n_) s_.from.resize(n_);
    if (s_.to.size() < n_) s_.to.resize(n_);
    s_.bare.clear();
    make_room(s_.bare, 64);
    s_.whole.clear();
    make_room(s_.whole, wanted_);
  }

  /// The first `seeds` seeds, until the part is complete.
  void run(std::size_t seeds) {
    for (std::size_t k = 0; k < seeds && !complete_; ++k) {
      begin_seed(part_.seeds[k]);
      find_triangles();
      finish_bare();
    }
  }

 private:
  /// The slots off the seed, the seed's triangle template, and the triangles that earlier
  /// seeds' candidates already hold on this seed's vertices (skipped).
  void begin_seed(const SeedTriangle& seed) {
    seed_ = seed;
    const auto sa = static_cast<std::size_t>(seed.a), sb = static_cast<std::size_t>(seed.b),
               sc = static_cast<std::size_t>(seed.c);
    s_.others.clear();
    for (std::size_t s = 0; s < n_; ++s) {
      if (s != sa && s != sb && s != sc) s_.others.push_back(s);
    }
    const Vec3 seed_vertices[3] = {part_.shape[sa], part_.shape[sb], part_.shape[sc]};
    seed_shape_ = prepare_triangle(seed_vertices);
    s_.triples.clear();
    for (std::size_t i = 0; i < out_.size(); ++i) {
      const auto& pts = out_[i].points;
      s_.triples.insert(triple_key(pts[sa], pts[sb], pts[sc]), 0);
    }
    plan_ = plan_sides(part_, seed, table_);
  }

  /// Every point triple whose sides match the seed's: the walked side's pairs, both ways round,
  /// each with the third vertices its listed side offers and the checked side accepts. Where
  /// the index does not reach the listed side's length, a pass over the two rows instead.
  void find_triangles() {
    const SidePlan::Side& walked = plan_.walked;
    const SidePlan::Side& listed = plan_.listed;
    const SidePlan::Side& checked = plan_.checked;
    const bool indexed = listed.hi() <= table_.max_length();
    if (indexed) {
      index_neighbours(table_, cloud_.size, listed.lo(), listed.hi(), listed.length, listed.tol,
                       s_);
    }
    table_.for_each_in_range(walked.lo(), walked.hi(), [&](const DistanceTable::Pair& pr) {
      if (!walked.matches(pr.length)) return;
      // The order of the tries does not matter: sort_and_trim() ranks on a total order.
      for (int way = 0; way < 2; ++way) {
        const std::uint16_t x = way == 0 ? pr.i : pr.j, y = way == 0 ? pr.j : pr.i;
        if (indexed) {
          const std::uint16_t* nb = s_.neighbours.data();
          const std::uint32_t* next = s_.next.data();
          for (std::uint32_t h = s_.head[x]; h != CandidateSet::Scratch::kNoEntry; h = next[h]) {
            if (table_.within(y, nb[h], checked.band)) try_roles(x, y, nb[h]);
          }
        } else {
          for (std::size_t r = 0; r < cloud_.size; ++r) {
            if (table_.within(x, r, listed.band) && table_.within(y, r, checked.band))
              try_roles(x, y, static_cast<int>(r));
          }
        }
      }
    });
  }

  /// The triangle with its points in the plan's roles, in the seed's vertex order.
  void try_roles(int at_first, int at_second, int at_third) {
    int t[3];
    t[plan_.first] = at_first;
    t[plan_.second] = at_second;
    t[plan_.third] = at_third;
    try_triangle(t[0], t[1], t[2], nullptr);
  }

  /// Triangle p-q-r placed on the seed a-b-c, vertex order as given: a candidate unless another
  /// seed already found the placement holding it, or it is the same placement as another. A
  /// part of three markers is whole on any triangle; a bare one of a larger part (it reaches no
  /// other marker) waits in s_.bare with the pose it was found at, unless the part is complete
  /// already. `bare_pose`: such a triangle being finished.
  void try_triangle(int p, int q, int r, const Pose* bare_pose) {
    if (r == p || r == q) return;
    const std::uint64_t triple = triple_key(p, q, r);
    if (s_.triples.contains(triple)) return;
    Pose pose;
    if (bare_pose) {
      pose = *bare_pose;
    } else {
      const Vec3 to[3] = {cloud_.points[p], cloud_.points[q], cloud_.points[r]};
      pose = fit_triangle(seed_shape_, to);
      if (n_ > 3 && !reaches_another(part_, cloud_, table_, s_.others, pose, p, q, r)) {
        if (!complete_) s_.bare.push_back({{p, q, r}, pose});
        return;
      }
    }
    Candidate& c = out_.add(n_);
    const bool is_tight =
        place_from_seed(part_, cloud_, table_, seed_, pose, p, q, r, bare_pose != nullptr, s_, c);
    const std::uint64_t key = points_key(c.points);
    if (s_.assignments.find(key, [&](std::uint32_t i) { return same_assignment(out_[i], c); })) {
      out_.pop();
      return;
    }
    s_.assignments.insert(key, static_cast<std::uint32_t>(out_.size() - 1));
    // Once placements hold every marker of the part, close to the template, once for the part
    // and once for each twin (another subject wearing the same markers stands just as well where
    // the part is looked for), a triangle that finds no other marker of the part is another
    // reading of three points that the part, seen whole, does not need; and later seeds, there
    // for when earlier ones are occluded or deformed, can only find those placements again. (A
    // loose fit of every marker may be the part shifted onto its neighbours' points, so it does
    // not count.)
    if (is_tight && c.observed == static_cast<int>(n_)) note_whole(out_.size() - 1);
    s_.triples.insert(triple, 0);
  }

  /// A close whole placement, counted unless it shares a point with one counted before (then it
  /// is another reading of the same instance, not another instance).
  void note_whole(std::size_t index) {
    const Candidate& c = out_[index];
    for (const std::uint32_t w : s_.whole) {
      for (const int p : c.points) {
        if (uses(out_[w], p)) return;
      }
    }
    s_.whole.push_back(static_cast<std::uint32_t>(index));
    complete_ = s_.whole.size() >= wanted_;
  }

  /// The seed's bare triangles, in the order found, when the seed placed no whole part and
  /// they can still be among the candidates kept.
  void finish_bare() {
    if (!s_.bare.empty() && !complete_ && !bare_outranked()) {
      for (const auto& t : s_.bare) try_triangle(t.points[0], t.points[1], t.points[2], &t.pose);
    }
    s_.bare.clear();
  }

  /// Whether as many candidates as are kept already score more than a bare triangle can (each
  /// of its three markers adds at most 1): it would be trimmed away. A bare candidate holds no
  /// triangle of another seed (it has a marker on three slots only), so leaving it out changes
  /// nothing else the search does.
  bool bare_outranked() const {
    std::size_t above = 0;
    for (std::size_t i = 0; i < out_.size() && above < kept_; ++i) {
      if (out_[i].score > 3.0) ++above;
    }
    return above >= kept_;
  }

  const Part& part_;
  const Cloud& cloud_;
  const DistanceTable& table_;
  CandidateSet& out_;
  CandidateSet::Scratch& s_;
  const std::size_t n_;
  SeedTriangle seed_;
  TriangleTemplate seed_shape_;
  SidePlan plan_;
  const std::size_t kept_;    ///< candidates kept at the end (SearchOptions::max_candidates)
  const std::size_t wanted_;  ///< close whole placements that complete the search: 1 + twins
  bool complete_ = false;
};

}  // namespace

void search_part(const Model& model, int part_index, const Cloud& cloud, const DistanceTable& table,
                 CandidateSet& out, const SearchOptions& options) {
  out.clear();
  out.part = part_index;
  const Part& part = model.parts[static_cast<std::size_t>(part_index)];
  if (!part.rigid() || cloud.size < 3) return;
  const auto p = static_cast<std::size_t>(part_index);
  const std::size_t twins = p < model.shape_twins.size() ? model.shape_twins[p].size() : 0;
  PartSearch search(part, cloud, table, options.max_candidates, 1 + twins, out);
  search.run(std::min(options.max_seeds, part.seeds.size()));
  out.sort_and_trim(options.max_candidates);
}

}  // namespace mocap
