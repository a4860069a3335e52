#!/usr/bin/env python3
"""Two subjects in one volume, from one recording: the recording beside itself, shifted in time
and in space, as one file and one model of both.

The second subject is the first one `--shift-frames` frames later, `--offset-mm` away along the
floor. Two identical subjects moving alike keep their identities only through the links and the
frame's geometry (the parts are the same shapes), which makes this the hard case of a crowd.

It writes, into --out:
  two_static.trc, two_trial.trc   the composed static and dynamic trials (labels A:..., B:...)
  two_trial_renamed.trc           the same points with the two subjects' names exchanged
  two.parts.json                  the parts file with each part twice (a_NAME, b_NAME)
  two.model.json                  the model calibrated on the static and the first frames
then runs `mocap eval` on the rest of the composed trial for each seed and prints one line each,
and a JSON summary with --json.

Nothing in one frame tells two subjects of one shape apart, so the first frame labeled names
them: which subject the labeler called A there is read from `mocap label`'s first frame (the same
seed, so the same perturbation), and the run is scored against the truth named that way (the
renamed file when the first frame named them the other way round). What is scored is then whether
the identities are kept, frame after frame, which is all continuity can do.

  bench/two_subjects.py --mocap build/bin/mocap --out /tmp/two \\
      --static data/hamner_static.trc --trial data/hamner_running.trc \\
      --parts models/hamner41.parts.json --seeds 7,99,1234

With --other-trial, the second subject is another recording with its own marker set and parts
file (--other-parts), resampled to its own rate or --rate by `mocap convert`, its mean place put
--offset-mm from the first subject's along the floor. The first subject's calibration is then as
the README's: its static trial and its first --calibrate-frames frames alone (the other subject
absent); the composed trial starts at the first subject's frame --calibrate-frames, and the other
subject's calibration is the composed trial's first --other-calibrate-frames frames, as the
README's for that recording. The subjects differ in shape, so nothing needs renaming.

  bench/two_subjects.py --mocap build/bin/mocap --out /tmp/pair \\
      --static data/hamner_static.trc --trial data/hamner_running.trc \\
      --parts models/hamner41.parts.json --other-trial data/qualisys_fullbody.c3d \\
      --other-parts models/qualisys55.parts.json --seeds 7,99,1234
"""

import argparse
import json
import math
import os
import subprocess
import sys


class TrcError(Exception):
    pass


def read_trc(path):
    """The marker names, the rate, the units, and a list of frames (each a list of (x, y, z) or
    None per marker). Only what a composition needs: the data rows must be whole. A sample at
    exactly (0, 0, 0) is a gap, as mocap's reader takes it (exporters write gaps so)."""
    with open(path, encoding="utf-8", errors="strict") as f:
        lines = f.read().splitlines()
    if len(lines) < 5:
        raise TrcError(f"{path}: {len(lines)} lines, too short for a TRC header")
    keys = lines[1].split("\t")
    values = lines[2].split("\t")
    header = dict(zip([k.strip() for k in keys], [v.strip() for v in values]))
    try:
        rate = float(header["DataRate"])
    except (KeyError, ValueError) as e:
        raise TrcError(f"{path}: line 3: no DataRate ({e})") from None
    units = header.get("Units", "mm")
    names = [n.strip() for n in lines[3].split("\t")[2:] if n.strip()]
    frames = []
    for number, line in enumerate(lines[5:], start=6):
        if not line.strip():
            continue
        fields = line.split("\t")
        coords = fields[2:]
        if len(coords) < 3 * len(names):
            coords += [""] * (3 * len(names) - len(coords))
        frame = []
        for m in range(len(names)):
            xyz = coords[3 * m:3 * m + 3]
            if any(not v.strip() for v in xyz):
                frame.append(None)
                continue
            try:
                p = tuple(float(v) for v in xyz)
            except ValueError:
                raise TrcError(f"{path}: line {number}: marker {names[m]}: {xyz!r}") from None
            gap = not all(math.isfinite(c) for c in p) or p == (0.0, 0.0, 0.0)
            frame.append(None if gap else p)
        frames.append(frame)
    if not frames:
        raise TrcError(f"{path}: no frames")
    return names, rate, units, frames


