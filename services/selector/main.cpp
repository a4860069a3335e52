#include "selector.hpp"

int main(int argc, char** argv) { return mocap::selector::main(argc, argv); }
