#include "commands.hpp"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "bench.hpp"
#include "keygen.hpp"
#include "mocap/base/args.hpp"
#include "mocap/base/error.hpp"
#include "mocap/engine/calibrate.hpp"
#include "mocap/engine/labeler.hpp"
#include "mocap/formats/eval_json.hpp"
#include "mocap/formats/jsonl.hpp"
#include "mocap/formats/model_file.hpp"
#include "mocap/formats/parts_file.hpp"
#include "mocap/formats/trial_file.hpp"
#include "mocap/lab/eval.hpp"
#include "mocap/lab/synth.hpp"
#include "natnet_run.hpp"
#include "run.hpp"
#include "status.hpp"

namespace mocap::tool {

namespace {

constexpr const char* kMainHelp = R"(usage: mocap <command> [options]

commands:
  calibrate  build a body model from labeled trials
  label      label a file offline
  eval       measure labeling against a labeled trial
  synth      write the built-in synthetic subject
  convert    a TRC or C3D file as the other, a range of its frames, at another rate
  run        the whole distributed pipeline on this machine, scored against the truth
  bench      benchmarks: table1 (the original's Table 1 here), pipeline (rates, floor)
  keygen     write a CurveZMQ key pair for a service or client
  status     every service's counters, from their metrics endpoints

Run `mocap <command> --help` for the options of one command.
Exit codes: 0 success, 1 failure (bad file, model or data), 2 bad command line.
)";

constexpr const char* kCalibrateHelp =
    R"(usage: mocap calibrate --trial FILE[@A:B] [--trial ...] --parts PARTS.json -o MODEL.json

Builds a body model from labeled trials (TRC or C3D), e.g. a standing static trial plus a short
range-of-motion trial. A:B are frame indices counted from 0, both included.
  --trial FILE[@A:B]  labeled trial, repeatable
  --parts FILE        the parts file: {"parts": [{"name", "markers", "links"}, ...]}
  -o, --output FILE   the model file to write (JSON)
  --allow-truncated   keep the complete frames of every trial that ends early (a warning)
)";

constexpr const char* kLabelHelp =
    R"(usage: mocap label --model MODEL.json --input FILE -o OUT [options]

Labels every frame of a TRC or C3D file. Its labels and point order are ignored: the points of
each frame are shuffled (seeded) and labeled from the current frame, with the previous one as a
hint. OUT is .trc or .c3d (the model markers, observed or estimated) or .jsonl (everything:
status, input point index, unlabeled points, part poses).
  --model FILE        calibrated model
  --input FILE        TRC or C3D file
  -o, --output FILE   .trc, .c3d or .jsonl
  --frames A:B        frame range (default all)
  --allow-truncated   keep the complete frames of a file that ends early (a warning)
)";

constexpr const char* kEvalHelp = R"(usage: mocap eval --model MODEL.json --trial FILE [options]

For each frame of a labeled trial: strip the labels, shuffle, perturb, label, compare with truth.
  --model FILE        calibrated model
  --trial FILE        labeled TRC or C3D file
  --frames A:B        frame range (default all)
  --json              print one JSON object instead of the table
  --progress          show live progress on stderr
  --allow-truncated   keep the complete frames of a file that ends early (a warning)
)";

constexpr const char* kSynthHelp = R"(usage: mocap synth -o FILE [options]

Writes the built-in synthetic subject (48 markers on 11 parts, walking and turning) with its
ground-truth labels, as TRC or C3D. Ghosts are written as extra markers named Ghost1, Ghost2...
  -o, --output FILE   .trc or .c3d
  --frames N          number of frames (default 600)
  --rate HZ           frame rate (default 120)
  --static            a standing calibration trial instead of walking
  --model-out FILE    also write the model calibrated on the built-in subject
)";

constexpr const char* kConvertHelp = R"(usage: mocap convert --input FILE -o OUT [options]