def write_trc(path, names, rate, units, frames):
    with open(path, "w", encoding="utf-8") as f:
        f.write(f"PathFileType\t4\t(X/Y/Z)\t{os.path.basename(path)}\n")
        f.write("DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
                "OrigDataStartFrame\tOrigNumFrames\n")
        f.write(f"{rate:g}\t{rate:g}\t{len(frames)}\t{len(names)}\t{units}\t{rate:g}\t1\t"
                f"{len(frames)}\n")
        f.write("Frame#\tTime\t" + "\t".join(n + "\t\t" for n in names) + "\n")
        f.write("\t\t" + "\t".join(f"X{k}\tY{k}\tZ{k}" for k in range(1, len(names) + 1)) + "\n")
        f.write("\n")
        for i, frame in enumerate(frames):
            cells = []
            for p in frame:
                cells += ["", "", ""] if p is None else [f"{c:.6f}" for c in p]
            f.write(f"{i + 1}\t{i / rate:.6f}\t" + "\t".join(cells) + "\n")


def compose(a, b, offset):
    """Frame k holds a[k]'s markers, then b[k]'s moved by `offset`."""
    out = []
    for fa, fb in zip(a, b):
        moved = [None if p is None else (p[0] + offset[0], p[1] + offset[1], p[2] + offset[2])
                 for p in fb]
        out.append(fa + moved)
    return out


def first_frame_renamed(label_jsonl, names, truth):
    """Whether the first frame of `mocap label`'s output calls subject B what the truth calls A:
    each observed label votes for the subject whose true marker of that name it sits on."""
    with open(label_jsonl, encoding="utf-8") as f:
        first = json.loads(f.readline())
    index = {n: k for k, n in enumerate(names)}
    half = len(names) // 2
    same = other = 0
    for m in first["markers"]:
        k = index.get(m["label"])
        if k is None or m["status"] != "observed" or m["position"] is None:
            continue
        twin = k + half if k < half else k - half
        here, there = truth[k], truth[twin]
        if here is None or there is None:
            continue
        if math.dist(m["position"], here) < math.dist(m["position"], there):
            same += 1
        else:
            other += 1
    return other > same


def horizontal_axis(frames):
    """The axis to shift along: of the two that are not up, the one the subject moves along less
    (up is the axis with the largest mean, the markers being above the floor)."""
    sums, lo, hi = [0.0] * 3, [math.inf] * 3, [-math.inf] * 3
    count = 0
    for frame in frames:
        for p in frame:
            if p is None:
                continue
            count += 1
            for k in range(3):
                sums[k] += p[k]
                lo[k], hi[k] = min(lo[k], p[k]), max(hi[k], p[k])
    up = max(range(3), key=lambda k: sums[k] / max(count, 1))
    flat = [k for k in range(3) if k != up]
    return min(flat, key=lambda k: hi[k] - lo[k])


def mean_point(frames):
    total, count = [0.0, 0.0, 0.0], 0
    for frame in frames:
        for p in frame:
            if p is not None:
                count += 1
                for k in range(3):
                    total[k] += p[k]
    return [t / max(count, 1) for t in total]


def prefixed_parts(parts, prefix, label):
    out = []
    for p in parts["parts"]:
        q = dict(p)
        q["name"] = prefix + p["name"]
        q["markers"] = [label + m for m in p["markers"]]
        if "links" in p:
            q["links"] = [label + m for m in p["links"]]
        out.append(q)
    return out


def convert(mocap, path, out, rate=None, frames=None):
    """`mocap convert` of a TRC or C3D file to TRC, read back."""
    cmd = [mocap, "convert", "--input", path, "-o", out]
    if rate is not None:
        cmd += ["--rate", f"{rate:g}"]
    if frames is not None:
        cmd += ["--frames", frames]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    return read_trc(out)


