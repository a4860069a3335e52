#include "commands.hpp"

int main(int argc, char** argv) { return mocap::tool::run(argc, argv); }
