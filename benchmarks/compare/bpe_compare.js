#!/usr/bin/env node
// Times byte-level BPE encode, decode and training with Hugging Face tokenizers (npm) and with
// lrft on the same FAST-like corpus, and prints the ratios.
//
//   NODE_PATH=<build>/reference-node/node_modules node benchmarks/compare/bpe_compare.js \
//       --lrft-bench <build>/bin/lrft_tokenizer_benchmarks [--chunks 10000] [--length 70] [--out FILE]
//
// The corpus: --chunks lines of --length code points around 354 (FAST+'s shifted zero), as
// bpe_benchmark.cpp draws them. Training uses BpeTrainer's defaults on both sides (node's
// train(files) offers no trainer options). Writes one JSON object to --out, or else as the last
// thing on stdout (Hugging Face's trainer prints progress lines to stdout before it).
"use strict";
const { execFileSync } = require("child_process");
const fs = require("fs");
const os = require("os");
const path = require("path");
const { Tokenizer } = require("tokenizers");

const args = process.argv.slice(2);
const opt = (name, fallback) => {
  const i = args.indexOf("--" + name);
  return i >= 0 ? args[i + 1] : fallback;
};
const bench = opt("lrft-bench", null);
const chunks = Number(opt("chunks", "10000"));
const length = Number(opt("length", "70"));
const outFile = opt("out", null);

let seed = 12345;
const random = () => ((seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) / 4294967296);
const lines = [];
for (let i = 0; i < chunks; ++i) {
  let s = "";
  for (let k = 0; k < length; ++k) {
    let cp;
    if (random() < 0.85) {
      let m = 0;
      while (random() > 0.35) ++m;
      cp = 354 + (random() < 0.5 ? m : -m);
    } else {
      cp = Math.floor(random() * 720);
    }
    if (cp === 10) cp = 11;  // one chunk a line
    s += String.fromCodePoint(cp);
  }
  lines.push(s);
}
const dir = fs.mkdtempSync(path.join(os.tmpdir(), "lrft-bpe-compare-"));
const corpus = path.join(dir, "corpus.txt");
fs.writeFileSync(corpus, lines.join("\n") + "\n");
const bl = { type: "ByteLevel", add_prefix_space: false, trim_offsets: true, use_regex: true };
const tok = Tokenizer.fromString(JSON.stringify({
  version: "1.0", truncation: null, padding: null, added_tokens: [], normalizer: null,
  pre_tokenizer: bl, post_processor: null, decoder: bl,
  model: { type: "BPE", dropout: null, unk_token: null, continuing_subword_prefix: null,
           end_of_word_suffix: null, fuse_unk: false, byte_fallback: false, ignore_merges: false,
           vocab: {}, merges: [] } }));

(async () => {
  let t = process.hrtime.bigint();
  tok.train([corpus]);
  const trainMs = Number(process.hrtime.bigint() - t) / 1e6;
  const tokenizerFile = path.join(dir, "tokenizer.json");
  tok.save(tokenizerFile, false);
  const texts = lines.map((l) => l + "\n");
  const ids = [];
  t = process.hrtime.bigint();
  for (const s of texts) ids.push((await tok.encode(s)).getIds());
  const encodeMs = Number(process.hrtime.bigint() - t) / 1e6;
  t = process.hrtime.bigint();
  for (const i of ids) await tok.decode(i, false);
  const decodeMs = Number(process.hrtime.bigint() - t) / 1e6;
  const result = {
    chunks, length,
    hf: { train_ms: trainMs, encode_ms: encodeMs, decode_ms: decodeMs },
  };
  if (bench) {
    const out = execFileSync(bench, ["--benchmark_filter=BM_Corpus", "--benchmark_format=json"], {
      env: { ...process.env, LRFT_BPE_CORPUS: corpus, LRFT_BPE_TOKENIZER: tokenizerFile },
      maxBuffer: 1 << 26,
    }).toString();
    const ms = {};
    for (const b of JSON.parse(out).benchmarks) ms[b.name.split("/")[0]] = b.real_time;
    result.lrft = { train_ms: ms.BM_CorpusTrainDefaults, encode_ms: ms.BM_CorpusEncode, decode_ms: ms.BM_CorpusDecode };
    result.speedup = {
      train: trainMs / result.lrft.train_ms,
      encode: encodeMs / result.lrft.encode_ms,
      decode: decodeMs / result.lrft.decode_ms,
    };
  }
  fs.rmSync(dir, { recursive: true, force: true });
  const text = JSON.stringify(result, null, 2) + "\n";
  if (outFile) fs.writeFileSync(outFile, text);
  else process.stdout.write(text);
})().catch((e) => { console.error(e); process.exit(1); });
