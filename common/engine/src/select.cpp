#include "mocap/engine/select.hpp"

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

const char* to_string(MarkerSource source) {
  switch (source) {
    case MarkerSource::fit:
      return "fit";
    case MarkerSource::links:
      return "links";
    case MarkerSource::hint:
      return "hint";
    case MarkerSource::ambiguous:
      return "ambiguous";
    case MarkerSource::none:
      break;
  }
  return "none";
}

void Labeling::reset(std::size_t marker_count, std::size_t part_count) {
  markers.assign(marker_count, MarkerLabel{});
  parts.assign(part_count, PartPlacement{});
  unlabeled.clear();
  select_nodes = 0;
}

void Labeling::keep_confident(float min_confidence) {
  bool dropped = false;
  for (MarkerLabel& m : markers) {
    if (m.status == MarkerStatus::missing || m.confidence >= min_confidence) continue;
    if (m.point >= 0) unlabeled.push_back(m.point);
    m.status = MarkerStatus::missing;
    m.position = nan_vec();
    m.velocity = nan_vec();
    m.point = -1;
    dropped = true;
  }
  if (dropped) std::sort(unlabeled.begin(), unlabeled.end());
}

namespace {

// A link marker within this distance of a calibration exemplar costs nothing; the penalty then
// grows to its cap at kLinkScaleMm beyond. The cap stays below one marker's score, so a link
// alone never outweighs an observed marker.
constexpr double kLinkAllowanceMm = 20.0;
constexpr double kLinkScaleMm = 60.0;
constexpr double kLinkPenaltyCap = 0.5;
// Farther than this from every place calibration saw it, a link marker rules the pair out.
constexpr double kLinkRejectMm = 150.0;

/// How far the link marker at `at` falls from where calibration saw it in the frame of a part
/// placed at `pose`.
double exemplar_penalty(const PartLink& link, const Pose& pose, const Vec3& at) {
  if (link.exemplars.empty()) return 0;
  const Vec3 local = pose.unapply(at);
  double best = INFINITY;
  constexpr double kFree = kLinkAllowanceMm * kLinkAllowanceMm;
  for (const auto& e : link.exemplars) {
    best = std::min(best, squared_distance(local, e));
    if (best <= kFree) return 0;
  }
  if (best > kLinkRejectMm * kLinkRejectMm) return INFINITY;
  const double excess = std::max(0.0, std::sqrt(best) - kLinkAllowanceMm) / kLinkScaleMm;
  return kLinkPenaltyCap * std::min(1.0, excess * excess);
}

std::size_t uz(int v) { return static_cast<std::size_t>(v); }

/// Penalty of placing linked parts a and b as candidates ca and cb: +inf if a link range between
/// them is broken, else how far their link markers fall from calibration's exemplars.
double pair_penalty(const Model& model, int a, const Candidate& ca, int b, const Candidate& cb) {
  for (int ri : model.pair_ranges[uz(a) * model.parts.size() + uz(b)]) {
    const LinkRange& r = model.link_ranges[uz(ri)];
    const double d = distance(ca.positions[uz(model.marker_slot[uz(r.a)])],
                              cb.positions[uz(model.marker_slot[uz(r.b)])]);
    if (!(d >= r.min_mm && d <= r.max_mm)) return INFINITY;
  }
  double penalty = 0;
  for (const auto& link : model.parts[uz(a)].links) {
    if (link.other_part == b)
      penalty += exemplar_penalty(link, ca.pose, cb.positions[uz(link.other_slot)]);
  }
  for (const auto& link : model.parts[uz(b)].links) {
    if (link.other_part == a)
      penalty += exemplar_penalty(link, cb.pose, ca.positions[uz(link.other_slot)]);
  }
  return penalty;
}

/// Makes room for `n` elements, with as much again to spare, so that a buffer sized from each
/// frame stops growing soon.
template <typename T>
void make_room(std::vector<T>& v, std::size_t n) {
  if (v.capacity() < n) v.reserve(2 * n);
}

/// Sorts [first, last) by `before`, keeping the order of equals, in place: std::stable_sort
/// would allocate a buffer every frame, and the ranges sorted here are a few dozen long.
template <typename T, typename Before>
void stable_insertion_sort(T* first, T* last, Before before) {
  for (T* k = first; k != last; ++k) {
    const T value = *k;
    T* at = k;
    for (; at != first && before(value, *(at - 1)); --at) *at = *(at - 1);
    *at = value;
  }
}

/// The root of p in a union-find forest of `parent`s, halving the path on the way.
int uf_root(std::vector<int>& parent, int p) {
  while (parent[uz(p)] != p) p = parent[uz(p)] = parent[uz(parent[uz(p)])];
  return p;
}

/// Joins the trees of a and b under the lower of their roots.
void uf_join(std::vector<int>& parent, int a, int b) {
  a = uf_root(parent, a);
  b = uf_root(parent, b);
  if (a != b) parent[uz(std::max(a, b))] = std::min(a, b);
}

// Marks a pair term not yet computed (terms are >= 0 or +inf).
constexpr double kNotComputed = -1.0;

/// pair_penalty() of candidate i of part a with candidate j of linked part b, through the
/// selection's table of them (laid out per frame by the Chooser), computed when first asked.
double cached_pair_term(const Model& model, const std::vector<const CandidateSet*>& sets,
                        SelectScratch& s, std::size_t a, std::size_t i, std::size_t b,
                        std::size_t j) {
  const int at = s.pair_index[a * model.parts.size() + b];
  double& term = s.pair_terms[uz(at) + i * sets[b]->size() + j];
  if (term == kNotComputed) {
    term =
        pair_penalty(model, static_cast<int>(a), (*sets[a])[i], static_cast<int>(b), (*sets[b])[j]);
  }
  return term;
}

/// slot_score() of slot t of candidate j of part p, through the selection's cache of them
/// (laid out per frame by the Chooser), computed when first asked.
double cached_slot_score(const Model& model, const std::vector<const CandidateSet*>& sets,
                         SelectScratch& s, std::size_t p, std::size_t j, std::size_t t) {
  const Part& part = model.parts[p];
  double& cached = s.slot_scores[s.slot_base[p] + j * part.size() + t];
  if (std::isnan(cached)) cached = slot_score(part, (*sets[p])[j], t);
  return cached;
}

/// Branch and bound over the parts' candidates; all state lives in the scratch buffers.
/// Pairwise terms between linked parts (broken link ranges, labeling-element penalties) are
/// computed once per candidate pair, the first time the search needs them.
class Chooser {
 public:
  Chooser(const Model& model, const std::vector<const CandidateSet*>& sets,
          const std::vector<std::vector<double>>& scores, SelectScratch& s, std::size_t points,
          std::size_t max_nodes)
      : model_(model), sets_(sets), scores_(scores), s_(s), max_nodes_(max_nodes) {
    order_parts();
    reset_state(points);
    build_pair_terms();
    rank_candidates();
  }

  /// The choice for every part, in groups. Parts no chain of links joins add their scores
  /// independently and compete only for points, so each group of linked parts is solved on its
  /// own; where two groups' choices hold a common point, the two are merged and solved again,
  /// until no point is held by two groups. The groups' best choices then make the best choice
  /// of all (each group's best is the most it can add, whatever the others hold), found with
  /// far fewer nodes than one search over every part when there are several subjects. Returns
  /// the nodes visited.
  std::size_t run() {
    if (start_groups() <= 1) {  // one subject: one search over every part
      s_.active = s_.order;
      limit_ = max_nodes_;
      solve_active();
      return nodes_;
    }
    // Rounds: every group, then those merged, while nodes are left.
    do {
      solve_round();
    } while (merge_overlaps() && nodes_ < max_nodes_);
    return nodes_;
  }

 private:
  /// The rigid parts with candidates, in search order: more markers first (they carry more
  /// geometric evidence, and in the search a point two parts want counts for the one chosen
  /// first), then fewest candidates, whose small branching near the root prunes most.
  void order_parts() {
    s_.order.clear();
    for (std::size_t p = 0; p < model_.parts.size(); ++p) {
      if (sets_[p] && !sets_[p]->empty() && model_.parts[p].rigid())
        s_.order.push_back(static_cast<int>(p));
    }
    stable_insertion_sort(s_.order.data(), s_.order.data() + s_.order.size(), [&](int a, int b) {
      const std::size_t na = model_.parts[uz(a)].size(), nb = model_.parts[uz(b)].size();
      if (na != nb) return na > nb;
      return sets_[uz(a)]->size() < sets_[uz(b)]->size();
    });
  }

  /// Each part's candidates by score with the hint, highest first (equal scores in set order):
  /// the order the search tries them in. Its first way down is then each part's best reading
  /// by the current frame and the past together, the bound that prunes the rest; in the set's
  /// order (the frame's score alone) two subjects of one shape would be tried swapped about as
  /// often as not, and the search spend its nodes before finding them apart.
  void rank_candidates() {
    const std::size_t parts = model_.parts.size();
    s_.by_score_base.assign(parts + 1, 0);
    for (std::size_t p = 0; p < parts; ++p) {
      s_.by_score_base[p + 1] = s_.by_score_base[p] + (sets_[p] ? sets_[p]->size() : 0);
    }
    make_room(s_.by_score, s_.by_score_base[parts]);
    s_.by_score.resize(s_.by_score_base[parts]);
    for (std::size_t p = 0; p < parts; ++p) {
      std::uint32_t* rank = s_.by_score.data() + s_.by_score_base[p];
      const std::size_t n = s_.by_score_base[p + 1] - s_.by_score_base[p];
      const auto& sc = scores_[p];
      for (std::size_t k = 0; k < n; ++k) rank[k] = static_cast<std::uint32_t>(k);
      stable_insertion_sort(rank, rank + n,
                            [&](std::uint32_t a, std::uint32_t b) { return sc[a] > sc[b]; });
    }
  }

