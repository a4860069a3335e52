#include <doctest/doctest.h>

#include <string>

#include "mocap/net.hpp"

using namespace mocap;

namespace {

/// Reads every message queued on `s`; how many there were.
int read_all(zmq::socket_t& s) {
  int n = 0;
  zmq::message_t m;
  while (s.recv(m, zmq::recv_flags::dontwait)) ++n;
  return n;
}

void send(zmq::socket_t& s, const std::string& text) {
  REQUIRE(s.send(zmq::buffer(text), zmq::send_flags::dontwait));
}

}  // namespace

TEST_CASE("a socket read dry and marked drained wakes the wait for the next message") {
  zmq::context_t ctx(1);
  zmq::socket_t pull(ctx, zmq::socket_type::pull), push(ctx, zmq::socket_type::push);
  pull.bind("inproc://poller");
  push.connect("inproc://poller");
  net::Poller poller({&pull});
  const auto wait = std::chrono::milliseconds(2000);

  REQUIRE(poller.wait(std::chrono::milliseconds(0)));
  CHECK_FALSE(poller.readable(0));
  for (int round = 0; round < 50; ++round) {
    INFO("round " << round);
    send(push, "frame");
    if (round % 5 == 0) send(push, "and another");
    REQUIRE(poller.wait(wait));
    REQUIRE(poller.readable(0));
    CHECK(read_all(pull) == (round % 5 == 0 ? 2 : 1));
    poller.drained(0);
    // Nothing more came: a wait with no timeout reports nothing.
    REQUIRE(poller.wait(std::chrono::milliseconds(0)));
    CHECK_FALSE(poller.readable(0));
  }
}

TEST_CASE("a socket left with messages on it is reported readable until read dry") {
  zmq::context_t ctx(1);
  zmq::socket_t pull(ctx, zmq::socket_type::pull), push(ctx, zmq::socket_type::push);
  pull.bind("inproc://poller-partial");
  push.connect("inproc://poller-partial");
  net::Poller poller({&pull});
  for (int i = 0; i < 3; ++i) send(push, "frame");
  REQUIRE(poller.wait(std::chrono::milliseconds(2000)));
  REQUIRE(poller.readable(0));
  zmq::message_t m;
  REQUIRE(pull.recv(m, zmq::recv_flags::dontwait));  // one of three, and not marked drained
  // Its ZMQ_FD does not signal again for the two left, so the poller must ask ZMQ_EVENTS.
  REQUIRE(poller.wait(std::chrono::milliseconds(0)));
  CHECK(poller.readable(0));
  CHECK(read_all(pull) == 2);
  poller.drained(0);
  REQUIRE(poller.wait(std::chrono::milliseconds(0)));
  CHECK_FALSE(poller.readable(0));
}

TEST_CASE("two sockets, one drained and one not, each reported for its own messages") {
  zmq::context_t ctx(1);
  zmq::socket_t a(ctx, zmq::socket_type::pull), b(ctx, zmq::socket_type::pull);
  zmq::socket_t to_a(ctx, zmq::socket_type::push), to_b(ctx, zmq::socket_type::push);
  a.bind("inproc://poller-a");
  b.bind("inproc://poller-b");
  to_a.connect("inproc://poller-a");
  to_b.connect("inproc://poller-b");
  net::Poller poller({&a, &b});
  for (int round = 0; round < 20; ++round) {
    INFO("round " << round);
    const bool to_first = round % 2 == 0;
    send(to_first ? to_a : to_b, "frame");
    REQUIRE(poller.wait(std::chrono::milliseconds(2000)));
    CHECK(poller.readable(0) == to_first);
    CHECK(poller.readable(1) == !to_first);
    CHECK(read_all(to_first ? a : b) == 1);
    poller.drained(0);  // `a` is always read dry (or had nothing); `b` is asked every wait
  }
}
