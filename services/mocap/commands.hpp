#pragma once

#include <iosfwd>

namespace mocap::tool {

/// Exit codes that scripts can rely on.
enum ExitCode : int { kOk = 0, kFailure = 1, kUsage = 2 };

/// `mocap <command> [options]`: calibrate, label, eval, synth. Prints one clear line on error.
int run(int argc, const char* const* argv, std::ostream& out, std::ostream& err);
int run(int argc, char** argv);

}  // namespace mocap::tool
