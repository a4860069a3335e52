#pragma once

namespace mocap::searcher {

/// `mocap-searcher`: subscribes to the clouds, searches its parts in each, pushes the candidates.
int main(int argc, const char* const* argv);

}  // namespace mocap::searcher
