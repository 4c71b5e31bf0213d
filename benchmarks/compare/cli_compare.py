#!/usr/bin/python3
"""Times the `lrft` command line end to end per chunk (`encode`, `decode` and `score` over JSON
Lines, `encode` and `decode` over .npy) against the library per chunk on the same data in one
run, and prints the times and their ratios.

    benchmarks/compare/cli_compare.py --bin BUILD/bin [--chunks 20000] [--rounds 3] [--wall]
        [--cpu 0] [--before OTHER/lrft]

The data are --chunks random walks of 10 x 7 (numpy, seed 7), a FAST tokenizer fitted on them
with `lrft fit --vocab-size 2048`, the ids `lrft encode` gives them, and score lines {"pred",
"target", "horizon", "dim"} whose pred is the target for two lines in three and another
chunk's ids for the third. The library encodes and decodes the same chunks with the same
tokenizer (lrft_tokenizer_benchmarks' BM_CompareEncode and BM_CompareDecode on this data,
LRFT_COMPARE_DIR); its score per line is one target decode plus one completion's reward
(BM_ProcessRewardOneCompletion), what a CLI score line does.

A CLI time is the whole process (start, tokenizer load, reading, writing). "per chunk" divides
it by the chunk count; "each more" is what one more chunk costs, (T(N) - T(N/4)) / (3N/4) from
a second run on the first quarter of the data, and "fixed" what is left, the start and the
tokenizer load that a longer input spreads thinner. Times are CPU time (user + system) unless
--wall; the CLI and the library take turns --rounds times, each keeping its fastest, so that a
busy phase of a shared machine falls on both.
--before times another build of lrft (an earlier commit's) on the same inputs in the same
rounds.
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np


def write_data(folder, n):
    rng = np.random.default_rng(7)
    walks = np.clip(np.cumsum(rng.normal(0, 0.1, size=(n, 10, 7)), axis=1), -1, 1)
    for suffix, part in (("", walks), ("_q", walks[: n // 4])):
        np.save(os.path.join(folder, f"chunks{suffix}.npy"), part)
        with open(os.path.join(folder, f"chunks{suffix}.jsonl"), "w") as f:
            for c in part:
                f.write(json.dumps({"actions": c.tolist()}) + "\n")
    with open(os.path.join(folder, "strings.json"), "w") as f:
        f.write("[]")  # LRFT_COMPARE_DIR's strings, for the training benchmark this does not run


def timed(command, stdin_path, stdout_path, wall):
    """Runs `command`; returns its CPU time (or wall time) in seconds."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    with open(stdin_path, "rb") as i, open(stdout_path, "wb") as o:
        subprocess.run(command, stdin=i, stdout=o, check=True)
    elapsed = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return elapsed if wall else cpu


