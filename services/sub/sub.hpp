#pragma once

namespace mocap::sub {

/// `mocap-sub`: subscribes to labeled frames; live status, JSON per frame, or a recording.
int main(int argc, const char* const* argv);

}  // namespace mocap::sub
