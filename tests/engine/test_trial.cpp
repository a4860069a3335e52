#include <doctest/doctest.h>

#include <cmath>
#include <string>

#include "../support/small_trial.hpp"
#include "../support/thrown.hpp"
#include "mocap/base/error.hpp"
#include "mocap/engine/trial.hpp"

using mocap::FrameRange;
using mocap::Trial;
using test_support::small_trial;

namespace {

constexpr std::size_t kOpenEnd = FrameRange{}.last;

}  // namespace

TEST_CASE("Trial::find returns the index of a label") {
  const Trial trial = small_trial();
  CHECK(trial.find("A") == std::optional<std::size_t>(0));
  CHECK(trial.find("D") == std::optional<std::size_t>(3));
  CHECK_FALSE(trial.find("a").has_value());
  CHECK_FALSE(trial.find("").has_value());
}

TEST_CASE("FileError keeps the path, the line or offset and the errno as fields") {
  const mocap::FileError plain("run.c3d", "bad");
  CHECK(plain.where().source == "run.c3d");
  CHECK_FALSE(plain.where().offset.has_value());
  CHECK_FALSE(plain.where().line.has_value());
  CHECK(plain.reason() == "bad");
  CHECK(plain.error_number() == 0);
  CHECK(std::string(plain.what()) == "run.c3d: bad");
  const mocap::FileError at("run.c3d", 1234, "bad");
  CHECK(at.where().offset == std::optional<std::uint64_t>(1234));
  CHECK(std::string(at.what()) == "run.c3d: offset 1234: bad");
  const mocap::FileError keyed("run.c3d", 1234, "cut", "POINT:FRAMES");
  CHECK(keyed.where().key == "POINT:FRAMES");
  CHECK(std::string(keyed.what()) == "run.c3d: offset 1234: POINT:FRAMES: cut");
  const mocap::FileError line("run.trc", mocap::Line{7}, "short row", "NumFrames");
  CHECK(line.where().line == std::optional<std::uint64_t>(7));
  CHECK(line.where().key == "NumFrames");
  CHECK(std::string(line.what()) == "run.trc: line 7: NumFrames: short row");
  const mocap::FileError missing("gone.trc", "cannot open", ENOENT);
  CHECK(missing.error_number() == ENOENT);
}

TEST_CASE("SystemError is a std::system_error with the errno") {
  const mocap::SystemError e(EADDRINUSE, "bind tcp://127.0.0.1:7101");
  const std::system_error& base = e;
  CHECK(base.code() == std::errc::address_in_use);
  CHECK(std::string(e.what()).find("bind tcp://127.0.0.1:7101") == 0);
}

TEST_CASE("parse_frame_range") {
  SUBCASE("both ends") {
    const FrameRange r = mocap::parse_frame_range("10:20");
    CHECK(r.first == 10);
    CHECK(r.last == 20);
  }
  SUBCASE("open end") {
    const FrameRange r = mocap::parse_frame_range("7:");
    CHECK(r.first == 7);
    CHECK(r.last == kOpenEnd);
  }
  SUBCASE("open start") {
    const FrameRange r = mocap::parse_frame_range(":3");
    CHECK(r.first == 0);
    CHECK(r.last == 3);
  }
  SUBCASE("single frame") {
    const FrameRange r = mocap::parse_frame_range("42");
    CHECK(r.first == 42);
    CHECK(r.last == 42);
  }
  SUBCASE("bad input is a UsageError naming the text") {
    for (const std::string text : {"", ":", "a:b", "1:2:3", "-1:4", "5:2", "1.5", " 3", "3 ",
                                   "+1:2", "1e3", "99999999999999999999999:"}) {
      CAPTURE(text);
      const auto e = thrown<mocap::UsageError>([&] { mocap::parse_frame_range(text); });
      REQUIRE(e.has_value());
      CHECK(e->where().key == text);
    }
  }
}

