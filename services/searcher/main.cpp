#include "searcher.hpp"

int main(int argc, char** argv) { return mocap::searcher::main(argc, argv); }