  /// The choices, the points' owners and the lazily computed slot scores, all empty.
  void reset_state(std::size_t points) {
    const std::size_t parts = model_.parts.size();
    s_.chosen.assign(parts, -1);
    s_.best.assign(parts, -1);
    make_room(s_.owner, points);
    s_.owner.assign(points, -1);
    s_.slot_base.assign(parts + 1, 0);
    for (std::size_t p = 0; p < parts; ++p) {
      const std::size_t candidates = sets_[p] ? sets_[p]->size() : 0;
      s_.slot_base[p + 1] = s_.slot_base[p] + candidates * model_.parts[p].size();
    }
    make_room(s_.slot_scores, s_.slot_base[parts]);
    s_.slot_scores.assign(s_.slot_base[parts], std::numeric_limits<double>::quiet_NaN());
    // What build_touch() and the forward bound's rows may need, made room for every frame
    // whether a search gets that far or not: a frame that first does must not allocate.
    make_room(s_.point_parts_start, points + 1);
    make_room(s_.point_mark, points);
    make_room(s_.point_fill, points);
    make_room(s_.point_parts, s_.slot_base[parts]);  // at most a (part, point) per slot
    make_room(s_.touching, parts * parts);
    make_room(s_.touch_start, parts + 1);
    make_room(s_.touch, parts * parts);
    make_room(s_.rows, (parts + 1) * parts);
    make_room(s_.row_id, parts + 1);
    make_room(s_.depth, parts);
  }

  /// The groups begin as the model's subjects and props (coarser than the parts that links
  /// join this frame, which is as exact), each marked unsolved; returns how many have parts to
  /// choose for.
  std::size_t start_groups() {
    s_.group = model_.part_group;
    s_.unsolved.assign(model_.parts.size(), 0);
    if (s_.group.size() != model_.parts.size()) return 1;  // a model not indexed: one group
    std::size_t groups = 0;
    for (const int p : s_.order) {
      char& mark = s_.unsolved[uz(s_.group[uz(p)])];
      groups += mark ? 0 : 1;
      mark = 1;
    }
    return groups;
  }

  /// Solves every unsolved group, each with an equal share of the nodes left.
  void solve_round() {
    std::size_t groups = 0;
    for (std::size_t r = 0; r < s_.unsolved.size(); ++r) {
      groups += s_.unsolved[r] && root(static_cast<int>(r)) == static_cast<int>(r) ? 1 : 0;
    }
    for (const int first : s_.order) {
      const int r = root(first);
      if (!s_.unsolved[uz(r)]) continue;
      s_.unsolved[uz(r)] = 0;
      s_.active.clear();
      for (const int p : s_.order) {
        if (root(p) == r) s_.active.push_back(p);
      }
      limit_ = nodes_ + (max_nodes_ > nodes_ ? (max_nodes_ - nodes_) / groups : 0);
      --groups;
      solve_active();
    }
  }

  const Candidate& cand(int part, int i) const { return (*sets_[uz(part)])[uz(i)]; }

  /// What candidate c loses by giving up the points earlier parts already hold (it keeps its
  /// pose and estimates those markers instead); -1 if fewer than 3 of its points would remain.
  /// Slot scores are worked out the first time a search node needs them: in a crowd the same
  /// candidate is weighed at many nodes, and on one subject most are never weighed at all.
  double shared_loss(int part, int i) const {
    const Candidate& c = cand(part, i);
    double loss = 0;
    int kept = 0;
    for (std::size_t s = 0; s < c.points.size(); ++s) {
      const int pt = c.points[s];
      if (pt < 0) continue;
      if (s_.owner[uz(pt)] < 0) {
        ++kept;
        continue;
      }
      loss += cached_slot_score(model_, sets_, s_, uz(part), uz(i), s);
    }
    return kept >= 3 ? loss : -1.0;
  }

  /// Takes the candidate's free points; those already held stay with their owner.
  void claim(const Candidate& c, int part) {
    for (int p : c.points) {
      if (p >= 0 && s_.owner[uz(p)] < 0) s_.owner[uz(p)] = part;
    }
  }
  void release(const Candidate& c, int part) {
    for (int p : c.points) {
      if (p >= 0 && s_.owner[uz(p)] == part) s_.owner[uz(p)] = -1;
    }
  }

  /// Lays out a table per linked part pair; the terms themselves are computed when the search
  /// first needs them (most pairs of candidates are never looked at).
  void build_pair_terms() {
    const std::size_t parts = model_.parts.size();
    s_.pair_index.assign(parts * parts, -1);
    // Per part, the linked parts with candidates (what pair_cost() runs over), in part order.
    make_room(s_.linked, parts * parts);
    s_.linked.clear();
    s_.linked_start.assign(parts + 1, 0);
    std::size_t used = 0;
    for (std::size_t a = 0; a < parts; ++a) {
      s_.linked_start[a] = static_cast<int>(s_.linked.size());
      if (!sets_[a] || sets_[a]->empty()) continue;
      for (std::size_t b = 0; b < parts; ++b) {
        if (a == b || !model_.pair_linked[a * parts + b] || !sets_[b] || sets_[b]->empty())
          continue;
        s_.pair_index[a * parts + b] = static_cast<int>(used);
        s_.linked.push_back(static_cast<int>(b));
        used += sets_[a]->size() * sets_[b]->size();
      }
    }
    s_.linked_start[parts] = static_cast<int>(s_.linked.size());
    make_room(s_.pair_terms, used);
    s_.pair_terms.assign(used, kNotComputed);
  }

  /// Sum of pair terms of candidate i of `part` with every chosen linked part. Each pair's term
  /// is complete in both directions' tables; the part chosen later reads it, so it counts once.
  double pair_cost(int part, int i) const {
    double cost = 0;
    for (int k = s_.linked_start[uz(part)]; k < s_.linked_start[uz(part) + 1]; ++k) {
      const auto q = uz(s_.linked[uz(k)]);
      const int j = s_.chosen[q];
      if (j < 0) continue;
      cost += cached_pair_term(model_, sets_, s_, uz(part), uz(i), q, uz(j));
      if (!std::isfinite(cost)) return cost;
    }
    return cost;
  }

  int root(int p) { return uf_root(s_.group, p); }
  void join(int a, int b) { uf_join(s_.group, a, b); }

  /// Branch and bound over the parts in s_.active; their best choice goes to s_.best.
  void solve_active() {
    s_.bound.assign(s_.active.size() + 1, 0);
    for (std::size_t k = s_.active.size(); k-- > 0;) {
      const auto& sc = scores_[uz(s_.active[k])];
      s_.bound[k] = s_.bound[k + 1] + std::max(0.0, *std::max_element(sc.begin(), sc.end()));
    }
    best_score_ = -kInf;
    solve_start_ = nodes_;
    const std::size_t n = s_.active.size();
    s_.row_id.assign(n + 1, 0);   // node ids start at 1: no row is valid yet
    s_.rows.resize((n + 1) * n);  // room made in reset_state()
    s_.depth.assign(model_.parts.size(), -1);
    for (std::size_t k = 0; k < n; ++k) s_.depth[uz(s_.active[k])] = static_cast<int>(k);
    dfs(0, 0.0);
  }

  bool forward() const { return nodes_ - solve_start_ > kForwardAfter; }

  /// What part `part` can still add given the choices made: its best candidate that keeps 3
  /// points and breaks no link to a chosen part, less what it would lose to them (0 if none).
  double most_of(int part) const {
    const auto& sc = scores_[uz(part)];
    const std::uint32_t* ranked = s_.by_score.data() + s_.by_score_base[uz(part)];
    double most = 0;
    for (std::size_t r = 0; r < sc.size(); ++r) {
      const std::size_t i = ranked[r];
      if (sc[i] <= most) break;  // the rest score no more
      const double loss = shared_loss(part, static_cast<int>(i));
      if (loss < 0) continue;
      const double gain = sc[i] - loss - pair_cost(part, static_cast<int>(i));
      if (std::isfinite(gain)) most = std::max(most, gain);
    }
    return most;
  }

  /// Row k of the forward bound (most_of() of every part at depth k and below, given the choices
  /// above), made whole for the node `id` at depth k; its work counts against the budget.
  void fill_row(std::size_t k, std::size_t id) {
    const std::size_t n = s_.active.size();
    double* row = s_.rows.data() + k * n;
    for (std::size_t d = k; d < n; ++d) row[d] = most_of(s_.active[d]);
    s_.row_id[k] = id;
    nodes_ += (n - k) / kForwardPartsPerNode;
  }

  /// Row k + 1 from row k after `part` (at depth k) chose candidate `chosen` or none (-1): the
  /// same but for the parts the choice can touch (linked to it, or with candidates on points its
  /// candidates hold), for the child node dfs() visits next.
  void next_row(std::size_t k, int part, int chosen) {
    const std::size_t n = s_.active.size();
    const double* row = s_.rows.data() + k * n;
    double* next = s_.rows.data() + (k + 1) * n;
    std::copy(row + k + 1, row + n, next + k + 1);
    if (chosen >= 0) {
      const auto p = uz(part);
      for (int t = s_.touch_start[p]; t < s_.touch_start[p + 1]; ++t) {
        const int q = s_.touch[uz(t)];
        const int d = s_.depth[uz(q)];
        if (d > static_cast<int>(k)) next[d] = most_of(q);
      }
      nodes_ += uz(s_.touch_start[p + 1] - s_.touch_start[p]) / kForwardPartsPerNode;
    }
    s_.row_id[k + 1] = nodes_ + 1;  // the id dfs() gives the next node
  }