def library(bench, pattern, wall, pin, env=None):
    """Per-item seconds of the Google Benchmarks matching `pattern`, by name."""
    out = subprocess.run(pin + [bench, "--benchmark_filter=" + pattern, "--benchmark_format=json",
                                "--benchmark_min_time=0.3"], check=True, capture_output=True,
                         text=True, env=env).stdout
    times = {}
    for b in json.loads(out)["benchmarks"]:
        scale = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b.get("time_unit", "ns")]
        times[b["name"]] = (b["real_time"] if wall else b["cpu_time"]) * scale
    return times


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--bin", required=True, help="the build's bin folder")
    parser.add_argument("--chunks", type=int, default=20000)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--wall", action="store_true", help="wall time instead of CPU time")
    parser.add_argument("--cpu", default="0", help="the core to pin to (taskset -c); '' for none")
    parser.add_argument("--before", help="another lrft (an earlier build) to time on the same inputs")
    args = parser.parse_args()
    pin = ["taskset", "-c", args.cpu] if args.cpu else []
    lrft = os.path.join(args.bin, "lrft")
    n = args.chunks
    with tempfile.TemporaryDirectory(prefix="lrft-cli-bench-") as d:
        p = lambda name: os.path.join(d, name)
        write_data(d, n)
        subprocess.run([lrft, "fit", "--actions", p("chunks.npy"), "--out", p("tok"),
                        "--vocab-size", "2048"], check=True, capture_output=True)
        subprocess.run([lrft, "encode", "--tokenizer", p("tok")], stdin=open(p("chunks.jsonl")),
                       stdout=open(p("ids.jsonl"), "w"), check=True)
        ids = [json.loads(line)["ids"] for line in open(p("ids.jsonl"))]
        with open(p("score.jsonl"), "w") as f:
            for i, target in enumerate(ids):
                pred = ids[(i * 7919) % n] if i % 3 == 0 else target
                f.write(json.dumps({"pred": pred, "target": target, "horizon": 10, "dim": 7}) + "\n")
        for name in ("ids", "score"):  # the first quarter of the lines
            with open(p(f"{name}.jsonl")) as full, open(p(f"{name}_q.jsonl"), "w") as part:
                part.writelines(line for _, line in zip(range(n // 4), full))
        tok = ["--tokenizer", p("tok")]
        for suffix in ("", "_q"):
            subprocess.run([lrft, "encode"] + tok + ["--actions", p(f"chunks{suffix}.npy"), "--out",
                                                      p(f"ids{suffix}.npy")], check=True)
        shape = ["--horizon", "10", "--dim", "7"]
        null = os.devnull

        def commands(q):  # each command line and its standard input; q: "" or "_q"
            return {
                "encode (JSON Lines)": (["encode"] + tok, p(f"chunks{q}.jsonl")),
                "encode (.npy -> .npy)": (["encode"] + tok + ["--actions", p(f"chunks{q}.npy"),
                                                              "--out", p("out_ids.npy")], null),
                "decode (JSON Lines)": (["decode"] + tok + shape, p(f"ids{q}.jsonl")),
                "decode (.npy -> .npy)": (["decode"] + tok + shape + ["--ids", p(f"ids{q}.npy"),
                                                                      "--out", p("out.npy")], null),
                "score (JSON Lines)": (["score"] + tok, p(f"score{q}.jsonl")),
            }

        programs = [("", lrft)] + ([(", before", args.before)] if args.before else [])
        runs = {}  # (name, program label, quarter?) -> fastest seconds
        best_lib = {}
        env = dict(os.environ, LRFT_COMPARE_DIR=d)
        for _ in range(args.rounds):
            for q, count in (("", n), ("_q", n // 4)):
                for name, (command, stdin) in commands(q).items():
                    for label, program in programs:
                        seconds = timed(pin + [program] + command, stdin, null, args.wall)
                        key = (name, label, q)
                        runs[key] = min(runs.get(key, float("inf")), seconds)
            found = library(os.path.join(args.bin, "lrft_tokenizer_benchmarks"),
                            "BM_Compare(Encode|Decode)$", args.wall, pin, env)
            found.update(library(os.path.join(args.bin, "lrft_reward_benchmarks"),
                                 "BM_ProcessRewardOneCompletion$", args.wall, pin))
            for k, v in found.items():
                best_lib[k] = min(best_lib.get(k, float("inf")), v)
    enc = best_lib["BM_CompareEncode"]
    dec = best_lib["BM_CompareDecode"]
    reference = {"encode": enc, "decode": dec,
                 "score": dec + best_lib["BM_ProcessRewardOneCompletion"]}
    kind = "wall" if args.wall else "CPU"
    print(f"{n} chunks of 10 x 7 ({n // 4} for 'each more'), {kind} time, fastest of "
          f"{args.rounds} rounds")
    print(f"{'':28s} {'per chunk':>10s} {'each more':>10s} {'fixed':>8s} {'library':>8s} "
          f"{'ratio':>6s} {'ratio':>6s}")
    print(f"{'':28s} {'(us)':>10s} {'(us)':>10s} {'(ms)':>8s} {'(us)':>8s} {'all':>6s} "
          f"{'more':>6s}")
    for name in commands(""):
        for label, _ in programs:
            full, part = runs[(name, label, "")], runs[(name, label, "_q")]
            more = (full - part) / (n - n // 4)
            lib = reference[name.split()[0]]
            title = name.replace(")", label + ")")
            print(f"{title:28s} {full / n * 1e6:10.2f} {more * 1e6:10.2f} "
                  f"{(full - more * n) * 1e3:8.1f} {lib * 1e6:8.2f} {full / n / lib:6.2f} "
                  f"{more / lib:6.2f}")
    print("library, on the same chunks and tokenizer: encode BM_CompareEncode, decode "
          "BM_CompareDecode, score BM_CompareDecode + BM_ProcessRewardOneCompletion")

if __name__ == "__main__":
    sys.exit(main())
