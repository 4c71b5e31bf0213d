// The whole FAST pipeline against its references: scipy/numpy for the DCT and quantization (as
// UniversalActionProcessor computes them), Hugging Face tokenizers (npm `tokenizers`) for the
// BPE, on a tokenizer.json trained by Hugging Face and on one trained by lrft, over thousands
// of chunks of recorded robot actions (robosuite Panda) and random walks, some far outside the
// training range; decode parity includes malformed id lists in the reference mode.
#include <lrft/core/npy.hpp>
#include <lrft/core/rng.hpp>
#include <lrft/tokenizer/fast.hpp>

#include "support/chunks.hpp"
#include "support/paths.hpp"
#include "support/process.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <utility>
#include <vector>

namespace {

using lrft::core::ActionChunk;
using lrft::core::ChunkShape;
using lrft::core::TokenIds;
using lrft::testing_support::FillOrder;
using lrft::testing_support::random_walks;
using lrft::testing_support::run_node;
using lrft::testing_support::run_python;
using lrft::testing_support::TempDir;
using lrft::testing_support::uniform_chunk;
using namespace lrft::tokenizer;
using nlohmann::json;

// UniversalActionProcessor.fit's min/max and __call__'s code points, step by step.
constexpr const char* kQuantizeScript = R"PY(
import json, sys
import numpy as np
from scipy.fft import dct
job = json.load(sys.stdin)
scale = job["scale"]
chunks = [np.array(c, dtype=np.float64) for c in job["chunks"]]
fit = [dct(a, axis=0, norm="ortho").flatten() for a in chunks[: job["fit_count"]]]
max_token = int(np.around(np.concatenate(fit) * scale).max())
min_token = int(np.around(np.concatenate(fit) * scale).min())
codes = []
for a in chunks:
    coeff = np.around(dct(a[None, ...], axis=1, norm="ortho") * scale)[0]
    codes.append([int(v) for v in np.maximum(coeff.flatten() - min_token, 0).astype(int)])
json.dump({"min_token": min_token, "max_token": max_token, "codes": codes}, sys.stdout)
)PY";

// UniversalActionProcessor.decode after the BPE decode: ord() + min_token, reshape, idct.
constexpr const char* kDecodeScript = R"PY(
import json, sys
import numpy as np
from scipy.fft import idct
job = json.load(sys.stdin)
out = []
for item in job["items"]:
    h, d = item["h"], item["d"]
    ok = True
    try:
        coeff = np.array(item["cps"]) + job["min_token"]
        coeff = coeff.reshape(-1, d)
        assert coeff.shape == (h, d)
    except Exception:
        ok = False
        coeff = np.zeros((h, d))
    out.append({"ok": ok, "values": [float(v) for v in idct(coeff / job["scale"], axis=0, norm="ortho").flatten()]})
json.dump(out, sys.stdout)
)PY";

// Trains (optionally) and runs a tokenizer.json in Hugging Face tokenizers: encodes every
// string, derives valid and malformed id lists from the encodings, decodes them all.
constexpr const char* kNodeScript = R"JS(
const fs = require("fs");
const { Tokenizer } = require("tokenizers");
const job = JSON.parse(fs.readFileSync(0, "utf8"));
(async () => {
  let tok;
  if (job.train) {
    const level = { type: "ByteLevel", add_prefix_space: false, trim_offsets: true, use_regex: true };
    tok = Tokenizer.fromString(JSON.stringify({
      version: "1.0", truncation: null, padding: null, added_tokens: [], normalizer: null,
      pre_tokenizer: level, post_processor: null, decoder: level,
      model: { type: "BPE", dropout: null, unk_token: null, continuing_subword_prefix: null,
               end_of_word_suffix: null, fuse_unk: false, byte_fallback: false, ignore_merges: false,
               vocab: {}, merges: [] } }));
    fs.writeFileSync(job.train_file, job.train.join("\n"));
    tok.train([job.train_file]);
    tok.save(job.tokenizer);
  }
  tok = Tokenizer.fromFile(job.tokenizer);
  const vocab = tok.getVocabSize(true);
  let state = 12345;
  const next = (n) => { state = (state * 1103515245 + 12345) % 2147483648; return state % n; };
  const ids = [];
  for (const s of job.strings) ids.push(Array.from((await tok.encode(s)).getIds()));
  const inputs = [];
  for (let i = 0; i < ids.length; ++i) {
    const v = ids[i];
    inputs.push({ item: i, ids: v });
    if (i % 4 !== 0) continue;
    if (v.length > 1) inputs.push({ item: i, ids: v.slice(0, v.length - 1) });
    const swapped = v.slice(); swapped[next(v.length)] = next(vocab); inputs.push({ item: i, ids: swapped });
    inputs.push({ item: i, ids: v.concat([vocab + next(5)]) });
    const rand = []; const n = 1 + next(2 * v.length + 1);
    for (let k = 0; k < n; ++k) rand.push(next(vocab));
    inputs.push({ item: i, ids: rand });
  }
  inputs.push({ item: 0, ids: [] });
  const decoded = [];
  for (const x of inputs) decoded.push(Array.from(await tok.decode(x.ids, false)).map((c) => c.codePointAt(0)));
  process.stdout.write(JSON.stringify({ vocab, ids, inputs, decoded }));
})().catch((e) => { console.error(e); process.exit(1); });
)JS";

