#include <doctest/doctest.h>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "commands.hpp"

namespace {

struct Run {
  int code;
  std::string out, err;
};

Run run_mocap(std::vector<std::string> words) {
  words.insert(words.begin(), "mocap");
  std::vector<const char*> argv;
  for (const auto& w : words) argv.push_back(w.c_str());
  std::ostringstream out, err;
  const int code =
      mocap::to_int(mocap::tool::run(static_cast<int>(argv.size()), argv.data(), out, err));
  return {code, out.str(), err.str()};
}

std::string tmp(const std::string& name) { return "/tmp/mocap_test_commands_" + name; }

}  // namespace

TEST_CASE("help and usage errors have their exit codes") {
  CHECK(run_mocap({"--help"}).code == 0);
  for (const char* c : {"calibrate", "label", "eval", "synth"}) {
    const Run r = run_mocap({c, "--help"});
    CHECK(r.code == 0);
    CHECK(r.out.find("usage: mocap") != std::string::npos);
  }
  CHECK(run_mocap({}).code == 2);
  CHECK(run_mocap({"frobnicate"}).code == 2);
  const Run unknown = run_mocap({"eval", "--modle", "x"});
  CHECK(unknown.code == 2);
  CHECK(unknown.err.find("--modle: unknown option") != std::string::npos);
  CHECK(run_mocap({"eval", "--model", "m.json"}).code == 2);  // --trial missing
  CHECK(run_mocap({"synth", "-o", tmp("x.trc"), "--frames", "ten"}).code == 2);
}

TEST_CASE("missing and malformed files fail with exit code 1 and name the file") {
  const Run r = run_mocap({"eval", "--model", "/nonexistent/model.json", "--trial", "t.trc"});
  CHECK(r.code == 1);
  CHECK(r.err.find("/nonexistent/model.json") != std::string::npos);
  { std::ofstream(tmp("bad.json")) << "{\"format\": \"mocap-model\", \"version\": 1"; }
  const Run bad = run_mocap({"eval", "--model", tmp("bad.json"), "--trial", "t.trc"});
  CHECK(bad.code == 1);
  CHECK(bad.err.find("invalid JSON") != std::string::npos);
}

TEST_CASE("convert writes a file as the other format, a range of it, at another rate") {
  REQUIRE(run_mocap({"synth", "--frames", "100", "--rate", "100", "-o", tmp("conv.trc")}).code ==
          0);
  const Run c = run_mocap({"convert", "--input", tmp("conv.trc"), "--frames", "10:", "--rate", "50",
                           "-o", tmp("conv.c3d")});
  REQUIRE(c.code == 0);
  CHECK(c.out.find("wrote 45 frames of 48 markers at 50 Hz (from 100 Hz)") != std::string::npos);
  const Run back = run_mocap({"convert", "--input", tmp("conv.c3d"), "-o", tmp("conv2.trc")});
  REQUIRE(back.code == 0);
  CHECK(back.out.find("wrote 45 frames of 48 markers ->") != std::string::npos);
  CHECK(
      run_mocap({"convert", "--input", tmp("conv.trc"), "--rate", "0", "-o", tmp("x.trc")}).code ==
      2);
  CHECK(run_mocap({"convert", "--input", tmp("missing.trc"), "-o", tmp("x.trc")}).code == 1);
}

TEST_CASE("synth, calibrate, label and eval work together") {
  REQUIRE(run_mocap({"synth", "--static", "--frames", "60", "-o", tmp("static.trc")}).code == 0);
  REQUIRE(run_mocap({"synth", "--frames", "240", "--seed", "3", "-o", tmp("walk.c3d")}).code == 0);
  const Run cal = run_mocap(
      {"calibrate", "--trial", tmp("static.trc"), "--trial", tmp("walk.c3d") + "@0:119", "--parts",
       std::string(MOCAP_MODELS_DIR) + "/synth48.parts.json", "-o", tmp("model.json")});
  REQUIRE(cal.code == 0);
  const Run ev = run_mocap({"eval", "--model", tmp("model.json"), "--trial", tmp("walk.c3d"),
                            "--frames", "120:239", "--json"});
  REQUIRE(ev.code == 0);
  CHECK(ev.out.find("\"accuracy\":1.0") != std::string::npos);
  // The part poses against the truth, and the wrong labels by cause (none here).
  for (const char* key : {"\"pose_error_mm_p99\"", "\"pose_error_deg_p99\"",
                          "\"pose_outliers\":0.0", "\"wrong_labels\":{"}) {
    CHECK_MESSAGE(ev.out.find(key) != std::string::npos, key);
  }
  const Run table = run_mocap({"eval", "--model", tmp("model.json"), "--trial", tmp("walk.c3d"),
                               "--frames", "120:239", "--occlude", "0.2", "--ghosts", "3"});
  REQUIRE(table.code == 0);
  CHECK(table.out.find("pose error (largest marker displacement)") != std::string::npos);
  CHECK(run_mocap({"label", "--model", tmp("model.json"), "--input", tmp("walk.c3d"), "-o",
                   tmp("out.jsonl")})
            .code == 0);
  std::ifstream lines(tmp("out.jsonl"));
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) ++n;
  CHECK(n == 240);
  CHECK(run_mocap({"label", "--model", tmp("model.json"), "--input", tmp("walk.c3d"), "-o",
                   tmp("out.trc")})
            .code == 0);
}
