#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "mocap/engine/geometry.hpp"
#include "mocap/engine/parts.hpp"

namespace mocap {

/// Three template markers (slots within a part) whose triangle seeds the search.
struct SeedTriangle {
  int a = 0, b = 0, c = 0;
};

/// A marker of another part that stays at a nearly constant distance from this part: the
/// "labeling element". `exemplars` are places it was seen in this part's frame during
/// calibration (a spread-out subset): a placement that puts the link marker far from all of them
/// (a mirror image, a left part on a right limb) scores lower.
struct PartLink {
  int marker = -1;      ///< model marker index of the linked marker
  int other_part = -1;  ///< part that owns it
  int other_slot = -1;  ///< its slot in that part
  std::vector<Vec3> exemplars;
};

/// A placement of a part fits tightly when all its markers but one are within this share of
/// their radius of where its pose puts them (one marker may sit on a deforming spot, a toe).
inline constexpr double kTightMisfit = 0.5;

/// One body part of a calibrated model.
struct Part {
  std::string name;
  std::vector<int> markers;         ///< model marker indices, one per slot
  std::vector<Vec3> shape;          ///< template positions in the part's frame, one per slot
  std::vector<double> distance;     ///< slots x slots mean pairwise distances, mm
  std::vector<double> tolerance;    ///< slots x slots half-width accepted around `distance`, mm
  std::vector<double> radius;       ///< per slot: how far an observed point may be from prediction
  std::vector<SeedTriangle> seeds;  ///< well-shaped, least self-matching first (rigid parts only)
  std::vector<PartLink> links;
  /// Shapes seen in calibration (a spread-out subset of the frames that show the whole part),
  /// each as its pairwise distances in pair_index() order: a part that is not quite rigid (a
  /// forearm that pronates, a foot whose toes bend) is compared with the nearest of them.
  std::vector<std::vector<float>> shape_exemplars;
  /// Changes whenever shape_exemplars do: whatever writes them calls touch_shapes(). Two parts
  /// with the same stamp, other than 0, hold the same exemplars (a copy keeps its original's),
  /// so what a search made from a part's exemplars is known to be current without reading
  /// them again. 0: not known, read them.
  std::uint64_t shapes_stamp = 0;

  /// Index of the pair (i, j), i != j, in a shape exemplar.
  std::size_t pair_index(std::size_t i, std::size_t j) const {
    if (i > j) std::swap(i, j);
    return i * (2 * size() - i - 1) / 2 + (j - i - 1);
  }

  std::size_t size() const { return markers.size(); }
  bool rigid() const { return markers.size() >= 3; }
  double dist(int i, int j) const {
    return distance[static_cast<std::size_t>(i) * size() + static_cast<std::size_t>(j)];
  }
  double tol(int i, int j) const {
    return tolerance[static_cast<std::size_t>(i) * size() + static_cast<std::size_t>(j)];
  }
};

/// Gives the part's shape exemplars a new stamp, one no other part holds; call after writing them.
void touch_shapes(Part& part);

/// Distance range between two markers of different parts (both directions of every link).
struct LinkRange {
  int a = -1, b = -1;  ///< model marker indices
  double min_mm = 0, max_mm = 0;
};

/// Settings of the calibration, stored with the model so a model file says how it was made.
struct CalibrationSettings {
  double tolerance_floor_mm = 5.0;    ///< smallest distance tolerance
  double tolerance_floor_rel = 0.05;  ///< plus this fraction of the distance
  double spread_margin_mm = 3.0;      ///< added to the observed half-range of a distance
  double radius_floor_mm = 12.0;      ///< smallest lookup radius of a predicted marker
  double link_margin_mm = 25.0;       ///< added on each side of an observed link range
  double link_margin_rel = 0.15;      ///< plus this fraction of the link distance
  std::size_t shape_exemplars = 32;   ///< shapes kept per part
  std::size_t link_exemplars = 48;    ///< link positions kept per link
};

/// Where a calibrated model came from, kept in its file for the user.
struct Provenance {
  std::vector<std::string> trials;          ///< the calibration inputs, by name
  std::vector<std::string> ignored_labels;  ///< labels of the trials that no part has
  std::size_t frames = 0;                   ///< frames used, all trials together
};

/// A calibrated body model: what the labeler searches for.
struct Model {
  std::vector<std::string> markers;  ///< model marker labels
  std::vector<int> marker_part;      ///< part index per marker
  std::vector<int> marker_slot;      ///< slot within its part per marker
  std::vector<Part> parts;
  std::vector<LinkRange> link_ranges;
  CalibrationSettings settings;

  // Derived by index():
  std::vector<std::vector<int>> marker_ranges;  ///< per marker: link_ranges whose `a` it is
  /// Per part p: the links of other parts that name one of p's markers, as (part, link index),
  /// in part then link order.
  std::vector<std::vector<std::pair<int, int>>> links_to;
  std::vector<std::vector<int>> pair_ranges;  ///< parts x parts: link_ranges from a to b
  std::vector<char> pair_linked;  ///< parts x parts: a range or a link joins the two parts
  /// Per part: the lowest part a chain of linked parts reaches from it (one per subject or prop).
  std::vector<int> part_group;
  /// Per part: the other parts of the model that would, seen whole, fit its template tightly
  /// (kTightMisfit): the same marker set worn by several subjects, identical props. Each can
  /// stand where the part is looked for, so its search does not stop at the first whole
  /// placement.
  std::vector<std::vector<int>> shape_twins;
  /// Per part: its copies on the other subjects or props, the parts there that share its shape
  /// (shape_twins, either way round); of two or more on one subject, those whose linked parts
  /// share its linked parts' shapes most often (a left thigh may have a right thigh's shape, but
  /// only the left one links to a left shank). Seen apart from the rest of their subjects, a part
  /// and its copy look the same to a frame, and only the past tells them apart: select() leaves
  /// them unlabeled when nothing does. Empty for a model of one subject.
  std::vector<std::vector<int>> subject_twins;
  /// Per group (by its root, part_group): its parts, in index order; empty for other parts.
  std::vector<std::vector<int>> group_parts;
  /// Per marker: its place among its group's markers (group_markers of its part's group).
  std::vector<int> marker_in_group;
  /// Per group (by its root, part_group): its markers, and the farthest any two of them can be
  /// apart (mm, row-major in marker_in_group order): the shortest chain of template distances
  /// (plus their tolerance) and link ranges' upper ends that joins them, +inf where none does.
  /// Two labels further apart than that cannot both be right (select() uses it). Empty for a
  /// group of more than 512 markers.
  std::vector<std::vector<int>> group_markers;
  std::vector<std::vector<float>> group_reach;
  Provenance provenance;

  std::size_t marker_count() const { return markers.size(); }
  int find_marker(const std::string& label) const;
  int find_part(const std::string& name) const;
  PartsSpec parts_spec() const;

  /// Derived tables (slots, seeds, link indices) and new shape stamps; call after editing parts
  /// or links.
  void index();

 private:
  void index_groups();
};

}  // namespace mocap
