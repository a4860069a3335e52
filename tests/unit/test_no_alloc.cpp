// Steady-state labeling allocates nothing: every buffer of the table, the search, the selection
// and the adaptation is kept from frame to frame. Counted through a replaced global operator new.
#include <doctest/doctest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "mocap/labeler.hpp"
#include "mocap/perturb.hpp"
#include "mocap/synth.hpp"

namespace {

std::atomic<bool> counting{false};
std::atomic<long> allocations{0};

void* allocate(std::size_t size) {
  if (counting.load(std::memory_order_relaxed)) allocations.fetch_add(1);
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}

void* allocate_aligned(std::size_t size, std::align_val_t align) {
  if (counting.load(std::memory_order_relaxed)) allocations.fetch_add(1);
  const auto a = static_cast<std::size_t>(align);
  if (void* p = std::aligned_alloc(a, (size + a - 1) / a * a)) return p;
  throw std::bad_alloc();
}

/// Allocations made while it lives.
class AllocationCount {
 public:
  AllocationCount() {
    allocations = 0;
    counting = true;
  }
  ~AllocationCount() { counting = false; }
  long count() const { return allocations.load(); }
};

}  // namespace

void* operator new(std::size_t size) { return allocate(size); }
void* operator new[](std::size_t size) { return allocate(size); }
void* operator new(std::size_t size, std::align_val_t a) { return allocate_aligned(size, a); }
void* operator new[](std::size_t size, std::align_val_t a) { return allocate_aligned(size, a); }
// The nothrow forms too (std::stable_sort's temporary buffer uses them): every new of this
// program must pair with this delete.
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  try {
    return allocate(size);
  } catch (...) {
    return nullptr;
  }
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  try {
    return allocate(size);
  } catch (...) {
    return nullptr;
  }
}
void operator delete(void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete[](void* p, const std::nothrow_t&) noexcept { std::free(p); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }

using namespace mocap;

TEST_CASE("labeling allocates nothing once warmed up (ghosts, occlusion, adaptation)") {
  synth::Options o;
  o.frames = 250;
  o.seed = 7;
  const Trial trial = synth::generate(o);
  Perturbation p;
  p.occlude = 0.2;
  p.ghosts = 5;
  p.noise_mm = 1;
  p.seed = 7;
  Perturber perturber(trial.marker_count(), p);
  std::vector<std::vector<Vec3>> frames;
  PerturbedFrame f;
  for (std::size_t i = 0; i < trial.frame_count(); ++i) {
    perturber.apply(trial, i, f);
    frames.push_back(f.points);
  }
  Labeler labeler(synth::model());
  constexpr std::size_t kWarmUp = 50;
  for (std::size_t i = 0; i < kWarmUp; ++i) labeler.label(frames[i]);
  long counted = 0;
  std::size_t labeled = 0;
  {
    AllocationCount allocs;
    for (std::size_t i = kWarmUp; i < frames.size(); ++i)
      labeled += labeler.label(frames[i]).markers.size();
    counted = allocs.count();
  }
  CHECK(labeled == (frames.size() - kWarmUp) * trial.marker_count());
  CHECK(counted == 0);
  // The adaptation took snapshots into use meanwhile (one every 8 frames), so that was counted.
  CHECK(labeler.active_model().parts[0].distance != labeler.model().parts[0].distance);
}
