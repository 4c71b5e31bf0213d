#!/usr/bin/python3
"""Times FAST encode, decode and BPE training with the reference pipeline (scipy + numpy as
UniversalActionProcessor runs them, Hugging Face tokenizers through its npm binding) and with
lrft (Google Benchmark, one core) on the same data, and prints per-chunk times and ratios: one chunk
per call on one core, and whole batches (numpy/scipy on the batch, Hugging Face's encodeBatch
and decodeBatch, lrft's encode_batch and decode_batch) on every core.

The Python processor calls Hugging Face tokenizers through its Python binding; here the BPE
step runs in the npm binding of the same Rust library (timed inside node, per chunk), so the
reference time per chunk = the numpy/scipy part (timed here) + the tokenizers part (node).

    benchmarks/compare/fast_compare.py --bench BUILD/bin/lrft_tokenizer_benchmarks \
        --node-modules BUILD/reference-node/node_modules [--chunks 2000] [--train-chunks 10000]

Encode and decode times are the fastest of --repeat timed passes on both sides (3 by default),
and the two sides take turns --rounds times (3 by default), each keeping its fastest, so that a
slow phase of a shared machine falls on both sides rather than on whichever was timed then;
training is timed once.
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy.fft import dct, idct

NODE = r"""
const fs = require("fs");
const { Tokenizer } = require("tokenizers");
const job = JSON.parse(fs.readFileSync(0, "utf8"));
(async () => {
  const level = { type: "ByteLevel", add_prefix_space: false, trim_offsets: true, use_regex: true };
  const empty = JSON.stringify({ version: "1.0", truncation: null, padding: null, added_tokens: [],
    normalizer: null, pre_tokenizer: level, post_processor: null, decoder: level,
    model: { type: "BPE", dropout: null, unk_token: null, continuing_subword_prefix: null,
             end_of_word_suffix: null, fuse_unk: false, byte_fallback: false, ignore_merges: false,
             vocab: {}, merges: [] } });
  let tok = Tokenizer.fromString(empty);
  // Wall time, or CPU time (user + system of this process) with job.cpu.
  const now = () => job.cpu ? (process.cpuUsage().user + process.cpuUsage().system) / 1e6
                            : Number(process.hrtime.bigint()) / 1e9;
  let t0 = now();
  let train_s = 0;
  if (job.train_file) {
    tok.train([job.train_file]);
    train_s = now() - t0;
    tok.save(job.tokenizer);
  }
  tok = Tokenizer.fromFile(job.tokenizer);
  // The fastest of job.repeat timed passes of work() (the machine may be shared), and what the
  // last pass returned.
  const wall = () => Number(process.hrtime.bigint()) / 1e9;
  const fastest = async (work, clock = now) => {
    let best = Infinity, value = null;
    for (let r = 0; r < job.repeat; ++r) {
      const t = clock();
      value = await work();
      best = Math.min(best, clock() - t);
    }
    return [best, value];
  };
  const [encode_s, ids] = await fastest(async () => {
    const out = [];
    for (const s of job.strings) out.push(Array.from((await tok.encode(s)).getIds()));
    return out;
  });
  const [decode_s, texts] = await fastest(async () => {
    const out = [];
    for (const v of ids) out.push(await tok.decode(v, false));
    return out;
  });
  fs.writeFileSync(job.decoded, JSON.stringify(texts));
  // The batch calls (the Rust library spreads a batch over every core): wall time, always.
  const [encode_batch_s] = await fastest(async () => tok.encodeBatch(job.strings), wall);
  const [decode_batch_s] = await fastest(async () => tok.decodeBatch(ids, false), wall);
  process.stdout.write(JSON.stringify({ train_s, encode_s, decode_s, encode_batch_s, decode_batch_s, ids }));
})().catch((e) => { console.error(e); process.exit(1); });
"""


CPU = False
REPEAT = 3  # timed passes per measurement, on both sides; the fastest counts
ROUNDS = 3  # turns of reference and lrft measurements (see alternate)


def clock():
    return time.process_time() if CPU else time.perf_counter()


def walks(n, h, d, rng):
    x = rng.uniform(-0.8, 0.8, size=(n, 1, d)) + np.cumsum(rng.normal(0, 0.05, size=(n, h, d)), axis=1)
    return np.clip(x, -1, 1)


def reference_strings(chunks, scale, min_token):
    # UniversalActionProcessor.__call__ up to the BPE call, one chunk at a time.
    out = []
    for a in chunks:
        coeff = np.around(dct(a[None, ...], axis=1, norm="ortho") * scale)[0]
        out.append("".join(map(chr, np.maximum(coeff.flatten() - min_token, 0).astype(int))))
    return out


def reference_strings_batched(chunks, scale, min_token):
    # UniversalActionProcessor.__call__ on the whole batch: one DCT and one rounding for all
    # chunks, then a string per chunk.
    coeff = np.around(dct(chunks, axis=1, norm="ortho") * scale)
    codes = np.maximum(coeff.reshape(len(chunks), -1) - min_token, 0).astype(int)
    return ["".join(map(chr, row)) for row in codes]


def reference_decode_batched(texts, h, d, scale, min_token):
    # UniversalActionProcessor.decode of a batch: the code points per text, one IDCT for all.
    coeffs = np.zeros((len(texts), h, d))
    for i, text in enumerate(texts):
        coeff = np.array(list(map(ord, text))) + min_token
        if coeff.size == h * d:
            coeffs[i] = coeff.reshape(h, d)
    return idct(coeffs / scale, axis=1, norm="ortho")


def reference_decode(texts, h, d, scale, min_token):
    # UniversalActionProcessor.decode after the BPE decode.
    out = []
    for text in texts:
        try:
            coeff = np.array(list(map(ord, text))) + min_token
            coeff = coeff.reshape(-1, d)
            assert coeff.shape == (h, d)
        except Exception:  # the processor prints an error and decodes zeros
            coeff = np.zeros((h, d))
        out.append(idct(coeff / scale, axis=0, norm="ortho"))
    return out


def run_node(job, env):
    # The Hugging Face side of one job (NODE above): its timings and ids. Node runs on every
    # core; its per-chunk calls are single-threaded, its batch calls use them all.
    return json.loads(subprocess.run(["node", "-e", NODE], input=json.dumps(job), env=env, check=True,
                                     capture_output=True, text=True).stdout)


def fastest(work, clock_fn=None):
    # The fastest of REPEAT timed calls of work(), in seconds, and what the last call returned
    # (clock_fn: the clock, by default CPU or wall time as asked; the batched parts take wall).
    clock_fn = clock_fn or clock
    best, value = float("inf"), None
    for _ in range(REPEAT):
        t0 = clock_fn()
        value = work()
        best = min(best, clock_fn() - t0)
    return best, value


def alternate(reference, ours):
    # ROUNDS turns of reference() then ours(), each returning a dict of times (other values are
    # ignored); the fastest time per key on each side.
    best = ({}, {})
    for _ in range(ROUNDS):
        for side, measure in zip(best, (reference, ours)):
            for key, value in measure().items():
                if isinstance(value, (int, float)):
                    side[key] = min(side.get(key, float("inf")), value)
    return best


def time_reference_decode(job, h, d, scale, min_token, batched=False):
    # The numpy/scipy decode of the texts the job's Hugging Face decode wrote, in seconds.
    with open(job["decoded"], encoding="utf-8") as f:
        texts = json.load(f)
    if batched:
        return fastest(lambda: reference_decode_batched(texts, h, d, scale, min_token), time.perf_counter)[0]
    return fastest(lambda: reference_decode(texts, h, d, scale, min_token))[0]


def write_processor_config(directory, h, d, scale, min_token):
    # processor_config.json of a tokenizer directory whose BPE Hugging Face trained (vocab 30000).
    with open(os.path.join(directory, "processor_config.json"), "w") as f:
        json.dump({"action_dim": d, "auto_map": {"AutoProcessor": "processing_action_tokenizer.UniversalActionProcessor"},
                   "min_token": min_token, "processor_class": "UniversalActionProcessor", "scale": scale,
                   "time_horizon": h, "vocab_size": 30000}, f)


def lrft_times(bench, compare_dir, tokenizer="tok", pattern=None, repeat=None):
    # Per-item times of the benchmarks matching pattern, the fastest of `repeat` (REPEAT)
    # repetitions each. By default the per-chunk encode and decode, on core 0 alone, and the
    # batch calls, on every core.
    if pattern is None:
        times = lrft_times(bench, compare_dir, tokenizer, "BM_Compare(Encode|Decode)$", repeat)
        times.update(lrft_times(bench, compare_dir, tokenizer, "BM_Compare(Encode|Decode)Batch", repeat))
        return times
    env = dict(os.environ, LRFT_COMPARE_DIR=compare_dir, LRFT_COMPARE_TOKENIZER=tokenizer)
    pin = [] if pattern.endswith("Batch") else ["taskset", "-c", "0"]
    text = subprocess.run(pin + [bench, "--benchmark_filter=" + pattern, "--benchmark_format=json",
                                 "--benchmark_min_time=0.3", f"--benchmark_repetitions={repeat or REPEAT}"],
                          env=env, check=True, capture_output=True, text=True).stdout
    times = {}
    for b in json.loads(text)["benchmarks"]:
        if b.get("run_type") == "aggregate":
            continue
        unit = {"ns": 1e-9, "us": 1e-6, "ms": 1e-3, "s": 1.0}[b["time_unit"]]
        name = b["name"].split("/")[0]
        # The batch benchmarks run on every core: their wall time, whatever CPU says, per chunk.
        batch = name.endswith("Batch")
        per_item = b["real_time" if batch or not CPU else "cpu_time"] * unit / (b["batch_chunks"] if batch else 1)
        times[name] = min(times.get(name, float("inf")), per_item)
    return times


def run_shape(args, h, d, n, rng):
    scale = 10
    chunks = walks(max(n, args.train_chunks), h, d, rng)
    flat = np.concatenate([dct(a, axis=0, norm="ortho").flatten() for a in chunks])
    min_token = int(np.around(flat * scale).min())
    with tempfile.TemporaryDirectory() as tmp:
        train_strings = reference_strings(chunks[: args.train_chunks], scale, min_token)
        with open(os.path.join(tmp, "train.txt"), "w", encoding="utf-8") as f:
            f.write("\n".join(s.replace("\n", " ").replace("\r", " ") for s in train_strings))
        sample = chunks[:n]
        strings = reference_strings(sample, scale, min_token)
        tokdir = os.path.join(tmp, "tok")
        os.makedirs(tokdir)
        job = {"train_file": os.path.join(tmp, "train.txt"), "tokenizer": os.path.join(tokdir, "tokenizer.json"),
               "strings": strings, "decoded": os.path.join(tmp, "decoded.json"), "cpu": CPU,
               "repeat": REPEAT}
        env = dict(os.environ, NODE_PATH=args.node_modules)
        train_s = run_node(job, env)["train_s"]  # trains and saves the HF-default vocabulary
        write_processor_config(tokdir, h, d, scale, min_token)
        np.save(os.path.join(tmp, "chunks.npy"), sample.astype(np.float64))
        with open(os.path.join(tmp, "strings.json"), "w", encoding="utf-8") as f:
            json.dump([s.replace("\n", " ").replace("\r", " ") for s in train_strings], f)
        job = dict(job, train_file=None)

        def reference_round():
            # The reference's encode and decode with the HF-default vocabulary, both parts, per
            # chunk and batched.
            py_encode = fastest(lambda: reference_strings(sample, scale, min_token))[0] / n
            py_encode_batch = fastest(lambda: reference_strings_batched(sample, scale, min_token),
                                      time.perf_counter)[0] / n
            times = run_node(job, env)
            return dict(times, py_encode=py_encode, py_encode_batch=py_encode_batch,
                        py_decode=time_reference_decode(job, h, d, scale, min_token) / n,
                        py_decode_batch=time_reference_decode(job, h, d, scale, min_token, True) / n)

        node, ours = alternate(reference_round, lambda: lrft_times(args.bench, tmp))
        py_encode, py_decode = node["py_encode"], node["py_decode"]
        ours.update(lrft_times(args.bench, tmp, pattern="BM_CompareTrain", repeat=1))
        # FAST's own vocabulary (fit with the reference's options by lrft), loaded by both sides.
        np.save(os.path.join(tmp, "train_chunks.npy"), chunks[: args.train_chunks].astype(np.float64))
        fit = lrft_times(args.bench, tmp, pattern="BM_CompareFit", repeat=1)
        fast_job = dict(job, tokenizer=os.path.join(tmp, "lrft_tok", "tokenizer.json"), train_file=None)
        with open(os.path.join(tmp, "lrft_tok", "processor_config.json")) as f:
            fast_min = json.load(f)["min_token"]
        fast_job["strings"] = reference_strings(sample, scale, fast_min)
        node_fast, ours_fast = alternate(lambda: run_node(fast_job, env),
                                         lambda: lrft_times(args.bench, tmp, tokenizer="lrft_tok"))
        # FAST+'s layout: its fixed min_token -354 puts each coefficient near 0 on a two-byte
        # character (U+0100 and up from coefficient -98); Hugging Face trains a vocabulary on those
        # strings (train() defaults) and both sides encode and decode with it.
        plus_min = -354
        plus_train = os.path.join(tmp, "train_plus.txt")
        with open(plus_train, "w", encoding="utf-8") as f:
            f.write("\n".join(reference_strings(chunks[: args.train_chunks], scale, plus_min)))
        plusdir = os.path.join(tmp, "plus")
        os.makedirs(plusdir)
        plus_job = dict(job, train_file=plus_train, tokenizer=os.path.join(plusdir, "tokenizer.json"),
                        strings=reference_strings(sample, scale, plus_min))
        run_node(plus_job, env)  # trains and saves the FAST+ layout's vocabulary
        write_processor_config(plusdir, h, d, scale, plus_min)
        plus_job = dict(plus_job, train_file=None)

        def plus_round():
            times = run_node(plus_job, env)
            return dict(times, py_decode=time_reference_decode(plus_job, h, d, scale, plus_min) / n,
                        py_decode_batch=time_reference_decode(plus_job, h, d, scale, plus_min, True) / n)

        node_plus, ours_plus = alternate(plus_round, lambda: lrft_times(args.bench, tmp, tokenizer="plus"))
        py_decode_plus = node_plus["py_decode"]
        py_decode_plus_batch = node_plus["py_decode_batch"]
    ref_encode = py_encode + node["encode_s"] / n
    ref_decode = py_decode + node["decode_s"] / n
    rows = [
        ("encode / chunk (HF-default vocab)", ref_encode, ours["BM_CompareEncode"]),
        ("decode / chunk (HF-default vocab)", ref_decode, ours["BM_CompareDecode"]),
        ("encode / chunk (FAST vocab 1024)", py_encode + node_fast["encode_s"] / n, ours_fast["BM_CompareEncode"]),
        ("decode / chunk (FAST vocab 1024)", py_decode + node_fast["decode_s"] / n, ours_fast["BM_CompareDecode"]),
        ("encode / chunk (FAST+ layout, HF vocab)", py_encode + node_plus["encode_s"] / n, ours_plus["BM_CompareEncode"]),
        ("decode / chunk (FAST+ layout, HF vocab)", py_decode_plus + node_plus["decode_s"] / n, ours_plus["BM_CompareDecode"]),
        ("encode / chunk, batched (HF-default)", node["py_encode_batch"] + node["encode_batch_s"] / n,
         ours["BM_CompareEncodeBatch"]),
        ("decode / chunk, batched (HF-default)", node["py_decode_batch"] + node["decode_batch_s"] / n,
         ours["BM_CompareDecodeBatch"]),
        ("encode / chunk, batched (FAST 1024)", node["py_encode_batch"] + node_fast["encode_batch_s"] / n,
         ours_fast["BM_CompareEncodeBatch"]),
        ("decode / chunk, batched (FAST 1024)", node["py_decode_batch"] + node_fast["decode_batch_s"] / n,
         ours_fast["BM_CompareDecodeBatch"]),
        ("encode / chunk, batched (FAST+ layout)", node["py_encode_batch"] + node_plus["encode_batch_s"] / n,
         ours_plus["BM_CompareEncodeBatch"]),
        ("decode / chunk, batched (FAST+ layout)", py_decode_plus_batch + node_plus["decode_batch_s"] / n,
         ours_plus["BM_CompareDecodeBatch"]),
        (f"train ({args.train_chunks} chunks, HF defaults)", train_s, ours["BM_CompareTrainDefaults"]),
        (f"lrft fit ({args.train_chunks} chunks, FAST options) vs HF train", train_s, fit["BM_CompareFit"]),
    ]
    print(f"H={h} D={d}  (reference encode: numpy/scipy {py_encode * 1e6:.1f} us + tokenizers "
          f"{node['encode_s'] / n * 1e6:.1f} us; decode: tokenizers {node['decode_s'] / n * 1e6:.1f} us + "
          f"numpy/scipy {py_decode * 1e6:.1f} us)")
    for name, ref, lrft in rows:
        print(f"  {name:40s} reference {fmt(ref):>10s}   lrft {fmt(lrft):>10s}   ratio {ref / lrft:8.1f}x")


def fmt(seconds):
    if seconds >= 1e-1:
        return f"{seconds:.3f} s"
    if seconds >= 1e-4:
        return f"{seconds * 1e3:.3f} ms"
    return f"{seconds * 1e6:.3f} us"


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bench", required=True, help="lrft_tokenizer_benchmarks (bench preset)")
    parser.add_argument("--node-modules", required=True, help="node_modules holding the npm package tokenizers")
    parser.add_argument("--chunks", type=int, default=2000, help="chunks timed for encode and decode")
    parser.add_argument("--train-chunks", type=int, default=10000, help="chunks in the training corpus")
    parser.add_argument("--shapes", default="10x7,50x14", help="comma-separated HxD shapes")
    parser.add_argument("--cpu-time", action="store_true", help="CPU time on both sides rather than wall time (for a loaded machine); the batched rows stay wall time")
    parser.add_argument("--repeat", type=int, default=3, help="timed passes per measurement on both sides; the fastest counts")
    parser.add_argument("--rounds", type=int, default=3, help="turns the two sides take at encode and decode; the fastest counts")
    args = parser.parse_args()
    global CPU, REPEAT, ROUNDS
    CPU = args.cpu_time
    REPEAT = max(1, args.repeat)
    ROUNDS = max(1, args.rounds)
    rng = np.random.default_rng(0)
    for shape in args.shapes.split(","):
        h, d = (int(v) for v in shape.split("x"))
        run_shape(args, h, d, args.chunks, rng)


if __name__ == "__main__":
    sys.exit(main())