struct Corpus {
  std::vector<ActionChunk> chunks;
  std::size_t fit_count = 0;
};

Corpus make_corpus() {
  Corpus corpus;
  const auto actions = lrft::core::read_npy(lrft::testing_support::data_dir() /
                                            "real_actions/robosuite_v1_panda/actions.npy");
  const auto ends = lrft::core::read_npy(lrft::testing_support::data_dir() /
                                         "real_actions/robosuite_v1_panda/episode_ends.npy");
  const std::size_t dim = actions.shape.at(1);
  std::size_t start = 0;
  for (double end_value : ends.data) {
    const auto end = static_cast<std::size_t>(end_value);
    for (std::size_t t = start; t + 10 <= end; t += 3) {
      ActionChunk c(10, static_cast<long>(dim));
      for (std::size_t s = 0; s < 10; ++s) {
        for (std::size_t d = 0; d < dim; ++d)
          c(static_cast<long>(s), static_cast<long>(d)) = actions.data[(t + s) * dim + d];
      }
      corpus.chunks.push_back(c);
    }
    start = end;
  }
  lrft::core::Rng rng(99);
  for (auto& c : random_walks(rng, 600, 10, 7, {.start = 0.8, .step = 0.1}))
    corpus.chunks.push_back(std::move(c));
  corpus.fit_count = corpus.chunks.size();
  for (std::size_t i = 0; i < 300; ++i)
    corpus.chunks.push_back(corpus.chunks[i * 3] * 4.0);  // outside the range
  for (int i = 0; i < 100; ++i)                           // other shapes through the same tokenizer
    corpus.chunks.push_back(uniform_chunk(rng, 4 + i % 3, 2 + i % 5, FillOrder::by_column));
  return corpus;
}

json chunk_json(const ActionChunk& c) {
  json rows = json::array();
  for (long t = 0; t < c.rows(); ++t) {
    json row = json::array();
    for (long d = 0; d < c.cols(); ++d) row.push_back(c(t, d));
    rows.push_back(row);
  }
  return rows;
}

const Corpus& corpus() {
  static const Corpus c = make_corpus();
  return c;
}

// Python's quantization of the corpus (min_token, max_token, code points), computed once.
const json& python_codes() {
  static const json result = [] {
    json job = {{"scale", 10.0}, {"fit_count", corpus().fit_count}, {"chunks", json::array()}};
    for (const auto& c : corpus().chunks) job["chunks"].push_back(chunk_json(c));
    return json::parse(run_python(kQuantizeScript, job.dump()));
  }();
  return result;
}

std::string string_of(const json& codes) {
  std::vector<char32_t> cps;
  for (const auto& c : codes) cps.push_back(static_cast<char32_t>(c.get<std::int64_t>()));
  std::string s;
  code_points_to_utf8(cps, s);
  return s;
}

