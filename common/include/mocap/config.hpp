#pragma once

#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "mocap/args.hpp"

namespace mocap {

/// ZeroMQ socket options every service applies (see the README's "Socket options").
struct SocketOptions {
  int sndhwm = 1000;  ///< messages queued per peer before sends drop (PUB) or fail (PUSH)
  int rcvhwm = 1000;
  int linger_ms = 200;  ///< how long close waits for queued messages on shutdown
  int reconnect_ivl_ms = 100;
  int reconnect_ivl_max_ms = 1000;
  int tcp_keepalive = 1;  ///< detect a dead peer on a silent link
  int tcp_keepalive_idle_s = 5;
  int tcp_keepalive_intvl_s = 2;
  int tcp_keepalive_cnt = 3;
  long max_msg_bytes = 8 << 20;  ///< larger messages are refused by ZeroMQ itself
  int send_timeout_ms = 0;       ///< PUSH sends never block longer than this
};

/// Everything the services read from the config file; every key is also a flag
/// (`deadline_ms` is `--deadline-ms`). One file serves every service of a deployment.
struct Config {
  std::string model;  ///< model file; empty: the built-in synthetic subject's model
  // Where each socket binds and where its peers connect to.
  std::string clouds_bind = "tcp://127.0.0.1:7101", clouds_connect = "tcp://127.0.0.1:7101";
  std::string candidates_bind = "tcp://127.0.0.1:7102", candidates_connect = "tcp://127.0.0.1:7102";
  std::string frames_bind = "tcp://127.0.0.1:7103", frames_connect = "tcp://127.0.0.1:7103";
  std::string updates_bind = "tcp://127.0.0.1:7104", updates_connect = "tcp://127.0.0.1:7104";
  std::string input_bind;  ///< ingest's live input (PULL); empty: not listening
  double deadline_ms = 5;  ///< selector: publish this long after the cloud, answered or not
  int max_pending = 64;    ///< selector: frames waiting for candidate sets at most
  int max_points = 10000;  ///< clouds with more points are rejected
  SocketOptions sockets;
};

/// Every key of the config, as `--key-with-dashes` flags with a value, for Args.
std::vector<std::string> config_flags();
/// Help text listing the keys and their defaults.
std::string config_help();

/// Defaults, then the file given with --config (unknown or mistyped keys are a ConfigError naming
/// the file and key), then any flag. Throws ConfigError or UsageError.
Config load_config(const Args& args);

nlohmann::json to_json(const Config& config);

}  // namespace mocap