Writes a labeled TRC or C3D file as TRC or C3D (by OUT's extension), optionally a range of its
frames and at another frame rate: each marker linearly interpolated between the two frames around
each new frame's time, a gap where either is a gap.
  --input FILE        TRC or C3D file
  -o, --output FILE   .trc or .c3d
  --frames A:B        frame range of the input (default all)
  --rate HZ           frame rate of the output (default the input's)
  --allow-truncated   keep the complete frames of a file that ends early (a warning)
)";

std::vector<std::string> with(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

bool wants_help(int argc, const char* const* argv) {
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") return true;
  }
  return false;
}

/// `-o FILE` is accepted as a short form of `--output FILE`.
std::vector<const char*> expand_short(int argc, const char* const* argv) {
  std::vector<const char*> out(argv, argv + argc);
  for (auto& a : out) {
    if (std::string(a) == "-o") a = "--output";
  }
  return out;
}

/// --allow-truncated; what the readers warn about goes to stderr, one line each.
ReadOptions trial_read_options(const Args& args) {
  ReadOptions options;
  options.allow_truncated = args.flag("allow-truncated");
  options.warn = [](const ReadWarning& w) { std::cerr << "mocap: warning: " << w.text() << "\n"; };
  return options;
}

ExitCode calibrate_command(const Args& args, std::ostream& out) {
  const auto trials = args.all("trial");
  if (trials.empty()) throw UsageError("--trial", "is required");
  const PartsSpec parts = load_parts(args.required("parts"));
  const std::string output = args.required("output");
  std::vector<CalibrationInput> inputs;
  for (const auto& t : trials) {
    const TrialSpec spec = parse_trial_spec(t);
    inputs.push_back({t, slice(read_trial(spec.path, trial_read_options(args)), spec.range)});
  }
  CalibrationReport report;
  const Model model = calibrate(parts, inputs, CalibrationSettings{}, &report);
  save_model(output, model);
  out << "calibrated " << model.parts.size() << " parts, " << model.marker_count()
      << " markers from " << report.frames << " frames -> " << output << "\n";
  if (!report.ignored_labels.empty()) {
    out << "ignored labels (not in the parts file):";
    for (const auto& l : report.ignored_labels) out << ' ' << l;
    out << "\n";
  }
  return ExitCode::success;
}

std::string lower_extension(const std::string& path) {
  const auto dot = path.rfind('.');
  std::string ext = dot == std::string::npos ? "" : path.substr(dot + 1);
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext;
}

ExitCode label_command(const Args& args, std::ostream& out) {
  const std::string model_path = args.required("model");
  const std::string input = args.required("input"), output = args.required("output");
  const std::string ext = lower_extension(output);
  if (ext != "trc" && ext != "c3d" && ext != "jsonl") {
    throw UsageError("--output", "must end in .trc, .c3d or .jsonl: " + output);
  }
  const Model model = load_model(model_path);
  const Trial whole = read_trial(input, trial_read_options(args));
  const Trial trial =
      args.has("frames") ? slice(whole, parse_frame_range(*args.get("frames"))) : whole;
  Perturber perturber(trial.marker_count(), perturbation_from(args));
  Labeler labeler(model);
  Trial labeled;
  labeled.labels = model.markers;
  labeled.rate_hz = trial.rate_hz;
  labeled.first_frame = trial.first_frame;
  std::ofstream jsonl;
  if (ext == "jsonl") {
    jsonl.open(output);
    if (!jsonl) throw FileError(output, "cannot open for writing", errno);
  }
  PerturbedFrame frame;
  std::size_t labeled_points = 0, points = 0;
  for (std::size_t f = 0; f < trial.frame_count(); ++f) {
    perturber.apply(trial, f, frame);
    const Labeling& result = labeler.label(frame.points);
    points += frame.points.size();
    labeled_points += frame.points.size() - result.unlabeled.size();
    if (ext == "jsonl") {
      write_jsonl(jsonl, model, result, trial.first_frame + static_cast<long>(f));
    } else {
      for (const auto& m : result.markers) labeled.samples.push_back(m.position);
    }
  }
  if (ext == "jsonl") {
    if (!jsonl.flush()) throw FileError(output, "write failed");
  } else {
    write_trial(output, labeled);
  }
  out << "labeled " << trial.frame_count() << " frames: " << labeled_points << " of " << points
      << " points -> " << output << "\n";
  return ExitCode::success;
}

ExitCode eval_command(const Args& args, std::ostream& out) {
  const std::string model_path = args.required("model"), trial_path = args.required("trial");
  const Model model = load_model(model_path);
  const Trial trial = read_trial(trial_path, trial_read_options(args));
  EvalOptions options;
  if (auto f = args.get("frames")) options.frames = parse_frame_range(*f);
  options.perturbation = perturbation_from(args);
  if (args.flag("progress")) {
    options.progress = [](std::size_t done, std::size_t total, const EvalResult& r) {
      std::fprintf(stderr, "\r  frame %zu/%zu  accuracy %.4f  wrong_rate %.5f ", done, total,
                   r.accuracy(), r.wrong_rate());
      if (done == total) std::fprintf(stderr, "\n");
      std::fflush(stderr);
    };
  }
  const EvalResult result = evaluate(model, trial, options);
  if (args.flag("json")) {
    out << to_json(result).dump() << "\n";
  } else {
    out << format_table(result);
  }
  return ExitCode::success;
}

ExitCode convert_command(const Args& args, std::ostream& out) {
  const std::string input = args.required("input");
  const std::string output = args.required("output");
  Trial trial = read_trial(input, trial_read_options(args));
  if (auto f = args.get("frames")) trial = slice(trial, parse_frame_range(*f));
  const double from = trial.rate_hz;
  if (args.has("rate")) trial = resample(trial, args.number("rate", from, 1e-3, 1e6));
  write_trial(output, trial);
  out << "wrote " << trial.frame_count() << " frames of " << trial.marker_count() << " markers";
  if (trial.rate_hz != from) out << " at " << trial.rate_hz << " Hz (from " << from << " Hz)";
  out << " -> " << output << "\n";
  return ExitCode::success;
}

ExitCode synth_command(const Args& args, std::ostream& out) {
  synth::Options options;
  options.frames = static_cast<std::size_t>(args.integer("frames", 600, 1, 10'000'000));
  options.rate_hz = args.number("rate", 120, 1, 100000);
  options.static_pose = args.flag("static");
  const Perturbation p = perturbation_from(args);
  options.seed = p.seed;
  const std::string output = args.required("output");
  const Trial truth = synth::generate(options);
  Trial trial = truth;
  for (int g = 0; g < p.ghosts; ++g) trial.labels.push_back("Ghost" + std::to_string(g + 1));
  trial.samples.clear();
  Perturbation keep_order = p;
  keep_order.shuffle = false;
  Perturber perturber(truth.marker_count(), keep_order);
  PerturbedFrame frame;
  for (std::size_t f = 0; f < truth.frame_count(); ++f) {
    perturber.apply(truth, f, frame);
    const std::size_t base = trial.samples.size();
    trial.samples.resize(base + trial.marker_count(), nan_vec());
    int ghost = 0;
    for (std::size_t i = 0; i < frame.points.size(); ++i) {
      const int t = frame.truth[i];
      const std::size_t column = t >= 0 ? static_cast<std::size_t>(t)
                                        : truth.marker_count() + static_cast<std::size_t>(ghost++);
      trial.samples[base + column] = frame.points[i];
    }
  }
  write_trial(output, trial);
  out << "wrote " << trial.frame_count() << " frames of " << truth.marker_count() << " markers";
  if (p.ghosts > 0) out << " and " << p.ghosts << " ghosts";
  out << " -> " << output << "\n";
  if (auto model_out = args.get("model-out")) {
    save_model(*model_out, synth::model());
    out << "wrote the built-in model -> " << *model_out << "\n";
  }
  return ExitCode::success;
}

}  // namespace