def run_other(args):
    """Two subjects of different marker sets (see the module's text)."""
    os.makedirs(args.out, exist_ok=True)
    o_names, o_rate, o_units, other = convert(
        args.mocap, args.other_trial, os.path.join(args.out, "other.trc"), args.rate)
    a_names, a_rate, a_units, a_first = read_trc(args.trial)
    s_names, s_rate, s_units, static = read_trc(args.static)
    if o_units != "mm" or a_units != "mm" or s_units != "mm":
        raise TrcError("the composed trials need millimetres (mocap convert writes them)")
    _, _, _, a_rest = convert(args.mocap, args.trial, os.path.join(args.out, "first_rest.trc"),
                              o_rate, f"{args.calibrate_frames}:")
    frames = min(len(a_rest), len(other))
    if frames <= args.other_calibrate_frames:
        raise TrcError(f"{frames} composed frames, too few for {args.other_calibrate_frames} "
                       "calibration frames")
    a_rest, other = a_rest[:frames], other[:frames]
    axis = horizontal_axis(a_first)
    target = mean_point(a_rest)
    target[axis] += args.offset_mm
    here = mean_point(other)
    offset = [target[k] - here[k] for k in range(3)]
    names = ["A:" + n for n in a_names] + ["B:" + n for n in o_names]
    composed = compose(a_rest, other, offset)
    nearest = min(math.dist(mean_point([f[:len(a_names)]]), mean_point([f[len(a_names):]]))
                  for f in composed)
    absent = [None] * len(o_names)
    trial_path = os.path.join(args.out, "pair_trial.trc")
    alone_path = os.path.join(args.out, "pair_first_alone.trc")
    static_path = os.path.join(args.out, "pair_static.trc")
    parts_path = os.path.join(args.out, "pair.parts.json")
    model_path = os.path.join(args.out, "pair.model.json")
    write_trc(trial_path, names, o_rate, "mm", composed)
    write_trc(alone_path, names, a_rate, "mm",
              [f + absent for f in a_first[:args.calibrate_frames]])
    write_trc(static_path, ["A:" + n for n in s_names] + ["B:" + n for n in o_names], s_rate, "mm",
              [f + absent for f in static])
    with open(args.parts, encoding="utf-8") as f:
        a_parts = json.load(f)
    with open(args.other_parts, encoding="utf-8") as f:
        o_parts = json.load(f)
    with open(parts_path, "w", encoding="utf-8") as f:
        json.dump({"description": "Two subjects: " + a_parts.get("description", "") + " / " +
                   o_parts.get("description", ""),
                   "parts": prefixed_parts(a_parts, "a_", "A:") +
                   prefixed_parts(o_parts, "b_", "B:")}, f, indent=1)
    last = args.other_calibrate_frames - 1
    subprocess.run([args.mocap, "calibrate", "--trial", static_path, "--trial", alone_path,
                    "--trial", f"{trial_path}@0:{last}", "--parts", parts_path, "-o", model_path],
                   check=True, stdout=subprocess.DEVNULL)
    evaluated = f"{args.other_calibrate_frames}:{frames - 1}"
    print(f"two subjects: {args.trial} from its frame {args.calibrate_frames} and "
          f"{args.other_trial}, both at {o_rate:g} Hz, mean places {args.offset_mm:g} mm apart "
          f"along axis {'xyz'[axis]} (nearest {nearest:.0f} mm); {len(names)} markers, "
          f"{len(a_parts['parts']) + len(o_parts['parts'])} parts; evaluated on frames "
          f"{evaluated}", flush=True)
    results = []
    for kind, seed in cases(args):
        perturb = [] if seed is None else args.perturb.split() + ["--seed", str(seed)]
        cmd = [args.mocap, "eval", "--model", model_path, "--trial", trial_path, "--frames",
               evaluated, "--json"] + perturb
        j = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        results.append(report(kind, seed, None, j))
    return results


def cases(args):
    runs = [("clean", None)]
    if args.perturb.strip():
        runs += [("perturbed", int(s)) for s in args.seeds.split(",") if s.strip()]
    return runs


def report(kind, seed, named, j):
    row = {"case": kind, "seed": seed, "first_frame_named": named,
           "accuracy": j["accuracy"], "wrong_rate": j["wrong_rate"], "wrong": j["wrong"],
           "pose_outliers": j["pose_outliers"], "select_nodes_max": j["select_nodes_max"],
           "us_per_frame_mean": j["us_per_frame_mean"]}
    naming = f"first frame {named}  " if named else ""
    print(f"  {kind:9} seed {seed if seed is not None else '-':>5}: {naming}accuracy "
          f"{row['accuracy']:.4f}  wrong_rate {row['wrong_rate']:.4f} ({row['wrong']})  "
          f"pose_outliers {row['pose_outliers']:.4f}  nodes max {row['select_nodes_max']}  "
          f"{row['us_per_frame_mean']:.0f} us/frame", flush=True)
    return row


