#pragma once

namespace mocap::ingest {

/// `mocap-ingest`: replays a file, generates the built-in subject or relays a camera bridge's
/// live clouds, stamps every frame and publishes it.
int main(int argc, const char* const* argv);

}  // namespace mocap::ingest
