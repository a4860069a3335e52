#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "mocap/engine/labeling.hpp"
#include "mocap/engine/model.hpp"
#include "mocap/engine/search.hpp"

namespace mocap {

struct SelectOptions {
  std::size_t max_nodes = 200000;  ///< branch-and-bound budget; the best found so far is used
  double hint_bonus = 0.3;  ///< per marker found where last frame predicts it (position + velocity)
  bool use_hint = true;
};

/// Reusable buffers of the selection, so that a steady stream of frames allocates nothing.
struct SelectScratch {
  std::vector<int> order, chosen, best, owner;
  std::vector<int> active;       ///< the parts one branch and bound runs over, in `order`'s order
  std::vector<int> group;        ///< per part: union-find parent of its group of parts
  std::vector<char> unsolved;    ///< per group root: its parts' choice must be (re)made
  std::vector<int> point_group;  ///< per point: the group whose choice holds it
  std::vector<double> bound;
  std::vector<std::vector<double>> scores;  ///< per part, per candidate
  std::vector<std::uint32_t> by_score;      ///< per part: its candidates, highest score first
  std::vector<std::size_t> by_score_base;   ///< per part: its offset into by_score
  std::vector<int> depth;                   ///< per part: its place in `active`, or -1
  std::vector<double> rows;                 ///< per depth: the forward bound's row, by depth
  std::vector<std::size_t> row_id;          ///< per depth: the node its row was made for
  std::vector<int> point_parts, point_parts_start, point_fill;  ///< per point: parts on it
  std::vector<int> point_mark;            ///< per point: scratch of build_touch()
  std::vector<char> touching;             ///< parts x parts: candidates share a point
  std::vector<int> touch, touch_start;    ///< per part: the parts its choice can change
  std::vector<int> pair_index;            ///< parts x parts: offset into pair_terms or -1
  std::vector<int> linked, linked_start;  ///< per part: linked parts with candidates
  std::vector<double> pair_terms;         ///< per linked part pair: candidates x candidates
  std::vector<double> slot_scores;        ///< per part, candidate and slot: slot_score(), lazily
  std::vector<std::size_t> slot_base;     ///< per part: its offset into slot_scores
  std::vector<double> loose_cost;         ///< slots x points, for loose groups
  std::vector<double> owner_fit;          ///< per point: misfit of the part that holds it
  std::vector<Vec3> predicted;            ///< per marker: where the hint puts it this frame
  std::vector<char> predictable;          ///< per marker: whether the hint predicts it
  std::vector<int> label_of;              ///< per point: the marker the selection gave it, or -1
  std::vector<double> margin;             ///< per point: score lost by its best other reading
  std::vector<double> values;             ///< per part and candidate: its held value
  std::vector<double> value_bounds;       ///< the same: what it is known not to exceed
  std::vector<std::size_t> value_base;    ///< per part: its offset into values
  std::vector<std::pair<int, int>> far_pairs;  ///< parts whose labels are too far apart
  std::vector<int> far_count;                  ///< per part: how many far_pairs hold it
  struct Seen {
    Vec3 at;
    int slot, part;  ///< place among its group's markers (Model::marker_in_group), part
  };
  std::vector<Seen> reach_seen;          ///< one group's observed markers, part by part
  std::vector<std::size_t> reach_first;  ///< each part's first in reach_seen
  /// The test of subjects that wear the same markers (withhold_undecided_twins in select.cpp).
  struct Twins {
    std::vector<int> piece;         ///< per part: union-find parent over the links seen
    std::vector<int> klass;         ///< per piece: union-find parent over part-and-copy joins
    std::vector<int> weight;        ///< per part, then per piece root: its observed markers
    std::vector<char> flags;        ///< per part, then per piece root: what is known of it
    std::vector<int> class_weight;  ///< per class root: its observed markers
    std::vector<char> class_flags;  ///< per class root: what is known of it
    std::vector<std::pair<int, int>> pairs;  ///< groups that are copies, lower first
  } twins;
};

/// Chooses one candidate or none per part: no point used twice, every link distance between
/// chosen parts inside its range, mirror placements rejected through their links, highest total
/// score (exact branch and bound with an optimistic bound per part). Groups of parts that no link
/// joins (several subjects, props) are chosen for separately, and together only where their
/// choices hold the same points. Then places loose groups through their links, keeps parts seen
/// on fewer than 3 markers near last frame's pose when a previous labeling is given, estimates
/// unseen markers, and fills `out`. Where subjects wear the same markers (Model::subject_twins),
/// the parts whose naming neither the frame's links nor the previous frame decide are left
/// unlabeled, flagged ambiguous; so are parts whose labels lie farther from another part's than
/// the chain of parts between them reaches (Model::group_reach).
/// `sets` is indexed by part; a part with no set (nullptr) is treated as not found.
void select(const Model& model, const Cloud& cloud, const std::vector<const CandidateSet*>& sets,
            const Labeling* previous, Labeling& out, SelectScratch& scratch,
            const SelectOptions& options = {});

}  // namespace mocap