def doubled_parts(parts):
    return {"description": "Two copies of: " + parts.get("description", ""),
            "parts": prefixed_parts(parts, "a_", "A:") + prefixed_parts(parts, "b_", "B:")}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mocap", default="build/bin/mocap")
    ap.add_argument("--out", required=True)
    ap.add_argument("--static", required=True)
    ap.add_argument("--trial", required=True)
    ap.add_argument("--parts", required=True)
    ap.add_argument("--shift-frames", type=int, default=200)
    ap.add_argument("--offset-mm", type=float, default=1500)
    ap.add_argument("--calibrate-frames", type=int, default=120,
                    help="the composed trial's first frames used to calibrate (default 120)")
    ap.add_argument("--seeds", default="7,99,1234")
    ap.add_argument("--perturb", default="--occlude 0.1 --gap-frames 10 --ghosts 2 --noise-mm 1",
                    help="mocap eval's perturbation options ('' for clean only)")
    ap.add_argument("--other-trial", help="the second subject: another recording (TRC or C3D)")
    ap.add_argument("--other-parts", help="its parts file (with --other-trial)")
    ap.add_argument("--other-calibrate-frames", type=int, default=100,
                    help="the composed trial's first frames that calibrate it (default 100)")
    ap.add_argument("--rate", type=float,
                    help="the composed trial's rate with --other-trial (default the other's)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()

    if args.other_trial:
        if not args.other_parts:
            print("two_subjects: --other-trial needs --other-parts", file=sys.stderr)
            return 2
        try:
            results = run_other(args)
        except (OSError, TrcError, UnicodeDecodeError, subprocess.CalledProcessError) as e:
            print(f"two_subjects: {e}", file=sys.stderr)
            return 1
        if args.json:
            print(json.dumps(results))
        return 0

    try:
        names, rate, units, trial = read_trc(args.trial)
        snames, srate, sunits, static = read_trc(args.static)
    except (OSError, TrcError, UnicodeDecodeError) as e:
        print(f"two_subjects: {e}", file=sys.stderr)
        return 1
    if args.shift_frames < 0 or args.shift_frames + args.calibrate_frames >= len(trial):
        print(f"two_subjects: {args.trial} has {len(trial)} frames, too few for a shift of "
              f"{args.shift_frames} and {args.calibrate_frames} calibration frames",
              file=sys.stderr)
        return 2
    axis = horizontal_axis(trial)
    offset = [0.0, 0.0, 0.0]
    offset[axis] = args.offset_mm
    two_names = ["A:" + n for n in names] + ["B:" + n for n in names]
    composed = compose(trial[:len(trial) - args.shift_frames], trial[args.shift_frames:], offset)
    static_two = compose(static, static, offset)
    os.makedirs(args.out, exist_ok=True)
    trial_path = os.path.join(args.out, "two_trial.trc")
    static_path = os.path.join(args.out, "two_static.trc")
    parts_path = os.path.join(args.out, "two.parts.json")
    model_path = os.path.join(args.out, "two.model.json")
    renamed_path = os.path.join(args.out, "two_trial_renamed.trc")
    write_trc(trial_path, two_names, rate, units, composed)
    renamed = ["B:" + n for n in names] + ["A:" + n for n in names]
    write_trc(renamed_path, renamed, rate, units, composed)
    write_trc(static_path, ["A:" + n for n in snames] + ["B:" + n for n in snames], srate, sunits,
              static_two)
    with open(args.parts, encoding="utf-8") as f:
        parts = json.load(f)
    with open(parts_path, "w", encoding="utf-8") as f:
        json.dump(doubled_parts(parts), f, indent=1)
    last = args.calibrate_frames - 1
    subprocess.run([args.mocap, "calibrate", "--trial", static_path, "--trial",
                    f"{trial_path}@0:{last}", "--parts", parts_path, "-o", model_path],
                   check=True, stdout=subprocess.DEVNULL)
    frames = f"{args.calibrate_frames}:{len(composed) - 1}"
    print(f"two subjects: {args.trial} and itself {args.shift_frames} frames later, "
          f"{args.offset_mm:g} mm along axis {'xyz'[axis]}; {len(two_names)} markers, "
          f"{2 * len(parts['parts'])} parts; evaluated on frames {frames}", flush=True)
    results = []
    for kind, seed in cases(args):
        perturb = [] if seed is None else args.perturb.split() + ["--seed", str(seed)]
        first = os.path.join(args.out, "first.jsonl")
        # The first frame alone: the perturbation is one stream from the seed, frame by frame,
        # so that frame is perturbed and labeled as in the whole run.
        one = f"{args.calibrate_frames}:{args.calibrate_frames}"
        subprocess.run([args.mocap, "label", "--model", model_path, "--input", trial_path,
                        "--frames", one, "-o", first] + perturb,
                       check=True, stdout=subprocess.DEVNULL)
        flipped = first_frame_renamed(first, two_names, composed[args.calibrate_frames])
        cmd = [args.mocap, "eval", "--model", model_path, "--trial",
               renamed_path if flipped else trial_path, "--frames", frames, "--json"] + perturb
        j = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        results.append(report(kind, seed, "B A" if flipped else "A B", j))
    if args.json:
        print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
