#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "mocap/distance_table.hpp"
#include "mocap/geometry.hpp"
#include "mocap/model.hpp"

namespace mocap {

/// One frame's unordered points; NaN points are never labeled.
struct Cloud {
  const Vec3* points = nullptr;
  std::size_t size = 0;
};

/// One way of placing a part on the frame's points.
struct Candidate {
  std::vector<int> points;      ///< per slot: input point index, or -1 where not observed
  std::vector<Vec3> positions;  ///< per slot: the observed point, or the estimate from the pose
  Pose pose;                    ///< template frame to capture frame
  int observed = 0;             ///< slots with a point
  double residual_mm = 0;       ///< RMS distance of observed points from the fitted template
  /// Higher is better: about one per observed marker, less misfit and shape penalty.
  double score = 0;
};

/// The candidates of one part for one frame, best first. Keeps its storage between frames.
class CandidateSet {
 public:
  int part = -1;

  std::size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  Candidate& operator[](std::size_t i) { return pool_[i]; }
  const Candidate& operator[](std::size_t i) const { return pool_[i]; }
  void clear() { size_ = 0; }
  /// Appends a slot sized for `slots` markers and returns it (reusing old storage).
  Candidate& add(std::size_t slots);
  /// Storage for `candidates` candidates of `slots` markers, made now rather than by add().
  void reserve(std::size_t candidates, std::size_t slots);
  void pop() { --size_; }
  /// Sorts by score, best first (equal scores by their points), and keeps at most `limit`.
  void sort_and_trim(std::size_t limit);

  /// Buffers search_part() reuses from frame to frame, so that a steady stream allocates nothing.
  struct Scratch {
    /// Per point, the points at one seed side's length, as linked lists: head[point] is the
    /// first entry (kNoEntry if none), next[entry] the one after, neighbours[entry] the point.
    std::vector<std::uint32_t> head, next;
    std::vector<std::uint16_t> neighbours;
    static constexpr std::uint32_t kNoEntry = 0xFFFFFFFFu;
    std::vector<std::uint64_t> keys;       ///< per candidate: hash of its points
    std::vector<char> tight;               ///< per candidate: all markers but one fit closely
    std::vector<std::array<int, 3>> bare;  ///< triangles of one seed that found no other marker
    std::vector<std::uint64_t> triples;    ///< per candidate: its points on the current seed
    std::vector<Vec3> from, to;            ///< one placement's template and observed points
    std::vector<std::size_t> others;       ///< the slots off the current seed
    std::vector<float> columns;            ///< the part's shape exemplars, by pair
    std::vector<float> made_from;          ///< the exemplars `columns` holds, by exemplar
    std::uint64_t made_from_stamp = 0;     ///< their part's shapes_stamp
    std::vector<float> worst;              ///< per exemplar: largest difference from a candidate
  };
  Scratch scratch;

 private:
  std::vector<Candidate> pool_;
  std::size_t size_ = 0;
};

struct SearchOptions {
  std::size_t max_candidates = 16;  ///< kept per part, best scores first
  std::size_t max_seeds = 24;       ///< seed triangles tried per part
};

/// Polyhedron search of one rigid part: point triples congruent to a seed triangle (three sides
/// within tolerance, vertex order known), the other vertices predicted in the triangle's frame and
/// matched to the nearest unused observed point within the marker's radius, a rigid fit of the
/// template to all found points, unseen vertices estimated from it; a candidate whose observed
/// shape is unlike every shape exemplar of calibration scores lower. Duplicate placements are
/// merged. Once a seed has placed the whole part closely, its triangles that found no other marker
/// are dropped and later seeds are not tried. Loose groups (1-2 markers) yield no candidates:
/// they are placed through their links.
void search_part(const Model& model, int part, const Cloud& cloud, const DistanceTable& table,
                 CandidateSet& out, const SearchOptions& options = {});

/// The longest distance any seed needs from the table (for DistanceTable::build): every side of
/// every seed, with its tolerance, and a little more for rounding.
double longest_seed_side(const Model& model);

/// Distance of an observed slot's point from where the candidate's pose puts the marker, in units
/// of the marker's lookup radius (1 = at the edge).
double slot_misfit(const Part& part, const Candidate& c, std::size_t slot);

/// What one observed slot adds to a candidate's score: 1, less its squared misfit normalised by
/// the marker's radius (times kMisfitWeight), so a point at the edge of the radius adds little.
double slot_score(const Part& part, const Candidate& c, std::size_t slot);
inline constexpr double kMisfitWeight = 0.5;

}  // namespace mocap
