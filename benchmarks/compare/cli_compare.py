#!/usr/bin/python3
"""Times the `lrft` command line end to end per chunk (`encode`, `decode` and `score` over JSON
Lines, `encode` and `decode` over .npy) against the library per chunk (Google Benchmark's
BM_FastEncode/10/7, BM_FastDecode/10/7 and BM_ProcessRewardOneCompletion) in one run, and
prints the times and their ratios.

    benchmarks/compare/cli_compare.py --bin BUILD/bin [--chunks 20000] [--rounds 3] [--wall]
        [--cpu 0] [--before OTHER/lrft]

The data are --chunks random walks of 10 x 7 (numpy, seed 7; the library's benchmark fixture
draws random walks too), a FAST tokenizer fitted on them with `lrft fit --vocab-size 2048`
(the fixture's vocabulary size), the ids `lrft encode` gives them, and score lines {"pred",
"target", "horizon", "dim"} whose pred is the target for two lines in three and another
chunk's ids for the third. A CLI time is the whole process (start, tokenizer load, reading,
writing), divided by the chunk count; the library's score per line is one target decode
(BM_FastDecode) plus one completion's reward (BM_ProcessRewardOneCompletion), what a CLI score
line does. Times are CPU time (user + system) unless --wall; the CLI and the library take turns
--rounds times, each keeping its fastest, so that a busy phase of a shared machine falls on both.
--before times another build of lrft (an earlier commit's) on the same JSON Lines in the same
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
    np.save(os.path.join(folder, "chunks.npy"), walks)
    with open(os.path.join(folder, "chunks.jsonl"), "w") as f:
        for c in walks:
            f.write(json.dumps({"actions": c.tolist()}) + "\n")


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


def library(bench, pattern, wall, pin):
    """Per-item seconds of the Google Benchmarks matching `pattern`, by name."""
    out = subprocess.run(pin + [bench, "--benchmark_filter=" + pattern, "--benchmark_format=json",
                                "--benchmark_min_time=0.3"], check=True, capture_output=True,
                         text=True).stdout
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
    parser.add_argument("--before", help="another lrft (an earlier build) to time on the JSON Lines")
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
        tok = ["--tokenizer", p("tok")]
        shape = ["--horizon", "10", "--dim", "7"]
        null = os.devnull
        cli = {
            "encode (JSON Lines)": (["encode"] + tok, p("chunks.jsonl")),
            "encode (.npy -> .npy)": (["encode"] + tok + ["--actions", p("chunks.npy"), "--out",
                                                          p("ids.npy")], null),
            "decode (JSON Lines)": (["decode"] + tok + shape, p("ids.jsonl")),
            "decode (.npy -> .npy)": (["decode"] + tok + shape + ["--ids", p("ids.npy"), "--out",
                                                                  p("out.npy")], null),
            "score (JSON Lines)": (["score"] + tok, p("score.jsonl")),
        }
        if args.before:
            for name in [k for k in cli if "JSON Lines" in k]:
                cli[name.replace("JSON Lines", "JSON Lines, before")] = cli[name] + (args.before,)
        best_cli = {name: float("inf") for name in cli}
        best_lib = {}
        for _ in range(args.rounds):
            for name, (command, stdin, *program) in cli.items():
                seconds = timed(pin + [program[0] if program else lrft] + command, stdin, null,
                                args.wall)
                best_cli[name] = min(best_cli[name], seconds / n)
            found = library(os.path.join(args.bin, "lrft_tokenizer_benchmarks"),
                            "BM_Fast(Encode|Decode)/10/7$", args.wall, pin)
            found.update(library(os.path.join(args.bin, "lrft_reward_benchmarks"),
                                 "BM_ProcessRewardOneCompletion$", args.wall, pin))
            for k, v in found.items():
                best_lib[k] = min(best_lib.get(k, float("inf")), v)
    enc = best_lib["BM_FastEncode/10/7"]
    dec = best_lib["BM_FastDecode/10/7"]
    score = dec + best_lib["BM_ProcessRewardOneCompletion"]
    reference = {"encode": enc, "decode": dec, "score": score}
    kind = "wall" if args.wall else "CPU"
    print(f"{n} chunks of 10 x 7, {kind} time per chunk, fastest of {args.rounds} rounds")
    print(f"{'':28s} {'lrft (us)':>10s} {'library (us)':>13s} {'ratio':>7s}")
    for name, seconds in best_cli.items():
        lib = reference[name.split()[0]]
        print(f"{name:28s} {seconds * 1e6:10.2f} {lib * 1e6:13.2f} {seconds / lib:7.2f}")
    print("library: encode BM_FastEncode/10/7, decode BM_FastDecode/10/7, score BM_FastDecode/10/7"
          " + BM_ProcessRewardOneCompletion")


if __name__ == "__main__":
    sys.exit(main())
