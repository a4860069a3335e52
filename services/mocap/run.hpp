#pragma once

#include <iosfwd>

#include "mocap/args.hpp"

namespace mocap::tool {

extern const char* const kRunHelp;

/// `mocap run`: the whole pipeline on this machine as child processes on loopback, with a
/// subscriber that scores the frames against the truth. Returns the exit code.
int run_command(const Args& args, std::ostream& out);

}  // namespace mocap::tool