// Encodes and decodes the corpus with `tok` and with Hugging Face on `tokenizer_json`.
void check_against_hugging_face(const FastTokenizer& tok, const std::string& tokenizer_json) {
  const auto& chunks = corpus().chunks;
  const auto& py = python_codes();
  json job = {{"tokenizer", tokenizer_json}, {"strings", json::array()}};
  for (const auto& codes : py["codes"]) job["strings"].push_back(string_of(codes));
  const json hf = json::parse(run_node(kNodeScript, job.dump()));
  ASSERT_EQ(hf["ids"].size(), chunks.size());

  // Encode: the same ids for every chunk.
  FastTokenizer::Scratch scratch;
  TokenIds ids;
  std::size_t mismatches = 0;
  std::size_t tokens = 0;
  for (std::size_t i = 0; i < chunks.size(); ++i) {
    ASSERT_TRUE(tok.encode_into(chunks[i], ids, scratch));
    const auto expected = hf["ids"][i].get<TokenIds>();
    tokens += expected.size();
    if (ids != expected && ++mismatches <= 5)
      ADD_FAILURE() << "chunk " << i << ": ids differ from Hugging Face's";
  }
  EXPECT_EQ(mismatches, 0U);
  EXPECT_GT(tokens, chunks.size());

  // Decode in the reference mode: exactly Python's outputs on valid and malformed ids.
  const json& inputs = hf["inputs"];
  json decode_job = {{"scale", 10.0}, {"min_token", tok.min_token()}, {"items", json::array()}};
  for (std::size_t k = 0; k < inputs.size(); ++k) {
    const auto& c = chunks[inputs[k]["item"].get<std::size_t>()];
    decode_job["items"].push_back({{"h", c.rows()}, {"d", c.cols()}, {"cps", hf["decoded"][k]}});
  }
  const json expected = json::parse(run_python(kDecodeScript, decode_job.dump()));
  ASSERT_EQ(expected.size(), inputs.size());
  ActionChunk out;
  std::size_t failures = 0;
  std::size_t python_failures = 0;
  for (std::size_t k = 0; k < inputs.size(); ++k) {
    const auto& c = chunks[inputs[k]["item"].get<std::size_t>()];
    const ChunkShape shape{c.rows(), c.cols()};
    const auto in = inputs[k]["ids"].get<TokenIds>();
    const auto r = tok.decode_into(in, shape, out, scratch, DecodeOptions{DecodeMode::reference});
    const bool python_ok = expected[k]["ok"].get<bool>();
    python_failures += python_ok ? 0 : 1;
    if (r.has_value() != python_ok) {
      if (++failures <= 5)
        ADD_FAILURE() << "input " << k << ": lrft " << (r ? "ok" : r.error().message) << ", python "
                      << python_ok;
      continue;
    }
    const auto values = expected[k]["values"].get<std::vector<double>>();
    double worst = 0;
    for (long t = 0; t < shape.horizon; ++t) {
      for (long d = 0; d < shape.dim; ++d) {
        const double want = values[static_cast<std::size_t>(t * shape.dim + d)];
        worst = std::max(worst, std::abs(out(t, d) - want) / std::max(1.0, std::abs(want)));
      }
    }
    if (worst > 1e-12 && ++failures <= 5)
      ADD_FAILURE() << "input " << k << ": decoded values differ by " << worst;
    // Strict decoding agrees wherever it accepts.
    ActionChunk strict;
    if (tok.decode_into(in, shape, strict, scratch)) {
      EXPECT_LE((strict - out).cwiseAbs().maxCoeff(), 0.0) << "input " << k;
    }
  }
  EXPECT_EQ(failures, 0U);
  EXPECT_GT(python_failures, 10U) << "the malformed inputs exercise Python's zero fallback";
  EXPECT_GT(inputs.size(), 3000U);
}

TEST(FastReference, QuantizationMatchesThePythonProcessor) {
  const auto& py = python_codes();
  const auto& chunks = corpus().chunks;
  const auto min_token = py["min_token"].get<std::int64_t>();
  std::vector<char32_t> codes;
  for (std::size_t i = 0; i < chunks.size(); ++i) {
    Eigen::MatrixXd q(chunks[i].rows(), chunks[i].cols());
    scale_and_round<double>(dct_ortho<double>(chunks[i]), std::vector<double>{10.0}, q);
    ASSERT_TRUE(to_code_points(q, min_token, codes));
    std::vector<char32_t> expected;
    for (const auto& c : py["codes"][i])
      expected.push_back(static_cast<char32_t>(c.get<std::int64_t>()));
    ASSERT_EQ(codes, expected) << "chunk " << i;
  }
}

TEST(FastReference, TokenizerTrainedByHuggingFace) {
  TempDir dir;
  const std::string path = (dir / "tokenizer.json").string();
  // Let Hugging Face train first (the node run writes the file), then load it in lrft.
  const auto& py = python_codes();
  json job = {{"tokenizer", path},
              {"strings", json::array()},
              {"train_file", (dir / "train.txt").string()},
              {"train", json::array()}};
  for (std::size_t i = 0; i < corpus().fit_count; ++i)
    job["train"].push_back(string_of(py["codes"][i]));
  (void)run_node(kNodeScript, job.dump());
  ProcessorConfig config;
  config.scale = {10.0};
  config.min_token = py["min_token"].get<std::int64_t>();
  config.vocab_size = 30000;
  const FastTokenizer tok(BpeTokenizer::load(path), config);
  check_against_hugging_face(tok, path);
}

TEST(FastReference, TokenizerTrainedByLrft) {
  TempDir dir;
  const auto& fit_chunks = std::span(corpus().chunks).first(corpus().fit_count);
  const auto tok = FastTokenizer::fit(fit_chunks, FastFitOptions{.vocab_size = 1024});
  EXPECT_EQ(tok.min_token(), python_codes()["min_token"].get<std::int64_t>());
  EXPECT_GE(*tok.max_token(), python_codes()["max_token"].get<std::int64_t>());
  tok.save(dir.path() / "fast");
  const auto loaded = FastTokenizer::load(dir.path() / "fast");
  check_against_hugging_face(loaded, (dir.path() / "fast" / "tokenizer.json").string());
}

}  // namespace