ExitCode run(int argc, const char* const* argv, std::ostream& out, std::ostream& err) {
  if (argc < 2) {
    err << kMainHelp;
    return ExitCode::usage;
  }
  const std::string command = argv[1];
  if (command == "--help" || command == "-h" || command == "help") {
    out << kMainHelp;
    return ExitCode::success;
  }
  struct Command {
    const char* name;
    const char* help;
    std::vector<std::string> options, flags;
    ExitCode (*run)(const Args&, std::ostream&);
    bool perturb;
  };
  const std::vector<Command> commands = {
      {"calibrate",
       kCalibrateHelp,
       {"trial", "parts", "output"},
       {"allow-truncated"},
       calibrate_command,
       false},
      {"label",
       kLabelHelp,
       {"model", "input", "output", "frames"},
       {"allow-truncated"},
       label_command,
       true},
      {"eval",
       kEvalHelp,
       {"model", "trial", "frames"},
       {"json", "progress", "allow-truncated"},
       eval_command,
       true},
      {"run",
       kRunHelp,
       with({"model",     "replay",      "rate",          "frames",       "duration",
             "searchers", "deadline-ms", "stale-ms",      "stall-ms",     "realtime-priority",
             "logs",      "latency-out", "latency-label", "fault-every",  "fault-mode",
             "fault-ms",  "publish",     "vrpn-port",     "vrpn-address", "view"},
            run_natnet_options()),
       {"loop", "json", "quiet", "vrpn", "natnet", "allow-truncated"},
       run_command,
       true},
      {"bench",
       kBenchHelp,
       {"model", "trial", "duration", "rates", "sustain", "sustain-duration", "searchers",
        "realtime-priority", "stale-ms", "stall-ms"},
       {"json"},
       bench_command,
       false},
      {"keygen", kKeygenHelp, {"out"}, {}, keygen_command, false},
      {"status", kStatusHelp, {"config", "timeout-ms"}, {"json"}, status_command, false},
      {"convert",
       kConvertHelp,
       {"input", "output", "frames", "rate"},
       {"allow-truncated"},
       convert_command,
       false},
      {"synth",
       kSynthHelp,
       {"output", "frames", "rate", "model-out"},
       {"static"},
       synth_command,
       true},
  };
  auto it = std::find_if(commands.begin(), commands.end(),
                         [&](const Command& c) { return command == c.name; });
  if (it == commands.end()) {
    err << "mocap: unknown command \"" << command << "\"\n" << kMainHelp;
    return ExitCode::usage;
  }
  if (wants_help(argc, argv)) {
    out << it->help;
    if (it->perturb) out << perturbation_help();
    return ExitCode::success;
  }
  try {
    const auto expanded = expand_short(argc, argv);
    const Args args(argc, expanded.data(), 2,
                    it->perturb ? with(it->options, perturbation_options()) : it->options,
                    it->flags);
    if (!args.positional().empty() && command != "bench" && command != "status") {
      throw UsageError(args.positional().front(), "unexpected argument");
    }
    return it->run(args, out);
  } catch (const UsageError& e) {
    err << "mocap " << command << ": " << e.what() << "\n";
    return ExitCode::usage;
  } catch (const std::exception& e) {
    err << "mocap " << command << ": " << e.what() << "\n";
    return ExitCode::failure;
  }
}

ExitCode run(int argc, char** argv) { return run(argc, argv, std::cout, std::cerr); }

}  // namespace mocap::tool
