#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "mocap/engine/distance_table.hpp"
#include "mocap/engine/geometry.hpp"
#include "mocap/engine/model.hpp"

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

/// Multimap of 64-bit keys to 32-bit values (several entries may share a key) that clear()
/// empties at once. Up to 16 entries are a list scanned in order; beyond, an open-addressed
/// table whose entries of an earlier stamp count as empty. Keeps its storage between frames:
/// the table starts with room for 128 entries and doubles when half full.
class KeyTable {
 public:
  void clear() {
    count_ = 0;
    hashed_ = false;
  }
  /// Calls f(value) for the entries of `key`, until f returns true; whether one did.
  template <typename F>
  bool find(std::uint64_t key, F&& f) const {
    if (!hashed_) {
      for (std::size_t i = 0; i < count_; ++i) {
        if (list_[i].key == key && f(list_[i].value)) return true;
      }
      return false;
    }
    for (std::size_t i = home(key);; i = (i + 1) & (slots_.size() - 1)) {
      const Slot& slot = slots_[i];
      if (slot.stamp != stamp_) return false;
      if (slot.key == key && f(slot.value)) return true;
    }
  }
  /// Whether any entry has `key` (for a table used as a set of keys).
  bool contains(std::uint64_t key) const {
    return find(key, [](std::uint32_t) { return true; });
  }
  void insert(std::uint64_t key, std::uint32_t value) {
    if (!hashed_ && count_ < kListed) {
      list_[count_++] = {key, value};
    } else if (hashed_ && 2 * (count_ + 1) <= slots_.size()) {
      put(key, value);
      ++count_;
    } else {
      insert_slowly(key, value);
    }
  }
  /// Makes the table's storage now rather than when the list first overflows.
  void reserve() {
    if (slots_.empty()) slots_.assign(256, Slot{});
  }

 private:
  struct Entry {
    std::uint64_t key = 0;
    std::uint32_t value = 0;
  };
  struct Slot {
    std::uint64_t key = 0;
    std::uint32_t stamp = 0, value = 0;
  };
  static constexpr std::size_t kListed = 16;
  std::size_t home(std::uint64_t key) const {
    return static_cast<std::size_t>((key * 0x9E3779B97F4A7C15ull) >> 32) & (slots_.size() - 1);
  }
  /// Into the table, which has room.
  void put(std::uint64_t key, std::uint32_t value) {
    std::size_t i = home(key);
    while (slots_[i].stamp == stamp_) i = (i + 1) & (slots_.size() - 1);
    slots_[i] = {key, stamp_, value};
  }
  void start_table();  ///< an empty table, then the list into it
  void insert_slowly(std::uint64_t key, std::uint32_t value);  ///< a full list or table

  std::array<Entry, kListed> list_;
  std::vector<Slot> slots_, spare_;
  std::uint32_t stamp_ = 0;
  std::size_t count_ = 0;
  bool hashed_ = false;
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
    /// A triangle of one seed that found no other marker, and the pose it was found at.
    struct Bare {
      std::array<int, 3> points;
      Pose pose;
    };
    /// Per point, the points at one seed side's length, as linked lists: head[point] is the
    /// first entry (kNoEntry if none), next[entry] the one after, neighbours[entry] the point.
    std::vector<std::uint32_t> head, next;
    std::vector<std::uint16_t> neighbours;
    static constexpr std::uint32_t kNoEntry = 0xFFFFFFFFu;
    KeyTable assignments;               ///< the candidates (values) by hash of their points
    std::vector<Bare> bare;             ///< one seed's bare triangles, in the order found
    KeyTable triples;                   ///< the candidates' points on the current seed (a set)
    std::vector<Vec3> from, to;         ///< one placement's template and observed points
    std::vector<std::size_t> others;    ///< the slots off the current seed
    std::vector<float> columns;         ///< the part's shape exemplars, by pair
    std::vector<float> made_from;       ///< the exemplars `columns` holds, by exemplar
    std::uint64_t made_from_stamp = 0;  ///< their part's shapes_stamp
    std::vector<float> worst;           ///< per exemplar: largest difference from a candidate
    std::vector<std::uint32_t> whole;   ///< close whole placements on disjoint points, by index
  };
  Scratch scratch;

 private:
  std::vector<Candidate> pool_;
  std::size_t size_ = 0;
  std::vector<std::uint32_t> rank_, at_, where_;  ///< sort_and_trim()'s, as large as the pool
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
/// merged. Once seeds have placed the whole part closely, on disjoint points, as many times as the
/// model has parts of its shape (Model::shape_twins: one more than its twins), their triangles
/// that found no other marker are dropped and later seeds are not tried. Loose groups (1-2 markers)
/// yield no candidates: they are placed through their links.
void search_part(const Model& model, int part, const Cloud& cloud, const DistanceTable& table,
                 CandidateSet& out, const SearchOptions& options = {});

/// The longest distance any seed needs from the table (for DistanceTable::build): every side of
/// every seed, with its tolerance, and a little more for rounding.
double longest_seed_side(const Model& model);
/// The same for some of the model's parts (a searcher's), rounded up to a whole bucket of the
/// table's range index and never beyond the whole model's: the index then holds, at every length
/// these parts look up, the same pairs as one built for the whole model.
double longest_seed_side(const Model& model, const std::vector<int>& parts);

/// Distance of an observed slot's point from where the candidate's pose puts the marker, in units
/// of the marker's lookup radius (1 = at the edge).
double slot_misfit(const Part& part, const Candidate& c, std::size_t slot);

/// What one observed slot adds to a candidate's score: 1, less its squared misfit normalised by
/// the marker's radius (times kMisfitWeight), so a point at the edge of the radius adds little.
double slot_score(const Part& part, const Candidate& c, std::size_t slot);
inline constexpr double kMisfitWeight = 0.5;

}  // namespace mocap