TEST_CASE("parse_trial_spec") {
  SUBCASE("path only") {
    const auto spec = mocap::parse_trial_spec("data/run.trc");
    CHECK(spec.path == "data/run.trc");
    CHECK(spec.range.first == 0);
    CHECK(spec.range.last == kOpenEnd);
  }
  SUBCASE("path and range") {
    const auto spec = mocap::parse_trial_spec("data/run.c3d@100:200");
    CHECK(spec.path == "data/run.c3d");
    CHECK(spec.range.first == 100);
    CHECK(spec.range.last == 200);
  }
  SUBCASE("the last @ starts the range") {
    const auto spec = mocap::parse_trial_spec("lab@home/run@2.c3d@5:");
    CHECK(spec.path == "lab@home/run@2.c3d");
    CHECK(spec.range.first == 5);
    CHECK(spec.range.last == kOpenEnd);
  }
  SUBCASE("an @ not followed by a range is part of the path") {
    const auto spec = mocap::parse_trial_spec("runs@lab/trial.c3d");
    CHECK(spec.path == "runs@lab/trial.c3d");
    CHECK(spec.range.last == kOpenEnd);
    CHECK(mocap::parse_trial_spec("run.trc@").path == "run.trc@");
    CHECK(mocap::parse_trial_spec("run.trc@x:y").path == "run.trc@x:y");
  }
  SUBCASE("single frame") {
    const auto spec = mocap::parse_trial_spec("run.trc@12");
    CHECK(spec.path == "run.trc");
    CHECK(spec.range.first == 12);
    CHECK(spec.range.last == 12);
  }
  SUBCASE("empty text") { CHECK_THROWS_AS(mocap::parse_trial_spec(""), mocap::UsageError); }
}

TEST_CASE("slice copies a clamped range of frames") {
  const Trial trial = small_trial();
  SUBCASE("inner range") {
    const Trial part = mocap::slice(trial, {2, 4});
    REQUIRE(part.frame_count() == 3);
    CHECK(part.labels == trial.labels);
    CHECK(part.rate_hz == trial.rate_hz);
    CHECK(part.first_frame == 7);
    CHECK(part.at(0, 1) == trial.at(2, 1));
    CHECK_FALSE(part.seen(1, 2));
    CHECK(part.at(2, 3) == trial.at(4, 3));
  }
  SUBCASE("open end clamps to the last frame") {
    const Trial part = mocap::slice(trial, mocap::parse_frame_range("8:"));
    CHECK(part.frame_count() == 2);
    CHECK(mocap::slice(trial, {5, 500}).frame_count() == 5);
    CHECK(mocap::slice(trial, FrameRange{}).samples.size() == trial.samples.size());
  }
  SUBCASE("empty ranges throw") {
    CHECK_THROWS_AS(mocap::slice(trial, {10, 12}), mocap::Error);
    CHECK_THROWS_AS(mocap::slice(trial, {4, 3}), mocap::Error);
    CHECK_THROWS_AS(mocap::slice(Trial{}, FrameRange{}), mocap::Error);
  }
}

TEST_CASE("resample interpolates each marker between the frames around each new frame's time") {
  Trial trial;
  trial.labels = {"A", "B"};
  trial.rate_hz = 100;
  trial.first_frame = 5;
  const double nan = std::nan("");
  trial.samples = {{0, 0, 0}, {10, 0, 0}, {10, 20, 0}, {nan, nan, nan}, {20, 40, 0}, {30, 0, 0}};
  SUBCASE("twice the rate: the old frames kept, midpoints between them, gaps spread") {
    const Trial up = mocap::resample(trial, 200);
    REQUIRE(up.frame_count() == 5);  // 0, 5, 10, 15, 20 ms
    CHECK(up.rate_hz == 200);
    CHECK(up.first_frame == 1);
    CHECK(up.labels == trial.labels);
    CHECK(up.at(0, 0) == trial.at(0, 0));
    CHECK(up.at(1, 0) == mocap::Vec3{5, 10, 0});
    CHECK(up.at(2, 0) == trial.at(1, 0));
    CHECK(up.at(3, 0) == mocap::Vec3{15, 30, 0});
    CHECK(up.at(4, 1) == trial.at(2, 1));
    // B is a gap at 10 ms: so are the frames next to it, not the ends.
    CHECK(up.seen(0, 1));
    CHECK_FALSE(up.seen(1, 1));
    CHECK_FALSE(up.seen(2, 1));
    CHECK_FALSE(up.seen(3, 1));
    CHECK(up.seen(4, 1));
  }
  SUBCASE("down and up again keeps the span and the frame count") {
    const Trial down = mocap::resample(trial, 50);
    REQUIRE(down.frame_count() == 2);  // 0 and 20 ms
    CHECK(down.at(1, 0) == trial.at(2, 0));
    CHECK(mocap::resample(mocap::resample(trial, 60), 100).frame_count() == 2);
    CHECK(mocap::resample(trial, 100).samples.size() == trial.samples.size());
  }
  SUBCASE("a rate that is not positive, or no frames, throws") {
    CHECK_THROWS_AS(mocap::resample(trial, 0), mocap::Error);
    CHECK_THROWS_AS(mocap::resample(trial, -1), mocap::Error);
    CHECK_THROWS_AS(mocap::resample(trial, std::nan("")), mocap::Error);
    CHECK_THROWS_AS(mocap::resample(Trial{}, 100), mocap::Error);
  }
}