  /// Per part, the parts a choice of it can change most_of() for: those linked to it and those
  /// with a candidate on a point one of its candidates holds. Made once a frame, when a search
  /// first uses the forward bound.
  void build_touch() {
    if (touch_built_) return;
    touch_built_ = true;
    const std::size_t parts = model_.parts.size(), points = s_.owner.size();
    // Per point, the parts with a candidate on it, as lists (counted, then filled).
    auto each_part_on_point = [&](auto&& f) {  // every (part, point) once, parts in order
      s_.point_mark.assign(points, -1);
      for (std::size_t p = 0; p < parts; ++p) {
        if (!sets_[p]) continue;
        for (std::size_t i = 0; i < sets_[p]->size(); ++i) {
          for (const int pt : (*sets_[p])[i].points) {
            if (pt < 0 || s_.point_mark[uz(pt)] == static_cast<int>(p)) continue;
            s_.point_mark[uz(pt)] = static_cast<int>(p);
            f(static_cast<int>(p), uz(pt));
          }
        }
      }
    };
    s_.point_parts_start.assign(points + 1, 0);
    each_part_on_point([&](int, std::size_t pt) { ++s_.point_parts_start[pt + 1]; });
    for (std::size_t pt = 0; pt < points; ++pt) {
      s_.point_parts_start[pt + 1] += s_.point_parts_start[pt];
    }
    s_.point_parts.resize(uz(s_.point_parts_start[points]));  // room made in reset_state()
    s_.point_fill.assign(s_.point_parts_start.begin(), s_.point_parts_start.end() - 1);
    each_part_on_point([&](int p, std::size_t pt) { s_.point_parts[uz(s_.point_fill[pt]++)] = p; });
    s_.touching.assign(parts * parts, 0);
    for (std::size_t pt = 0; pt < points; ++pt) {
      for (int a = s_.point_parts_start[pt]; a < s_.point_parts_start[pt + 1]; ++a) {
        for (int b = a + 1; b < s_.point_parts_start[pt + 1]; ++b) {
          const auto x = uz(s_.point_parts[uz(a)]), y = uz(s_.point_parts[uz(b)]);
          s_.touching[x * parts + y] = s_.touching[y * parts + x] = 1;
        }
      }
    }
    s_.touch_start.assign(parts + 1, 0);
    s_.touch.clear();
    for (std::size_t p = 0; p < parts; ++p) {
      s_.touch_start[p] = static_cast<int>(s_.touch.size());
      if (!sets_[p]) continue;
      for (std::size_t q = 0; q < parts; ++q) {
        if (q != p && sets_[q] && (s_.touching[p * parts + q] || model_.pair_linked[p * parts + q]))
          s_.touch.push_back(static_cast<int>(q));
      }
    }
    s_.touch_start[parts] = static_cast<int>(s_.touch.size());
  }

  /// Merges every two groups whose choices hold a common point, and marks the merged groups
  /// to be solved again. Whether any were merged.
  bool merge_overlaps() {
    make_room(s_.point_group, s_.owner.size());  // owner: one per point
    s_.point_group.assign(s_.owner.size(), -1);
    bool merged = false;
    for (const int p : s_.order) {
      if (s_.best[uz(p)] < 0) continue;
      const int g = root(p);
      for (const int pt : cand(p, s_.best[uz(p)]).points) {
        if (pt < 0) continue;
        int& holder = s_.point_group[uz(pt)];
        if (holder < 0) {
          holder = g;
        } else if (root(holder) != root(g)) {
          join(holder, g);
          s_.unsolved[uz(root(g))] = 1;
          merged = true;
        }
      }
    }
    return merged;
  }

  /// Whether the search may go on: within its share of nodes, or still on its first way down
  /// (a choice for every part, however poor, is always made).
  bool budget_left() const { return nodes_ < limit_ || best_score_ == -kInf; }

  void dfs(std::size_t k, double score) {
    const std::size_t id = ++nodes_;
    if (score + s_.bound[k] <= best_score_ + 1e-9) return;
    if (k == s_.active.size()) {
      best_score_ = score;
      for (const int p : s_.active) s_.best[uz(p)] = s_.chosen[uz(p)];
      return;
    }
    // After kForwardAfter nodes, the bound from the choices above: row k of it is made by the
    // parent for this node (next_row), or here in whole.
    if (forward()) {
      build_touch();
      if (s_.row_id[k] != id) fill_row(k, id);
      const double* row = s_.rows.data() + k * s_.active.size();
      double ahead = 0;
      for (std::size_t d = k; d < s_.active.size(); ++d) ahead += row[d];
      if (score + ahead <= best_score_ + 1e-9) return;
    }
    const int part = s_.active[k];
    const CandidateSet& set = *sets_[uz(part)];
    const auto& sc = scores_[uz(part)];
    const std::uint32_t* ranked = s_.by_score.data() + s_.by_score_base[uz(part)];
    for (std::size_t r = 0; r < set.size() && budget_left(); ++r) {
      const std::size_t i = ranked[r];
      // The rest score no more: none of them can beat the best either.
      if (score + sc[i] + s_.bound[k + 1] <= best_score_ + 1e-9) break;
      const Candidate& c = set[i];
      const double loss = shared_loss(part, static_cast<int>(i));
      if (loss < 0) continue;
      const double gain = sc[i] - loss - pair_cost(part, static_cast<int>(i));
      if (!std::isfinite(gain) || score + gain + s_.bound[k + 1] <= best_score_ + 1e-9) continue;
      claim(c, part);
      s_.chosen[uz(part)] = static_cast<int>(i);
      if (s_.row_id[k] == id) next_row(k, part, static_cast<int>(i));
      dfs(k + 1, score + gain);
      s_.chosen[uz(part)] = -1;
      release(c, part);
    }
    if (budget_left()) {
      if (s_.row_id[k] == id) next_row(k, part, -1);
      dfs(k + 1, score);
    }
  }

