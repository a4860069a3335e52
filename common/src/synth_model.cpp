#include "mocap/calibrate.hpp"
#include "mocap/synth.hpp"

namespace mocap::synth {

Model model() {
  Options standing;
  standing.static_pose = true;
  standing.frames = 120;
  standing.seed = 1000;
  Options walking;
  walking.frames = 240;
  walking.seed = 1000;
  return calibrate(parts(),
                   {{"synth static", generate(standing)}, {"synth walk", generate(walking)}});
}

}  // namespace mocap::synth
