#include "ingest.hpp"

int main(int argc, char** argv) { return mocap::ingest::main(argc, argv); }