  const Model& model_;
  const std::vector<const CandidateSet*>& sets_;
  const std::vector<std::vector<double>>& scores_;
  SelectScratch& s_;
  std::size_t max_nodes_;
  std::size_t nodes_ = 0;
  std::size_t limit_ = 0;        ///< the current group's search stops at this many nodes
  std::size_t solve_start_ = 0;  ///< nodes_ when the current group's search began
  bool touch_built_ = false;     ///< build_touch() has run this frame
  /// Nodes of one group's search after which each node is also held to the forward bound
  /// (fill_row, next_row); a node for every kForwardPartsPerNode parts that bound weighs.
  static constexpr std::size_t kForwardAfter = 300;
  static constexpr std::size_t kForwardPartsPerNode = 2;
  static constexpr double kInf = std::numeric_limits<double>::infinity();
  double best_score_ = -kInf;
};

bool labeled(const MarkerLabel& m) { return m.status != MarkerStatus::missing; }

constexpr double kBroken = std::numeric_limits<double>::infinity();
constexpr double kUnchecked = std::numeric_limits<double>::max();
// How far from its predicted place a marker kept from the previous frame may be found.
constexpr double kHintReachMm = 30.0;
// The largest plausible marker movement between two frames (10 m/s at 40 Hz).
constexpr double kMaxStepMm = 250.0;
// Added to the cost of such a point when none of its links can be checked.
constexpr double kUncheckedHint = 1.0;
// Cost of a point found through its links alone, with no prediction from the previous frame.
constexpr double kUnpredicted = 2.0;
// Mismatch of a labeling-element triangle (sum of its two link distances) that costs 1.
constexpr double kElementScaleMm = 20.0;
// Another reading of a pair's two points is ambiguous when its placement costs less than
// kAmbiguousCost more and, labeling elements included, less than kElementAmbiguousCost more.
constexpr double kAmbiguousCost = 0.5;
constexpr double kElementAmbiguousCost = 1.0;

/// The link ranges from marker `m` at `at` to labeled markers: kBroken if one is broken; else,
/// with kCost, the mean normalised deviation from the middle of the ranges, kUnchecked if none
/// could be checked; without kCost, 0.
template <bool kCost>
double check_links(const Model& model, const Labeling& out, int m, const Vec3& at) {
  double cost = 0;
  int checked = 0;
  for (int ri : model.marker_ranges[uz(m)]) {
    const LinkRange& r = model.link_ranges[uz(ri)];
    if (!labeled(out.markers[uz(r.b)])) continue;
    const double d = distance(at, out.markers[uz(r.b)].position);
    if (!(d >= r.min_mm && d <= r.max_mm)) return kBroken;
    if constexpr (kCost) {
      const double mid = 0.5 * (r.min_mm + r.max_mm), half = 0.5 * (r.max_mm - r.min_mm);
      cost += std::abs(d - mid) / std::max(half, 1.0);
      ++checked;
    }
  }
  if constexpr (kCost) return checked ? cost / checked : kUnchecked;
  return 0;
}

/// Cost of giving marker `m` the position `at` (see check_links): callers place nothing
/// through links that cannot be checked.
double link_cost(const Model& model, const Labeling& out, int m, const Vec3& at) {
  return check_links<true>(model, out, m, at);
}

/// Whether giving marker `m` the position `at` breaks a link range to a labeled marker.
bool breaks_link(const Model& model, const Labeling& out, int m, const Vec3& at) {
  return check_links<false>(model, out, m, at) == kBroken;
}

/// Places a loose group (1 or 2 markers) on unused points through its links.
bool place_loose(const Model& model, const Cloud& cloud, int part_index, SelectScratch& s,
                 Labeling& out) {
  const Part& part = model.parts[uz(part_index)];
  const std::size_t n = part.size();
  int best[2] = {-1, -1};
  double best_cost = std::numeric_limits<double>::infinity();
  int best_count = 0;
  // Per marker, the cost of every free point; then the best joint choice: both markers (at
  // their distance) before one, lower cost first.
  auto& cost = s.loose_cost;
  make_room(cost, n * cloud.size);
  cost.assign(n * cloud.size, std::numeric_limits<double>::infinity());
  for (std::size_t slot = 0; slot < n; ++slot) {
    for (std::size_t i = 0; i < cloud.size; ++i) {
      if (s.owner[i] >= 0 || !is_finite(cloud.points[i])) continue;
      const double c = link_cost(model, out, part.markers[slot], cloud.points[i]);
      if (c != kUnchecked) cost[slot * cloud.size + i] = c;  // placed through links only
    }
  }
  auto consider = [&](int count, double c, int p0, int p1) {
    if (count > best_count || (count == best_count && c < best_cost)) {
      best_count = count;
      best_cost = c;
      best[0] = p0;
      best[1] = p1;
    }
  };
  for (std::size_t slot = 0; slot < n; ++slot) {
    for (std::size_t i = 0; i < cloud.size; ++i) {
      const double c = cost[slot * cloud.size + i];
      if (std::isfinite(c))
        consider(1, c, slot == 0 ? static_cast<int>(i) : -1, slot == 1 ? static_cast<int>(i) : -1);
    }
  }
  if (n == 2) {
    const double d = part.dist(0, 1), tol = part.tol(0, 1);
    for (std::size_t i = 0; i < cloud.size; ++i) {
      const double ci = cost[i];
      if (!std::isfinite(ci)) continue;
      for (std::size_t j = 0; j < cloud.size; ++j) {
        const double cj = cost[cloud.size + j];
        if (j == i || !std::isfinite(cj)) continue;
        if (std::abs(distance(cloud.points[i], cloud.points[j]) - d) > tol) continue;
        consider(2, ci + cj, static_cast<int>(i), static_cast<int>(j));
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
    m.source = MarkerSource::links;
    m.point = p;
  }
  placement.pose.translation = out.markers[uz(part.markers[best[0] >= 0 ? 0 : 1])].position;
  return true;
}

/// Has any marker of part p a label in this frame?
bool labeled_any(const Model& model, const Labeling& out, std::size_t p) {
  for (int m : model.parts[p].markers) {
    if (labeled(out.markers[uz(m)])) return true;
  }
  return false;
}

/// Where a marker should be now, from where it was seen in the previous frame, moving at its last
/// velocity.
bool predict(const Labeling& previous, int marker, Vec3& at) {
  const MarkerLabel& prev = previous.markers[uz(marker)];
  // Only what was seen: an estimate carried over frames drifts with every frame. A point left
  // out as ambiguous was seen, and predicts the marker as well as it predicts the other reading.
  const bool ambiguous = prev.source == MarkerSource::ambiguous && is_finite(prev.withheld);
  if (prev.status != MarkerStatus::observed && !ambiguous) return false;
  at = ambiguous ? prev.withheld : prev.position;
  // A jump larger than any body moves between frames means one of the two frames was wrong.
  if (is_finite(prev.velocity) && norm(prev.velocity) < kMaxStepMm) at += prev.velocity;
  return true;
}

/// Rotation by the smallest angle that turns direction `from` onto direction `to`.
Mat3 rotation_between(const Vec3& from, const Vec3& to) {
  const Vec3 a = from / norm(from), b = to / norm(to);
  const Vec3 axis = cross(a, b);
  const double s = norm(axis), c = dot(a, b);
  if (s < 1e-12) return Mat3{};
  const double angle = std::atan2(s, c), h = 0.5 * angle;
  const Vec3 u = axis / s;
  return to_matrix(Quat{std::cos(h), u.x * std::sin(h), u.y * std::sin(h), u.z * std::sin(h)});
}

/// Up to two points of a partly seen rigid part, with the slots they take (-1 where none).
struct PartialPick {
  int slot[2] = {-1, -1};
  int point[2] = {-1, -1};
  double cost = INFINITY;
  int count() const { return slot[0] < 0 ? 0 : (slot[1] < 0 ? 1 : 2); }
};

/// Per slot and point, what labeling that point as that marker costs: near its prediction
/// (last frame's position plus last velocity), or, without one, through its link ranges.
void partial_costs(const Model& model, const Cloud& cloud, const Part& part,
                   const Labeling* previous, const Labeling& out, const SelectScratch& s,
                   std::vector<double>& cost) {
  const std::size_t n = part.size();
  make_room(cost, n * cloud.size);
  cost.assign(n * cloud.size, INFINITY);
  for (std::size_t slot = 0; slot < n; ++slot) {
    // The prediction select() made for this frame (a previous labeling is given with the hint).
    const auto m = uz(part.markers[slot]);
    const bool near = previous && s.predictable[m];
    const Vec3 predicted = near ? s.predicted[m] : Vec3{};
    const double reach = std::max(2 * part.radius[slot], kHintReachMm);
    for (std::size_t i = 0; i < cloud.size; ++i) {
      if (s.owner[i] >= 0 || !is_finite(cloud.points[i])) continue;
      // A broken link range rules a point out. A point near its prediction whose links cannot
      // be checked yet may still be half of a pair, at a higher cost, never alone; a point with
      // no prediction needs its links, and costs more than any predicted one.
      const double links = link_cost(model, out, part.markers[slot], cloud.points[i]);
      if (links == kBroken) continue;
      if (near) {
        const double d = distance(cloud.points[i], predicted);
        if (!(d < reach)) continue;
        cost[slot * cloud.size + i] = d / reach + (links == kUnchecked ? kUncheckedHint : 0.0);
      } else if (links != kUnchecked) {
        cost[slot * cloud.size + i] = kUnpredicted + links;
      }
    }
  }
}

/// Two points and a labeled link marker make a triangle of the labeling element: how close do
/// the two link distances come, together, to one place calibration saw the link marker?
double element_cost(const Part& part, const Cloud& cloud, const Labeling& out, std::size_t a,
                    std::size_t b, std::size_t i, std::size_t j) {
  double total = 0;
  for (const auto& link : part.links) {
    const MarkerLabel& l = out.markers[uz(link.marker)];
    if (!labeled(l) || link.exemplars.empty()) continue;
    const double di = distance(cloud.points[i], l.position);
    const double dj = distance(cloud.points[j], l.position);
    double closest = INFINITY;
    for (const auto& e : link.exemplars) {
      closest = std::min(closest, std::abs(distance(part.shape[a], e) - di) +
                                      std::abs(distance(part.shape[b], e) - dj));
    }
    total += std::min(1.0, closest / kElementScaleMm);
  }
  return total;
}

bool at_template_distance(const Part& part, std::size_t a, std::size_t b, double d) {
  const int ai = static_cast<int>(a), bi = static_cast<int>(b);
  return std::abs(d - part.dist(ai, bi)) <= part.tol(ai, bi);
}

/// The cheapest pair of points at its template distance.
PartialPick best_pair(const Part& part, const Cloud& cloud, const Labeling& out,
                      const std::vector<double>& cost) {
  PartialPick pick;
  const std::size_t n = part.size();
  for (std::size_t a = 0; a < n; ++a) {
    for (std::size_t b = a + 1; b < n; ++b) {
      for (std::size_t i = 0; i < cloud.size; ++i) {
        const double ci = cost[a * cloud.size + i];
        if (!std::isfinite(ci)) continue;
        for (std::size_t j = 0; j < cloud.size; ++j) {
          const double cj = cost[b * cloud.size + j];
          if (j == i || !std::isfinite(cj) || ci + cj >= pick.cost) continue;
          if (!at_template_distance(part, a, b, distance(cloud.points[i], cloud.points[j]))) {
            continue;
          }
          const double c = ci + cj + element_cost(part, cloud, out, a, b, i, j);
          if (c >= pick.cost) continue;
          pick.cost = c;
          pick.slot[0] = static_cast<int>(a);
          pick.slot[1] = static_cast<int>(b);
          pick.point[0] = static_cast<int>(i);
          pick.point[1] = static_cast<int>(j);
        }
      }
    }
  }
  return pick;
}

/// The same two points given to two other markers of the part (or swapped) at their template
/// distance: if that fits about as well, the evidence cannot tell which markers these are.
/// Keeps only a point that has its marker in every such reading (possibly none).
void drop_ambiguous(const Part& part, const Cloud& cloud, const Labeling& out,
                    const std::vector<double>& cost, PartialPick& pick) {
  const auto i = uz(pick.point[0]), j = uz(pick.point[1]);
  const double dij = distance(cloud.points[i], cloud.points[j]);
  bool keep[2] = {true, true};
  for (std::size_t a = 0; a < part.size(); ++a) {
    for (std::size_t b = 0; b < part.size(); ++b) {
      if (a == b || (a == uz(pick.slot[0]) && b == uz(pick.slot[1]))) continue;
      const double alt = cost[a * cloud.size + i] + cost[b * cloud.size + j];
      if (!(alt < pick.cost + kAmbiguousCost) || !at_template_distance(part, a, b, dij)) continue;
      if (!(alt + element_cost(part, cloud, out, a, b, i, j) < pick.cost + kElementAmbiguousCost)) {
        continue;
      }
      keep[0] = keep[0] && a == uz(pick.slot[0]);
      keep[1] = keep[1] && b == uz(pick.slot[1]);
    }
  }
  if (!keep[0] && !keep[1]) {
    pick = PartialPick{};
    pick.cost = -INFINITY;  // decided: nothing, not even a single point
    return;
  }
  if (!keep[0]) {
    pick.slot[0] = pick.slot[1];
    pick.point[0] = pick.point[1];
  }
  if (!keep[0] || !keep[1]) pick.slot[1] = pick.point[1] = -1;
}

/// The single point nearest its prediction, when there is no pair.
PartialPick best_single(const Part& part, const Cloud& cloud, const std::vector<double>& cost) {
  PartialPick pick;
  double best = kUncheckedHint;  // a single point must be predicted and link-checked
  for (std::size_t a = 0; a < part.size(); ++a) {
    for (std::size_t i = 0; i < cloud.size; ++i) {
      if (cost[a * cloud.size + i] < best) {
        best = cost[a * cloud.size + i];
        pick.slot[0] = static_cast<int>(a);
        pick.point[0] = static_cast<int>(i);
      }
    }
  }
  pick.cost = best;
  return pick;
}

/// Last frame's pose, turned and moved onto the points picked.
Pose pose_from_previous(const Part& part, const Cloud& cloud, const Pose& before,
                        const PartialPick& pick) {
  Pose pose = before;
  const auto s0 = uz(pick.slot[0]);
  const Vec3 p0 = cloud.points[uz(pick.point[0])];
  if (pick.count() == 2) {
    const auto s1 = uz(pick.slot[1]);
    const Vec3 p1 = cloud.points[uz(pick.point[1])];
    const Mat3 turn =
        rotation_between(before.apply(part.shape[s1]) - before.apply(part.shape[s0]), p1 - p0);
    pose.rotation = turn * before.rotation;
    pose.translation = (p0 + p1) * 0.5 - pose.rotation * ((part.shape[s0] + part.shape[s1]) * 0.5);
  } else {
    pose.translation += p0 - pose.apply(part.shape[s0]);
  }
  return pose;
}

/// A rigid part seen on fewer than 3 markers. Its markers are looked for near their predicted
/// places, or, without a prediction, anywhere inside their link ranges; two of them at their
/// template distance if possible, else one near its prediction. With last frame's pose, turned
/// and moved onto the points found, the part is placed and its other markers looked up or
/// estimated; without it the points found are labeled and the part stays unplaced (two points
/// do not fix a pose).
void place_partial(const Model& model, const Cloud& cloud, int part_index, const Labeling* previous,
                   SelectScratch& s, Labeling& out) {
  const Part& part = model.parts[uz(part_index)];
  auto& cost = s.loose_cost;
  partial_costs(model, cloud, part, previous, out, s, cost);
  PartialPick pick = best_pair(part, cloud, out, cost);
  if (pick.count() == 2) drop_ambiguous(part, cloud, out, cost, pick);
  if (pick.count() == 0 && pick.cost != -INFINITY) pick = best_single(part, cloud, cost);
  if (pick.count() == 0) return;
  for (int k = 0; k < pick.count(); ++k) {
    MarkerLabel& m = out.markers[uz(part.markers[uz(pick.slot[k])])];
    m.position = cloud.points[uz(pick.point[k])];
    m.status = MarkerStatus::observed;
    m.source = MarkerSource::hint;
    m.point = pick.point[k];
    s.owner[uz(pick.point[k])] = part_index;
  }
  const PartPlacement* before = previous ? &previous->parts[uz(part_index)] : nullptr;
  if (!before || !before->found) return;
  PartPlacement& placement = out.parts[uz(part_index)];
  placement.found = true;
  placement.from_hint = true;
  placement.hint_age = before->hint_age + 1;
  placement.observed = pick.count();
  placement.pose = pose_from_previous(part, cloud, before->pose, pick);
  // The rest: an unused point where the new pose puts the marker, else an estimate.
  for (std::size_t slot = 0; slot < part.size(); ++slot) {
    MarkerLabel& m = out.markers[uz(part.markers[slot])];
    if (labeled(m)) continue;
    const Vec3 at = placement.pose.apply(part.shape[slot]);
    int near = -1;
    double near_d2 = part.radius[slot] * part.radius[slot];
    for (std::size_t i = 0; i < cloud.size; ++i) {
      const double d2 = squared_distance(cloud.points[i], at);
      if (s.owner[i] < 0 && d2 < near_d2 &&
          !breaks_link(model, out, part.markers[slot], cloud.points[i])) {
        near_d2 = d2;
        near = static_cast<int>(i);
      }
    }
    m.source = MarkerSource::hint;
    if (near >= 0) {
      m.position = cloud.points[uz(near)];
      m.status = MarkerStatus::observed;
      m.point = near;
      s.owner[uz(near)] = part_index;
      ++placement.observed;
    } else {
      m.position = at;
      m.status = MarkerStatus::estimated;
    }
  }
}

/// Labeling-element penalty of placing rigid part `p` as candidate `c`, against every labeled
/// marker of the final frame: its own links, and the links of placed rigid parts that name it.
/// +inf if a link range to a labeled marker is broken.
double final_link_penalty(const Model& model, const Labeling& out, std::size_t p,
                          const Candidate& c) {
  const Part& part = model.parts[p];
  for (std::size_t slot = 0; slot < part.size(); ++slot) {
    if (breaks_link(model, out, part.markers[slot], c.positions[slot])) return INFINITY;
  }
  double penalty = 0;
  for (const auto& link : part.links) {
    const MarkerLabel& m = out.markers[uz(link.marker)];
    if (labeled(m)) penalty += exemplar_penalty(link, c.pose, m.position);
  }
  for (const auto& [q, k] : model.links_to[p]) {
    if (uz(q) == p || !model.parts[uz(q)].rigid() || !out.parts[uz(q)].found) continue;
    const PartLink& link = model.parts[uz(q)].links[uz(k)];
    penalty += exemplar_penalty(link, out.parts[uz(q)].pose, c.positions[uz(link.other_slot)]);
  }
  return penalty;
}

/// The selection saw only the rigid parts it chose. Once loose groups and parts kept from the
/// previous frame are placed too, each chosen part may switch to another candidate on exactly
/// the same points (a permutation, such as two wrist markers swapped) whose labeling elements
/// agree better with everything now labeled.
void refine_permutations(const Model& model, const std::vector<const CandidateSet*>& sets,
                         SelectScratch& s, Labeling& out) {
  auto same_points = [](const Candidate& a, const Candidate& b) {
    if (a.observed != b.observed) return false;
    for (int pt : a.points) {
      if (pt >= 0 && std::find(b.points.begin(), b.points.end(), pt) == b.points.end())
        return false;
    }
    return true;
  };
  for (std::size_t p = 0; p < model.parts.size(); ++p) {
    const int chosen = s.best[p];
    if (chosen < 0 || out.parts[p].from_hint) continue;
    const CandidateSet& set = *sets[p];
    const Candidate& current = set[uz(chosen)];
    // Only a candidate whose points all stayed with this part can be permuted safely.
    if (out.parts[p].observed != current.observed) continue;
    std::size_t best = uz(chosen);
    // The chosen candidate's value is needed only when it has a permutation (most have none).
    double best_value = 0;
    bool valued = false;
    for (std::size_t j = 0; j < set.size(); ++j) {
      if (j == uz(chosen) || !same_points(set[j], current)) continue;
      if (!valued) {
        best_value = current.score - final_link_penalty(model, out, p, current);
        valued = true;
      }
      // Penalties are never negative: a candidate scoring no more than the best value so far
      // cannot beat it, whatever its links.
      if (set[j].score <= best_value) continue;
      const double value = set[j].score - final_link_penalty(model, out, p, set[j]);
      if (value > best_value) {
        best_value = value;
        best = j;
      }
    }
    if (best == uz(chosen)) continue;
    const Part& part = model.parts[p];
    const Candidate& c = set[best];
    s.best[p] = static_cast<int>(best);
    out.parts[p].pose = c.pose;
    out.parts[p].residual_mm = c.residual_mm;
    for (std::size_t slot = 0; slot < part.size(); ++slot) {
      MarkerLabel& m = out.markers[uz(part.markers[slot])];
      m.point = c.points[slot];
      m.position = c.positions[slot];
      m.status = c.points[slot] >= 0 ? MarkerStatus::observed : MarkerStatus::estimated;
      m.source = MarkerSource::fit;
    }
  }
}

}  // namespace

namespace {

/// Where the hint puts each marker this frame (its last position plus its last velocity),
/// worked out once for every candidate that holds it.
void predict_markers(const Model& model, const Labeling& previous, SelectScratch& s) {
  make_room(s.predicted, model.marker_count());
  make_room(s.predictable, model.marker_count());
  s.predicted.resize(model.marker_count());
  s.predictable.resize(model.marker_count());
  for (std::size_t m = 0; m < model.marker_count(); ++m) {
    s.predictable[m] = predict(previous, static_cast<int>(m), s.predicted[m]);
  }
}

/// Whether marker m, in slot `slot` of its part, is found at `at` where the hint predicts it:
/// within the marker's lookup radius of the prediction (s.predicted, by predict_markers()), or
/// kHintReachMm for a part made without radii.
bool where_predicted(const Part& part, std::size_t slot, std::size_t m, const Vec3& at,
                     const SelectScratch& s) {
  const double reach = slot < part.radius.size() ? part.radius[slot] : kHintReachMm;
  return s.predictable[m] && distance(s.predicted[m], at) < reach;
}

/// Each candidate's score with the small continuity bonus of the hint (per marker found where
/// the previous frame predicts it), into s.scores.
void hinted_scores(const Model& model, const std::vector<const CandidateSet*>& sets, bool hint,
                   double bonus, SelectScratch& s) {
  auto& scores = s.scores;
  scores.resize(model.parts.size());
  for (std::size_t p = 0; p < model.parts.size(); ++p) {
    scores[p].clear();
    if (!sets[p]) continue;
    make_room(scores[p], std::max<std::size_t>(sets[p]->size(), 32));
    const Part& part = model.parts[p];
    for (std::size_t i = 0; i < sets[p]->size(); ++i) {
      const Candidate& c = (*sets[p])[i];
      double score = c.score;
      if (hint) {
        for (std::size_t slot = 0; slot < part.size(); ++slot) {
          const auto m = uz(part.markers[slot]);
          if (c.points[slot] >= 0 && where_predicted(part, slot, m, c.positions[slot], s)) {
            score += bonus;
          }
        }
      }
      scores[p].push_back(score);
    }
  }
}

/// A point that two chosen candidates share goes to the part it fits best (smallest misfit
/// relative to the marker's radius), into s.owner.
void resolve_shared_points(const Model& model, const std::vector<const CandidateSet*>& sets,
                           std::size_t points, SelectScratch& s) {
  std::fill(s.owner.begin(), s.owner.end(), -1);
  auto& fit = s.owner_fit;
  make_room(fit, points);
  fit.assign(points, INFINITY);
  for (std::size_t p = 0; p < model.parts.size(); ++p) {
    if (s.best[p] < 0) continue;
    const Candidate& c = (*sets[p])[uz(s.best[p])];
    for (std::size_t slot = 0; slot < c.points.size(); ++slot) {
      const int pt = c.points[slot];
      if (pt < 0) continue;
      const double e = slot_misfit(model.parts[p], c, slot);
      if (e < fit[uz(pt)]) {
        fit[uz(pt)] = e;
        s.owner[uz(pt)] = static_cast<int>(p);
      }
    }
  }
}

/// Every chosen part as its candidate places it: its own points observed, the markers it lost
/// to another part or never saw estimated from its pose.
void place_chosen(const Model& model, const std::vector<const CandidateSet*>& sets,
                  const SelectScratch& s, Labeling& out) {
  for (std::size_t p = 0; p < model.parts.size(); ++p) {
    const int i = s.best[p];
    if (i < 0) continue;
    const Part& part = model.parts[p];
    const Candidate& c = (*sets[p])[uz(i)];
    PartPlacement& placement = out.parts[p];
    placement.found = true;
    placement.pose = c.pose;
    placement.residual_mm = c.residual_mm;
    placement.observed = 0;
    for (std::size_t slot = 0; slot < part.size(); ++slot) {
      MarkerLabel& m = out.markers[uz(part.markers[slot])];
      m.source = MarkerSource::fit;
      const int pt = c.points[slot];
      if (pt >= 0 && s.owner[uz(pt)] == static_cast<int>(p)) {
        m.position = c.positions[slot];
        m.point = pt;
        m.status = MarkerStatus::observed;
        ++placement.observed;
      } else {
        m.position = c.pose.apply(part.shape[slot]);
        m.status = MarkerStatus::estimated;
      }
    }
  }
}

/// The parts the selection could not choose: loose groups through their links, rigid parts
/// seen on fewer than 3 markers from the previous frame. They can link to each other: two
/// passes let a chain of them resolve.
void place_unchosen(const Model& model, const Cloud& cloud, const Labeling* previous,
                    SelectScratch& s, Labeling& out) {
  for (int pass = 0; pass < 2; ++pass) {
    for (std::size_t p = 0; p < model.parts.size(); ++p) {
      if (out.parts[p].found) continue;
      if (!model.parts[p].rigid()) {
        place_loose(model, cloud, static_cast<int>(p), s, out);
      } else if (!labeled_any(model, out, p)) {
        place_partial(model, cloud, static_cast<int>(p), previous, s, out);
      }
    }
  }
}

/// What candidate j of part p adds with every other part's choice held fixed, as the selection
/// weighs it: its score, less the points other parts hold and its link penalties against the
/// chosen linked parts; -inf if fewer than 3 of its points stay, a link range breaks, or it
/// falls to `needed` or below (the rest of the terms are then not worked out).
double held_value(const Model& model, const std::vector<const CandidateSet*>& sets,
                  SelectScratch& s, std::size_t p, std::size_t j, double needed = -INFINITY) {
  const Part& part = model.parts[p];
  const Candidate& c = (*sets[p])[j];
  double value = s.scores[p][j];
  int kept = 0;
  for (std::size_t t = 0; t < part.size(); ++t) {
    const int pt = c.points[t];
    if (pt < 0) continue;
    const int o = s.owner[uz(pt)];
    if (o < 0 || uz(o) == p) {
      ++kept;
    } else {
      value -= cached_slot_score(model, sets, s, p, j, t);
    }
  }
  if (kept < 3 || value <= needed) return -INFINITY;
  // The pair terms the selection's search left in the scratch, computed here where it never
  // needed them.
  for (int k = s.linked_start[p]; k < s.linked_start[p + 1]; ++k) {
    const auto q = uz(s.linked[uz(k)]);
    if (s.best[q] < 0) continue;
    value -= cached_pair_term(model, sets, s, p, j, q, uz(s.best[q]));
    if (!(value > needed)) return -INFINITY;
  }
  return value;
}

// Margins at or beyond this all give the same confidence (see fit_confidence()); for a part
// seen on fewer than 5 markers already at or beyond kMarginCapFew (which kEstimateMargin does
// not exceed).
constexpr double kMarginCap = 3.0;
constexpr double kMarginCapFew = 2.0;

/// How far the margins of part p's labels are worked out: beyond, no result changes.
double margin_cap(const Labeling& out, std::size_t p) {
  return out.parts[p].observed >= 5 ? kMarginCap : kMarginCapFew;
}

/// Per point labeled through a chosen part's fit, the least the selection would lose by reading
/// it differently, every other part's choice held (s.margin, +inf if no candidate reads it
/// differently): another candidate of the same part that gives this marker another point, or
/// none; or a candidate of another part that takes the point from its owner.
void label_margins(const Model& model, const std::vector<const CandidateSet*>& sets,
                   std::size_t points, SelectScratch& s, const Labeling& out) {
  make_room(s.label_of, points);
  make_room(s.margin, points);
  s.label_of.assign(points, -1);
  s.margin.assign(points, INFINITY);
  for (std::size_t m = 0; m < out.markers.size(); ++m) {
    const MarkerLabel& l = out.markers[m];
    if (l.status == MarkerStatus::observed && l.source == MarkerSource::fit && l.point >= 0)
      s.label_of[uz(l.point)] = static_cast<int>(m);
  }
  const std::size_t parts = model.parts.size();
  s.value_base.assign(parts + 1, 0);
  for (std::size_t p = 0; p < parts; ++p)
    s.value_base[p + 1] =
        s.value_base[p] + (sets[p] && model.parts[p].rigid() ? sets[p]->size() : 0);
  make_room(s.values, s.value_base[parts]);
  make_room(s.value_bounds, s.value_base[parts]);
  s.values.assign(s.value_base[parts], std::numeric_limits<double>::quiet_NaN());
  s.value_bounds.assign(s.value_base[parts], INFINITY);
  // A candidate's held value is worked out only when its score (an upper bound of it) could
  // bring a margin below kMarginCap, beyond which no confidence changes. One cut short at
  // `needed` is at most that: a later ask for as much or more is answered without working.
  auto value = [&](std::size_t p, std::size_t j, double needed) -> double {
    double& v = s.values[s.value_base[p] + j];
    if (!std::isnan(v)) return v > needed ? v : -INFINITY;
    double& bound = s.value_bounds[s.value_base[p] + j];
    if (needed >= bound) return -INFINITY;
    const double got = held_value(model, sets, s, p, j, needed);
    if (got > -INFINITY) {
      v = got;
    } else {
      bound = needed;  // below the bound known so far (or it would have returned above)
    }
    return got;
  };
  auto lower = [&](int pt, double by) {
    double& m = s.margin[uz(pt)];
    m = std::min(m, std::max(0.0, by));
  };
  for (std::size_t p = 0; p < parts; ++p) {
    const std::size_t n = s.value_base[p + 1] - s.value_base[p];
    if (n == 0) continue;
    const Part& part = model.parts[p];
    const CandidateSet& set = *sets[p];
    const auto& sc = s.scores[p];
    const int best = s.best[p];
    const double chosen = best >= 0 ? value(p, uz(best), -INFINITY) : 0.0;
    const double own_cap = margin_cap(out, p);
    for (std::size_t j = 0; j < n; ++j) {
      const Candidate& cj = set[j];
      if (best >= 0 && j != uz(best) && chosen - sc[j] < own_cap) {
        const Candidate& cb = set[uz(best)];
        for (std::size_t t = 0; t < part.size(); ++t) {
          const int pt = cb.points[t];
          if (pt >= 0 && cj.points[t] != pt && s.label_of[uz(pt)] == part.markers[t]) {
            const double v = value(p, j, chosen - own_cap);
            if (v > -INFINITY) lower(pt, chosen - v);
          }
        }
      }
      for (std::size_t t = 0; t < part.size(); ++t) {
        const int pt = cj.points[t];
        if (pt < 0) continue;
        const int g = s.label_of[uz(pt)];
        if (g < 0 || uz(model.marker_part[uz(g)]) == p) continue;
        const auto r = uz(model.marker_part[uz(g)]);
        const double cap = margin_cap(out, r);
        // What the point's owner loses without it.
        const double loss =
            cached_slot_score(model, sets, s, r, uz(s.best[r]), uz(model.marker_slot[uz(g)]));
        // A slot adds at most 1 (slot_score()): most candidates are out of reach without it.
        if (chosen + loss - (sc[j] + 1.0) >= cap) continue;
        const double back = cached_slot_score(model, sets, s, p, j, t);
        if (chosen + loss - (sc[j] + back) >= cap) continue;
        const double v = value(p, j, chosen + loss - back - cap);
        if (v > -INFINITY) lower(pt, chosen + loss - (v + back));
      }
    }
  }
}

// A point whose best other reading loses less than this (in score units, about one per marker)
// is left unlabeled and its marker flagged ambiguous.
constexpr double kAmbiguousMargin = 0.1;
// Estimates kept from the previous frames' pose for longer than this are not published: on the
// shipped recordings they were off by more than 50 mm about as often as not.
constexpr int kHintEstimateFrames = 10;

/// Confidence of a marker observed through its part's fit (see docs/method.md, "Confidence"):
/// the margin to the best other reading, the part's seen markers and its residual, and the
/// point's misfit. The tiers were measured on the shipped recordings, perturbed: at >= 0.9
/// no wrong label in about 50,000.
float fit_confidence(double margin, double misfit, int observed, double residual_mm) {
  const bool fits = misfit < 0.6;
  if (margin >= 2 && observed >= 5 && residual_mm < 5 && fits)
    return static_cast<float>(0.95 + 0.05 * std::min(1.0, margin - 2) * (1 - misfit / 0.6));
  if (margin >= 2 && observed >= 4 && residual_mm < 4 && fits) return 0.92f;
  if (margin >= 1 && residual_mm < 6)
    return static_cast<float>(0.8 + 0.05 * std::min(1.0, margin - 1));
  return static_cast<float>(0.3 + 0.4 * std::min(1.0, margin));
}

// Confidences of labels that rest on less than a part's own fit: on the perturbed recordings
// about 1 in 30 labels through links and 1 in 25 through the previous frames were wrong.
constexpr float kLinksConfidence = 0.6f;
constexpr float kHintConfidence = 0.4f;

// A part fitted on exactly 3 points whose residual exceeds this share of its markers' mean
// lookup radius may be a ghost triangle: its estimates were off by hundreds of mm.
constexpr double kTriangleResidual = 0.5;

double mean_radius(const Part& part) {
  double sum = 0;
  for (const double r : part.radius) sum += r;
  return part.radius.empty() ? 0 : sum / double(part.radius.size());
}

// A part whose seen markers have another reading within this margin may be placed the wrong
// way round: its estimates are withheld.
constexpr double kEstimateMargin = 2.0;

/// The least margin of the part's markers labeled through its fit (+inf if none).
double least_margin(const Part& part, const Labeling& out, const SelectScratch& s) {
  double least = INFINITY;
  for (const int m : part.markers) {
    const MarkerLabel& l = out.markers[uz(m)];
    if (l.status == MarkerStatus::observed && l.source == MarkerSource::fit && l.point >= 0)
      least = std::min(least, s.margin[uz(l.point)]);
  }
  return least;
}

/// An estimate not published: the marker is missing, the estimate kept for the next frame's
/// velocity, as if it had been published.
void withhold(MarkerLabel& l) {
  const Vec3 at = l.position;
  l = MarkerLabel{};
  l.withheld = at;
}

/// Each label's confidence, from what the selection knows of it. A point whose best other
/// reading is within kAmbiguousMargin is left unlabeled and its marker flagged ambiguous;
/// estimates likely off by more than 50 mm become missing: from the part's fit when fewer than
/// 3 of its markers are its own, or 3 with a residual over kTriangleResidual of the lookup
/// radius (the triangle may be a ghost's), or a seen marker with another reading within
/// kEstimateMargin; from the previous frames after kHintEstimateFrames.
void assess_labels(const Model& model, const Cloud& cloud,
                   const std::vector<const CandidateSet*>& sets, SelectScratch& s, Labeling& out) {
  label_margins(model, sets, cloud.size, s, out);
  for (std::size_t m = 0; m < out.markers.size(); ++m) {
    MarkerLabel& l = out.markers[m];
    const auto p = uz(model.marker_part[m]);
    const PartPlacement& placement = out.parts[p];
    if (l.status == MarkerStatus::observed) {
      if (l.source == MarkerSource::fit) {
        const Candidate& c = (*sets[p])[uz(s.best[p])];
        const double misfit = slot_misfit(model.parts[p], c, uz(model.marker_slot[m]));
        l.confidence = fit_confidence(s.margin[uz(l.point)], misfit, placement.observed,
                                      placement.residual_mm);
      } else {
        l.confidence = l.source == MarkerSource::links ? kLinksConfidence : kHintConfidence;
      }
    } else if (l.status == MarkerStatus::estimated) {
      if (l.source == MarkerSource::fit) {
        const bool trusted =
            (placement.observed > 3 ||
             (placement.observed == 3 &&
              placement.residual_mm < kTriangleResidual * mean_radius(model.parts[p]))) &&
            !(least_margin(model.parts[p], out, s) < kEstimateMargin);
        l.confidence = placement.observed > 3 ? 0.8f : 0.6f;
        if (!trusted) withhold(l);
      } else {
        l.confidence =
            static_cast<float>(0.4 * (1 - placement.hint_age / double(kHintEstimateFrames + 1)));
        if (placement.hint_age > kHintEstimateFrames) withhold(l);
      }
    }
  }
  for (std::size_t m = 0; m < out.markers.size(); ++m) {
    MarkerLabel& l = out.markers[m];
    if (l.status != MarkerStatus::observed || l.source != MarkerSource::fit ||
        !(s.margin[uz(l.point)] < kAmbiguousMargin))
      continue;
    s.owner[uz(l.point)] = -1;
    --out.parts[uz(model.marker_part[m])].observed;
    withhold(l);
    l.source = MarkerSource::ambiguous;
  }
}

/// Part p and all its labels withdrawn: its markers missing with source ambiguous (no withheld
/// place, so the next frame predicts nothing from them), its points unlabeled, not found.
void withhold_part(const Model& model, std::size_t p, SelectScratch& s, Labeling& out) {
  for (const int m : model.parts[p].markers) {
    MarkerLabel& l = out.markers[uz(m)];
    if (l.status == MarkerStatus::observed && l.point >= 0 &&
        s.owner[uz(l.point)] == static_cast<int>(p))
      s.owner[uz(l.point)] = -1;
    l = MarkerLabel{};
    l.source = MarkerSource::ambiguous;
  }
  out.parts[p] = PartPlacement{};
}

// Added to Model::group_reach before two labels count as too far apart: the bound is made of
// calibrated ranges, and a marker seen is up to a few millimetres off.
constexpr double kReachSlackMm = 50.0;

/// Withdraws the parts whose observed markers lie farther from those of another part of the same
/// subject than any chain of parts and links between them reaches (Model::group_reach): two
/// such parts cannot both be right. The part that is too far from the most others goes first;
/// when several are as far from as many, all of them (nothing tells which is wrong); again until
/// no two are too far apart. This is what catches a part placed on another subject's markers or
/// on a far ghost, which links to hidden neighbours cannot reject.
void withhold_out_of_reach(const Model& model, SelectScratch& s, Labeling& out) {
  const std::size_t n = model.parts.size();
  if (model.group_reach.size() != n || model.marker_in_group.size() != model.marker_count()) return;
  auto& far = s.far_pairs;
  far.clear();
  // Each group's observed markers, once (their place in the group, part and position), and
  // each part's first one. Every marker is held against every other part's first: a part with
  // one marker out of reach is found through that marker, and a part wholly out of reach
  // through any of its own (a fraction of all pairs, a microsecond a frame less on 48 markers).
  auto& seen = s.reach_seen;
  auto& first = s.reach_first;
  for (std::size_t g = 0; g < n; ++g) {
    const std::vector<int>& members = model.group_markers[g];
    if (members.size() < 2 || model.group_reach[g].size() != members.size() * members.size())
      continue;
    seen.clear();
    first.clear();
    make_room(seen, members.size());
    make_room(first, members.size());
    for (const int m : members) {
      const MarkerLabel& l = out.markers[uz(m)];
      if (l.status != MarkerStatus::observed) continue;
      const int part = model.marker_part[uz(m)];
      if (seen.empty() || seen.back().part != part) first.push_back(seen.size());
      seen.push_back({l.position, model.marker_in_group[uz(m)], part});
    }
    if (first.size() < 2) continue;
    const std::size_t k = members.size();
    const float* reach = model.group_reach[g].data();
    for (const SelectScratch::Seen& x : seen) {
      const float* row = reach + uz(x.slot) * k;
      for (const std::size_t f : first) {
        const SelectScratch::Seen& y = seen[f];
        if (y.part == x.part) continue;
        const double limit = double(row[y.slot]) + kReachSlackMm;
        if (!(squared_distance(x.at, y.at) > limit * limit)) continue;
        const auto pq = std::make_pair(std::min(x.part, y.part), std::max(x.part, y.part));
        if (std::find(far.begin(), far.end(), pq) != far.end()) continue;
        make_room(far, far.size() + 1);
        far.push_back(pq);
      }
    }
  }
  auto& count = s.far_count;
  while (!far.empty()) {
    count.assign(n, 0);
    int most = 0;
    for (const auto& [p, q] : far) {
      most = std::max({most, ++count[uz(p)], ++count[uz(q)]});
    }
    for (std::size_t p = 0; p < n; ++p) {
      if (count[p] == most) withhold_part(model, p, s, out);
    }
    far.erase(std::remove_if(far.begin(), far.end(),
                             [&](const std::pair<int, int>& pq) {
                               return count[uz(pq.first)] == most || count[uz(pq.second)] == most;
                             }),
              far.end());
  }
}

/// Whether a label shows where its marker is this frame: observed, or estimated from its own
/// part's fit on seen points.
bool placed_by_frame(const MarkerLabel& l) {
  return l.status == MarkerStatus::observed ||
         (l.status == MarkerStatus::estimated && l.source == MarkerSource::fit);
}

// Bits of SelectScratch::Twins::flags and class_flags.
constexpr char kPlaced = 1;     // part: a marker placed by the frame
constexpr char kAnchored = 2;   // part, piece, class: a marker found where the past predicts it
constexpr char kHasCopy = 4;    // piece, class: holds a part with a copy on the pair's other
constexpr char kUndecided = 8;  // piece: its naming is decided neither by the frame nor the past

/// Leaves unlabeled the parts of subjects that wear the same markers (Model::subject_twins)
/// whose naming neither this frame nor the previous one decides.
///
/// The links seen this frame (both markers of a link range placed, inside the range) join the
/// placed parts into pieces; a piece lies within one subject. Of two subjects whose parts have
/// copies on each other, a set of pieces can take the other subject's names (each part its
/// copy's, and the pieces holding those copies the first names) without changing a link or a
/// shape: the frame scores both namings alike. The least such set around a piece is its class,
/// the pieces joined through a placed part and its one placed copy on the other subject. A
/// class is decided when one of its markers was found where the previous frame predicts it.
/// When no class of the two subjects is, the class with the most observed markers names the two
/// subjects (either naming is right for it) and decides itself. The other classes that hold a
/// part with a copy on the other subject are left unlabeled (withhold_part()): a shank and foot
/// seen without their thigh and with no past, say, stay unlabeled until a link joins them to
/// their subject.
void withhold_undecided_twins(const Model& model, bool hint, SelectScratch& s, Labeling& out) {
  const std::size_t n = model.parts.size();
  if (model.subject_twins.size() != n || model.part_group.size() != n) return;
  std::size_t copies = 0;
  for (const auto& twins : model.subject_twins) copies += twins.size();
  if (copies == 0) return;
  SelectScratch::Twins& t = s.twins;
  t.piece.resize(n);
  t.klass.resize(n);
  t.weight.assign(n, 0);
  t.flags.assign(n, 0);
  t.class_weight.resize(n);
  t.class_flags.resize(n);
  make_room(t.pairs, copies);
  t.pairs.clear();
  for (std::size_t p = 0; p < n; ++p) {
    t.piece[p] = static_cast<int>(p);
    const Part& part = model.parts[p];
    for (std::size_t slot = 0; slot < part.size(); ++slot) {
      const auto m = uz(part.markers[slot]);
      const MarkerLabel& l = out.markers[m];
      if (!placed_by_frame(l)) continue;
      t.flags[p] |= kPlaced;
      if (l.status != MarkerStatus::observed) continue;
      ++t.weight[p];
      if (hint && where_predicted(part, slot, m, l.position, s)) t.flags[p] |= kAnchored;
    }
  }
  for (const LinkRange& r : model.link_ranges) {
    const MarkerLabel& a = out.markers[uz(r.a)];
    const MarkerLabel& b = out.markers[uz(r.b)];
    if (!placed_by_frame(a) || !placed_by_frame(b)) continue;
    const double d = distance(a.position, b.position);
    if (d >= r.min_mm && d <= r.max_mm)
      uf_join(t.piece, model.marker_part[uz(r.a)], model.marker_part[uz(r.b)]);
  }
  // Per piece (at its root): its weight, and whether it is anchored.
  for (std::size_t p = 0; p < n; ++p) {
    if (!(t.flags[p] & kPlaced)) continue;
    const auto r = uz(uf_root(t.piece, static_cast<int>(p)));
    if (r == p) continue;
    t.weight[r] += t.weight[p];
    t.flags[r] |= static_cast<char>(t.flags[p] & kAnchored);
  }
  for (std::size_t p = 0; p < n; ++p) {
    if (!(t.flags[p] & kPlaced)) continue;
    const int g = model.part_group[p];
    for (const int q : model.subject_twins[p]) {
      const int h = model.part_group[uz(q)];
      t.pairs.push_back({std::min(g, h), std::max(g, h)});
    }
  }
  if (t.pairs.empty()) return;
  std::sort(t.pairs.begin(), t.pairs.end());
  t.pairs.erase(std::unique(t.pairs.begin(), t.pairs.end()), t.pairs.end());
  for (const std::pair<int, int>& pair : t.pairs) {
    const int g = pair.first, h = pair.second;  // named, not bound: lambdas capture them
    // Visits each placed part of the two groups (Model::group_parts), in order.
    auto each_placed = [&](auto&& visit) {
      for (const int group : {g, h}) {
        for (const int p : model.group_parts[uz(group)]) {
          if (t.flags[uz(p)] & kPlaced) visit(p);
        }
      }
    };
    // Each piece of the two groups once, at its root (a placed part of the same group).
    auto each_piece = [&](auto&& visit) {
      each_placed([&](int p) {
        if (uf_root(t.piece, p) == p) visit(p);
      });
    };
    each_piece([&](int piece) {
      t.klass[uz(piece)] = piece;
      t.class_weight[uz(piece)] = 0;
      t.class_flags[uz(piece)] = 0;
    });
    // Joined only through a part's one copy on the other subject: a part with two (a left
    // forearm with the shape of both forearms there) can be renamed either way, and a class
    // decided through one of them says nothing of the other.
    each_placed([&](int p) {
      const int other = model.part_group[uz(p)] == g ? h : g;
      int copy = -1, count = 0;
      for (const int q : model.subject_twins[uz(p)]) {
        if (model.part_group[uz(q)] != other) continue;
        copy = q;
        ++count;
      }
      if (count == 0) return;
      const int piece = uf_root(t.piece, p);
      t.class_flags[uz(piece)] |= kHasCopy;  // this piece's still, gathered per class below
      if (count == 1 && (t.flags[uz(copy)] & kPlaced))
        uf_join(t.klass, piece, uf_root(t.piece, copy));
    });
    each_piece([&](int piece) {
      const auto c = uz(uf_root(t.klass, piece));
      t.class_weight[c] += t.weight[uz(piece)];
      t.class_flags[c] |=
          static_cast<char>((t.flags[uz(piece)] & kAnchored) | t.class_flags[uz(piece)]);
    });
    // With no class decided by the past, the heaviest names the two subjects.
    int reference = -1;
    bool anchored = false;
    each_piece([&](int piece) {
      const auto c = uf_root(t.klass, piece);
      const char f = t.class_flags[uz(c)];
      if (!(f & kHasCopy)) return;
      anchored = anchored || (f & kAnchored);
      if (reference < 0 || t.class_weight[uz(c)] > t.class_weight[uz(reference)] ||
          (t.class_weight[uz(c)] == t.class_weight[uz(reference)] && c < reference))
        reference = c;
    });
    if (anchored) reference = -1;
    each_piece([&](int piece) {
      const auto c = uf_root(t.klass, piece);
      const char f = t.class_flags[uz(c)];
      if ((f & kHasCopy) && !(f & kAnchored) && c != reference) t.flags[uz(piece)] |= kUndecided;
    });
  }
  for (std::size_t p = 0; p < n; ++p) {
    if ((t.flags[p] & kPlaced) && (t.flags[uz(uf_root(t.piece, static_cast<int>(p)))] & kUndecided))
      withhold_part(model, p, s, out);
  }
}

/// The points no part holds, and each labeled marker's movement since the previous frame.
void finish_labeling(const Cloud& cloud, const Labeling* previous, const SelectScratch& s,
                     Labeling& out) {
  make_room(out.unlabeled, cloud.size);
  for (std::size_t i = 0; i < cloud.size; ++i) {
    if (s.owner[i] < 0) out.unlabeled.push_back(static_cast<int>(i));
  }
  if (previous && previous->markers.size() == out.markers.size()) {
    for (std::size_t m = 0; m < out.markers.size(); ++m) {
      // Withheld places (estimates not published, points left out as ambiguous) count as
      // where the marker was: the prediction needs the velocity through a short gap.
      const MarkerLabel& before = previous->markers[m];
      MarkerLabel& now = out.markers[m];
      const Vec3& from = labeled(before) ? before.position : before.withheld;
      const Vec3& to = labeled(now) ? now.position : now.withheld;
      if (is_finite(from) && is_finite(to)) now.velocity = to - from;
    }
  }
}

}  // namespace

void select(const Model& model, const Cloud& cloud, const std::vector<const CandidateSet*>& sets,
            const Labeling* previous, Labeling& out, SelectScratch& scratch,
            const SelectOptions& options) {
  out.reset(model.marker_count(), model.parts.size());
  const bool hint =
      options.use_hint && previous && previous->markers.size() == model.marker_count();
  if (hint) predict_markers(model, *previous, scratch);
  hinted_scores(model, sets, hint, options.hint_bonus, scratch);
  Chooser chooser(model, sets, scratch.scores, scratch, cloud.size, options.max_nodes);
  out.select_nodes = chooser.run();
  resolve_shared_points(model, sets, cloud.size, scratch);
  place_chosen(model, sets, scratch, out);
  place_unchosen(model, cloud, hint ? previous : nullptr, scratch, out);
  refine_permutations(model, sets, scratch, out);
  assess_labels(model, cloud, sets, scratch, out);
  withhold_undecided_twins(model, hint, scratch, out);
  withhold_out_of_reach(model, scratch, out);
  finish_labeling(cloud, previous, scratch, out);
}

}  // namespace mocap
