#pragma once

namespace mocap::selector {

/// `mocap-selector`: gathers the searchers' candidate sets of each frame, selects the skeleton
/// and publishes labeled frames, in order, once each, by a deadline.
int main(int argc, const char* const* argv);

}  // namespace mocap::selector
