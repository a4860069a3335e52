#include "sub.hpp"

int main(int argc, char** argv) { return mocap::sub::main(argc, argv); }
