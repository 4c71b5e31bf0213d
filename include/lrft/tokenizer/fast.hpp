#pragma once
/// \file
/// FastTokenizer: the FAST action tokenizer (Pertsch et al. 2025), token for token the
/// Python UniversalActionProcessor of physical-intelligence/fast (processing_action_tokenizer.py)
/// running on Hugging Face tokenizers.
///
///     encode:  X = DCT-II_ortho(chunk) along time; q = rint(X * scale); c = max(q - min_token, 0)
///              flattened frequency-major; ids = BPE.encode(chr(c_0) chr(c_1) ...)
///     decode:  text = BPE.decode(ids); q_i = ord(text_i) + min_token; X = reshape(q, H, D) /
///     scale;
///              chunk = DCT-III_ortho(X)
///     fit:     min_token / max_token = min / max of rint(DCT(chunk) * scale) over all chunks;
///              BPE trained with BpeTrainer(vocab_size, min_frequency 2,
///              initial_alphabet chr(0..max_token - min_token), max_token_length 10000)
///              on one string per chunk.
///
/// Decoding comes in four modes (DecodeOptions::mode): strict (lrft's default, every deviation
/// is an error), reference (exactly the Python outputs), pad_or_truncate (LeRobot's relaxed
/// decoding) and prefix_rows (early stopping). Everything const is thread-safe when each thread
/// passes its own Scratch; decode_into allocates nothing once its Scratch and output are warm.

#include "lrft/core/errors.hpp"
#include "lrft/core/parallel.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/tokenizer/bpe.hpp"
#include "lrft/tokenizer/bpe_trainer.hpp"
#include "lrft/tokenizer/dct.hpp"
#include "lrft/tokenizer/hf_io.hpp"
#include "lrft/tokenizer/quantize.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <optional>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace lrft::tokenizer {

/// Which characters seed the BPE alphabet when fitting.
enum class InitialAlphabet {
  range,  ///< chr(0) .. chr(max_token - min_token), as the reference does.
  none,   ///< Only the characters of the training strings.
};

/// Options of FastTokenizer::fit, defaulting to UniversalActionProcessor.fit's.
struct FastFitOptions {
  std::size_t vocab_size = 1024;                              ///< BPE vocabulary size.
  std::vector<double> scale = {10.0};                         ///< One scale, or one per dimension.
  std::uint64_t min_frequency = 2;                            ///< Merges need at least this count.
  InitialAlphabet initial_alphabet = InitialAlphabet::range;  ///< The BPE's seed alphabet.
  std::optional<std::size_t> max_token_length = 10000;        ///< Longest token, in characters.
  /// Coefficients added below the smallest and above the largest of the fitting data (0, the
  /// reference's choice): min_token moves down by the margin and the initial alphabet covers
  /// the wider range, so chunks whose coefficients exceed the fitting data's by up to the
  /// margin still encode and decode exactly. Needs InitialAlphabet::range.
  std::int64_t alphabet_margin = 0;
  int threads = 0;  ///< Workers for the DCT pass (0: all).
};

/// How decode treats ids that are not exactly one valid H x D chunk.
enum class DecodeMode {
  /// Every deviation is an error: an id outside the vocabulary, invalid UTF-8, a coefficient
  /// outside [min_token, max_token], a count other than H * D, a non-finite result.
  strict,
  /// The Python reference: ids >= vocab_size are skipped (Hugging Face's decode drops them),
  /// invalid UTF-8 becomes U+FFFD (65533) and decodes as the coefficient 65533 + min_token, no
  /// alphabet check, and clean_up_tokenization_spaces is honoured. Where Python prints an error
  /// and returns zeros (a count other than H * D, an empty or negative id), `out` is set to the
  /// all-zero chunk and the Result fails with the reason, so the output equals Python's either way.
  reference,
  /// As strict, but a wrong count is repaired: missing coefficients are zero, extra ones dropped
  /// (LeRobot's relaxed decoding).
  pad_or_truncate,
  /// As strict, but a count of k * D with 1 <= k <= H decodes the first k frequency rows and
  /// leaves the higher frequencies zero (decoding a generation stopped early); other counts fail.
  prefix_rows,
};

/// Options of FastTokenizer::decode and check.
struct DecodeOptions {
  DecodeMode mode = DecodeMode::strict;  ///< See DecodeMode.
};

/// The FAST action tokenizer: DCT + quantization + byte-level BPE.
class FastTokenizer {
 public:
  /// Reusable per-thread buffers; default-constructible, grown on first use and then reused.
  struct Scratch {
    std::string
        text;  ///< Unused (encode hands the code points to the BPE); kept for compatibility.
    std::string bytes;            ///< The BPE decoder's bytes.
    std::vector<char32_t> codes;  ///< Shifted coefficients.
    core::TokenIds ids;           ///< Ids kept by the reference mode.
    core::ActionChunk coeff;      ///< DCT coefficients.
    BpeTokenizer::Scratch bpe;    ///< The BPE encoder's buffers.
  };

  /// A tokenizer from its parts. `max_token` absent: derived from the vocabulary (see
  /// derive_max_token). Throws InvalidArgument on an empty or non-finite scale, or a per-dimension
  /// scale whose size disagrees with a known action_dim.
  FastTokenizer(BpeTokenizer bpe, ProcessorConfig config, TokenizerConfig tokenizer_config = {})
      : bpe_(std::move(bpe)), config_(std::move(config)), tokenizer_config_(tokenizer_config) {
    if (config_.scale.empty()) throw core::InvalidArgument("FastTokenizer: scale is empty");
    check_scale(config_.scale, static_cast<core::Index>(config_.scale.size()));
    if (config_.scale.size() > 1 && config_.action_dim &&
        static_cast<core::Index>(config_.scale.size()) != *config_.action_dim) {
      throw core::InvalidArgument("FastTokenizer: " + std::to_string(config_.scale.size()) +
                                  " scales for action_dim " + std::to_string(*config_.action_dim));
    }
    if (!config_.max_token) config_.max_token = derive_max_token(bpe_, config_.min_token);
    alphabet_top_ = config_.max_token ? *config_.max_token - config_.min_token : kMaxCodePoint;
    index_token_codes();
  }

  /// The alphabet's upper bound when processor_config.json does not state it (FAST+'s does
  /// not): min_token + m, where chr(0) .. chr(m) is the longest run of single-character tokens
  /// from U+0000 in the vocabulary. The reference trains with the initial alphabet chr(0) ..
  /// chr(max_token - min_token), so m is at least that; it can be larger only when the alphabet
  /// ends inside U+0100..U+0142, where byte-level characters continue the run (up to U+0143).
  /// std::nullopt when chr(0) is not a token (no alphabet bound beyond Unicode's).
  [[nodiscard]] static std::optional<std::int64_t> derive_max_token(const BpeTokenizer& bpe,
                                                                    std::int64_t min_token) {
    std::string text;
    std::int64_t top = -1;
    for (std::int64_t c = 0; c <= kMaxCodePoint; ++c) {
      if (!is_scalar_value(c)) break;
      text.clear();
      append_utf8(static_cast<char32_t>(c), text);
      if (!bpe.token_to_id(text)) break;
      top = c;
    }
    if (top < 0) return std::nullopt;
    return min_token + top;
  }

  /// Loads a directory in the Hugging Face layout (hf_io.hpp); throws FileError.
  [[nodiscard]] static FastTokenizer load(const std::filesystem::path& hf_directory) {
    return from_hf_directory(read_hf_directory(hf_directory), hf_directory);
  }

  /// The tokenizer of a directory already read (read_hf_directory) or parsed from its files'
  /// texts (parse_hf_directory); a processor config that does not fit the vocabulary throws
  /// FileError naming `hf_directory`'s processor_config.json.
  [[nodiscard]] static FastTokenizer from_hf_directory(HfDirectory dir,
                                                       const std::filesystem::path& hf_directory) {
    try {
      return FastTokenizer(std::move(dir.tokenizer), std::move(dir.processor),
                           dir.tokenizer_config);
    } catch (const core::InvalidArgument& e) {
      throw core::FileError((hf_directory / "processor_config.json").string(), "scale", e.what());
    }
  }

  /// Saves to a directory in the Hugging Face layout, loadable by AutoProcessor (for a scalar
  /// scale) and by Hugging Face tokenizers (tokenizer.json).
  void save(const std::filesystem::path& hf_directory) const {
    ProcessorConfig out = config_;
    out.max_token.reset();  // the Python processor takes no max_token argument
    write_hf_directory(hf_directory, out, tokenizer_config_, bpe_);
  }

  /// Fits a tokenizer to chunks as UniversalActionProcessor.fit does (see the file comment).
  /// Throws InvalidArgument when chunks is empty, shapes differ or are empty, a value is not
  /// finite, the scale does not fit D, the coefficient range (with the margin) exceeds
  /// vocab_size, the alphabet would reach the surrogates, or alphabet_margin is negative or
  /// given without the range alphabet.
  [[nodiscard]] static FastTokenizer fit(std::span<const core::ActionChunk> chunks,
                                         const FastFitOptions& options = {}) {
    if (chunks.empty()) throw core::InvalidArgument("FastTokenizer::fit: no chunks");
    const core::Index h = chunks.front().rows();
    const core::Index d = chunks.front().cols();
    if (h <= 0 || d <= 0)
      throw core::InvalidArgument("FastTokenizer::fit: chunks of shape " + shape_text(h, d));
    check_scale(options.scale, d);
    if (options.alphabet_margin < 0) {
      throw core::InvalidArgument("FastTokenizer::fit: alphabet_margin " +
                                  std::to_string(options.alphabet_margin) + " is negative");
    }
    if (options.alphabet_margin > 0 && options.initial_alphabet != InitialAlphabet::range) {
      throw core::InvalidArgument(
          "FastTokenizer::fit: alphabet_margin needs the range initial alphabet (the margin's "
          "characters "
          "would not be in the vocabulary)");
    }
    std::vector<core::Chunk<double>> quantized(chunks.size());
    core::parallel_for(
        static_cast<core::Index>(chunks.size()),
        [&](core::Index i, int) {
          const auto& chunk = chunks[static_cast<std::size_t>(i)];
          if (chunk.rows() != h || chunk.cols() != d) {
            throw core::InvalidArgument("FastTokenizer::fit: chunk " + std::to_string(i) +
                                        " has shape " + shape_text(chunk.rows(), chunk.cols()) +
                                        ", chunk 0 " + shape_text(h, d));
          }
          if (!chunk.allFinite()) {
            throw core::InvalidArgument("FastTokenizer::fit: chunk " + std::to_string(i) +
                                        " has a non-finite value");
          }
          core::Chunk<double> coeff(h, d);
          dct_ortho<double>(chunk, coeff);
          auto& q = quantized[static_cast<std::size_t>(i)];
          q.resize(h, d);
          scale_and_round<double>(coeff, options.scale, q);
        },
        options.threads);
    double lo = quantized.front()(0, 0);
    double hi = lo;
    for (const auto& q : quantized) {
      lo = std::min(lo, q.minCoeff());
      hi = std::max(hi, q.maxCoeff());
    }
    lo -= static_cast<double>(options.alphabet_margin);
    hi += static_cast<double>(options.alphabet_margin);
    if (hi - lo > static_cast<double>(options.vocab_size)) {
      throw core::InvalidArgument(
          "FastTokenizer::fit: vocab_size " + std::to_string(options.vocab_size) +
          " is too small for the range of coefficients " + std::to_string(hi - lo) +
          " (raise vocab_size or lower the scale)");
    }
    const auto min_token = static_cast<std::int64_t>(lo);
    const auto span = static_cast<std::int64_t>(hi - lo);
    if (span >= 0xD800) {
      throw core::InvalidArgument("FastTokenizer::fit: an alphabet of " + std::to_string(span + 1) +
                                  " coefficients would reach the surrogate code points");
    }
    std::vector<std::string> texts(chunks.size());
    std::vector<char32_t> codes;
    for (std::size_t i = 0; i < quantized.size(); ++i) {
      const auto r = to_code_points(quantized[i], min_token, codes);
      LRFT_ASSERT(r.has_value(), "fit: coefficients inside the alphabet are scalar values");
      code_points_to_utf8(codes, texts[i]);
    }
    BpeTrainerOptions trainer;
    trainer.vocab_size = options.vocab_size;
    trainer.min_frequency = options.min_frequency;
    trainer.max_token_length = options.max_token_length;
    if (options.initial_alphabet == InitialAlphabet::range) {
      trainer.initial_alphabet.reserve(static_cast<std::size_t>(span + 1));
      for (std::int64_t c = 0; c <= span; ++c)
        trainer.initial_alphabet.push_back(static_cast<char32_t>(c));
    }
    BpeTokenizer bpe = train_bpe(texts, trainer);
    ProcessorConfig config;
    config.scale = options.scale;
    config.min_token = min_token;
    config.vocab_size = options.vocab_size;
    config.time_horizon = h;
    config.action_dim = d;
    return FastTokenizer(std::move(bpe), std::move(config));
  }

  /// time_horizon x action_dim of processor_config ({0, 0} for what it leaves null).
  [[nodiscard]] core::ChunkShape shape() const noexcept {
    return {config_.time_horizon.value_or(0), config_.action_dim.value_or(0)};
  }
  /// The number of BPE token ids (valid ids are 0 .. vocab_size() - 1).
  [[nodiscard]] std::size_t vocab_size() const noexcept { return bpe_.vocab_size(); }
  /// The scale: one value, or one per dimension.
  [[nodiscard]] const std::vector<double>& scale() const noexcept { return config_.scale; }
  /// The smallest coefficient of the alphabet (the reference's min_token).
  [[nodiscard]] std::int64_t min_token() const noexcept { return config_.min_token; }
  /// The largest coefficient of the alphabet (see derive_max_token), if bounded.
  [[nodiscard]] std::optional<std::int64_t> max_token() const noexcept { return config_.max_token; }
  /// The processor configuration (processor_config.json).
  [[nodiscard]] const ProcessorConfig& config() const noexcept { return config_; }
  /// The BPE tokenizer (tokenizer.json).
  [[nodiscard]] const BpeTokenizer& bpe() const noexcept { return bpe_; }

  /// Encodes an H x D chunk into `out` (cleared first), token for token as the reference.
  /// Fails with empty_input (H or D of 0), shape_mismatch (a per-dimension scale of another
  /// size than D), non_finite (a NaN or infinite action) and not_scalar_value (a coefficient
  /// whose shifted value is a surrogate or above U+10FFFF). Coefficients above max_token are
  /// encoded as the reference encodes them (their bytes may be missing from the vocabulary, in
  /// which case Hugging Face, and so lrft, drops them).
  core::Result<void> encode_into(const core::ChunkRef<double>& chunk, core::TokenIds& out,
                                 Scratch& scratch) const {
    out.clear();
    if (chunk.rows() <= 0 || chunk.cols() <= 0) {
      return core::fail(core::Errc::empty_input,
                        "chunk of shape " + shape_text(chunk.rows(), chunk.cols()));
    }
    if (config_.scale.size() != 1 &&
        static_cast<core::Index>(config_.scale.size()) != chunk.cols()) {
      return core::fail(core::Errc::shape_mismatch, "chunk has " + std::to_string(chunk.cols()) +
                                                        " dimensions, the scale " +
                                                        std::to_string(config_.scale.size()));
    }
    if (!all_finite(chunk)) {  // in SIMD packets; the first bad value is looked for only then
      for (core::Index d = 0; d < chunk.cols(); ++d) {
        for (core::Index t = 0; t < chunk.rows(); ++t) {
          if (!std::isfinite(chunk(t, d))) {
            return core::fail(core::Errc::non_finite, "action at step " + std::to_string(t) +
                                                          ", dimension " + std::to_string(d) +
                                                          " is not finite");
          }
        }
      }
    }
    if (scratch.coeff.rows() != chunk.rows() || scratch.coeff.cols() != chunk.cols()) {
      scratch.coeff.resize(chunk.rows(), chunk.cols());
    }
    dct_ortho<double>(chunk, scratch.coeff);
    // In one pass where it can (every code point below the surrogates); else in two, which
    // name the first bad coefficient.
    if (!detail::quantize_to_code_points(scratch.coeff, config_.scale, config_.min_token,
                                         scratch.codes)) {
      scale_and_round<double>(scratch.coeff, config_.scale,
                              scratch.coeff);  // in place: element by element
      if (auto r = to_code_points(scratch.coeff, config_.min_token, scratch.codes); !r) return r;
    }
    bpe_.encode_code_points(scratch.codes, out, scratch.bpe);  // = bpe_.encode(UTF-8 of the codes)
    return core::ok();
  }

  /// encode_into with fresh buffers.
  [[nodiscard]] core::Result<core::TokenIds> encode(const core::ChunkRef<double>& chunk) const {
    Scratch scratch;
    core::TokenIds ids;
    if (auto r = encode_into(chunk, ids, scratch); !r) return core::Failure{r.error()};
    return ids;
  }

  /// Decodes ids into an H x D chunk `out` (resized only when its shape differs), per
  /// options.mode (see DecodeMode). Throws InvalidArgument when `shape` is not positive or a
  /// per-dimension scale has another size than shape.dim. On failure `out` holds zeros.
  core::Result<void> decode_into(core::TokenSpan ids, core::ChunkShape shape,
                                 core::ActionChunk& out, Scratch& scratch,
                                 const DecodeOptions& options = {}) const {
    return decode_into(ids, shape, out, scratch, options, nullptr);
  }

  /// decode_into that also reports the count of coefficients the ids held (see decode_chunk).
  core::Result<void> decode_into(core::TokenSpan ids, core::ChunkShape shape,
                                 core::ActionChunk& out, Scratch& scratch,
                                 const DecodeOptions& options,
                                 std::int64_t* coefficient_count) const {
    check_shape(shape);
    if (out.rows() != shape.horizon || out.cols() != shape.dim)
      out.resize(shape.horizon, shape.dim);
    auto r = coefficients(ids, shape, scratch, options, coefficient_count);
    if (!r) {
      out.setZero();
      return r;
    }
    idct_ortho<double>(scratch.coeff, out);
    if (!all_finite(out)) {
      out.setZero();
      return core::fail(core::Errc::non_finite, "the decoded chunk is not finite");
    }
    return core::ok();
  }

  /// decode_into for a reader that states what it needs (the process reward): `request` maps to
  /// DecodeMode::strict (strict UTF-8, exact count), pad_or_truncate (strict UTF-8, repaired
  /// count) or reference (lenient UTF-8, exact count). When `coefficients` is given it receives
  /// the number of coefficients the ids held before any repair, or -1 when the ids did not get
  /// that far (an empty sequence, an id outside the vocabulary, invalid UTF-8). Throws
  /// InvalidArgument for lenient UTF-8 with a repaired count (no such mode) and as decode_into.
  core::Result<void> decode_chunk(core::TokenSpan ids, core::ChunkShape shape,
                                  core::ActionChunk& out, Scratch& scratch,
                                  const core::ChunkDecodeRequest& request,
                                  std::int64_t* coefficients = nullptr) const {
    if (!request.strict_utf8 && request.repair_count) {
      throw core::InvalidArgument(
          "FastTokenizer::decode_chunk: lenient UTF-8 with a repaired count is not a decode mode");
    }
    DecodeOptions options;
    options.mode = !request.strict_utf8   ? DecodeMode::reference
                   : request.repair_count ? DecodeMode::pad_or_truncate
                                          : DecodeMode::strict;
    return decode_into(ids, shape, out, scratch, options, coefficients);
  }

  /// decode_into with fresh buffers.
  [[nodiscard]] core::Result<core::ActionChunk> decode(core::TokenSpan ids, core::ChunkShape shape,
                                                       const DecodeOptions& options = {}) const {
    Scratch scratch;
    core::ActionChunk out;
    if (auto r = decode_into(ids, shape, out, scratch, options); !r)
      return core::Failure{r.error()};
    return out;
  }

  /// The format check: ok() when ids decode to a valid chunk of `shape` under options.mode,
  /// else the first reason (empty_input, id_out_of_range, invalid_utf8, out_of_alphabet,
  /// wrong_count, non_finite) with a message. Allocates nothing once `scratch` is warm.
  core::Result<void> check(core::TokenSpan ids, core::ChunkShape shape, Scratch& scratch,
                           const DecodeOptions& options = {}) const {
    check_shape(shape);
    auto r = coefficients(ids, shape, scratch, options);
    if (!r) return r;
    if (!all_finite(scratch.coeff))
      return core::fail(core::Errc::non_finite, "a coefficient divided by the scale is not finite");
    return core::ok();
  }

  /// Encodes many chunks in parallel (threads: 0 = all cores); one Result per chunk.
  [[nodiscard]] std::vector<core::Result<core::TokenIds>> encode_batch(
      std::span<const core::ActionChunk> chunks, int threads = 0) const {
    std::vector<core::Result<core::TokenIds>> results(chunks.size(), core::TokenIds{});
    const int workers = threads > 0 ? threads : core::default_thread_count();
    std::vector<Scratch> scratch(static_cast<std::size_t>(workers));
    core::parallel_for(
        static_cast<core::Index>(chunks.size()),
        [&](core::Index i, int worker) {
          core::TokenIds ids;
          auto r = encode_into(chunks[static_cast<std::size_t>(i)], ids,
                               scratch[static_cast<std::size_t>(worker)]);
          results[static_cast<std::size_t>(i)] =
              r ? core::Result<core::TokenIds>(std::move(ids))
                : core::Result<core::TokenIds>(core::Failure{r.error()});
        },
        workers);
    return results;
  }

  /// Decodes many id sequences, all of one shape, in parallel; one Result per sequence.
  [[nodiscard]] std::vector<core::Result<core::ActionChunk>> decode_batch(
      std::span<const core::TokenIds> ids, core::ChunkShape shape,
      const DecodeOptions& options = {}, int threads = 0) const {
    check_shape(shape);
    std::vector<core::Result<core::ActionChunk>> results(ids.size(), core::ActionChunk{});
    const int workers = threads > 0 ? threads : core::default_thread_count();
    std::vector<Scratch> scratch(static_cast<std::size_t>(workers));
    core::parallel_for(
        static_cast<core::Index>(ids.size()),
        [&](core::Index i, int worker) {
          core::ActionChunk out;
          auto r = decode_into(ids[static_cast<std::size_t>(i)], shape, out,
                               scratch[static_cast<std::size_t>(worker)], options);
          results[static_cast<std::size_t>(i)] =
              r ? core::Result<core::ActionChunk>(std::move(out))
                : core::Result<core::ActionChunk>(core::Failure{r.error()});
        },
        workers);
    return results;
  }

 private:
  /// Whether every value is finite, as allFinite(): x - x is 0 exactly for finite x and NaN
  /// otherwise, and the differences are summed in SIMD packets (allFinite tests one by one).
  template <typename Derived>
  static bool all_finite(const Eigen::MatrixBase<Derived>& m) {
    return (m.array() - m.array()).sum() == 0.0;
  }

  static std::string shape_text(core::Index h, core::Index d) {
    return std::to_string(h) + " x " + std::to_string(d);
  }

  void check_shape(core::ChunkShape shape) const {
    if (!shape.valid())
      throw core::InvalidArgument("FastTokenizer: shape " + shape_text(shape.horizon, shape.dim) +
                                  " must be positive");
    if (config_.scale.size() != 1 && static_cast<core::Index>(config_.scale.size()) != shape.dim) {
      throw core::InvalidArgument("FastTokenizer: shape has " + std::to_string(shape.dim) +
                                  " dimensions, the scale " + std::to_string(config_.scale.size()));
    }
  }

  /// transformers' clean_up_tokenization: the ten replacements applied in order, each left to
  /// right over the code points.
  static void clean_up_tokenization(std::vector<char32_t>& codes) {
    static constexpr std::pair<std::u32string_view, std::u32string_view> kRules[] = {
        {U" .", U"."},     {U" ?", U"?"},   {U" !", U"!"},   {U" ,", U","},     {U" ' ", U"'"},
        {U" n't", U"n't"}, {U" 'm", U"'m"}, {U" 's", U"'s"}, {U" 've", U"'ve"}, {U" 're", U"'re"}};
    for (const auto& [from, to] : kRules) {
      std::size_t write = 0;
      std::size_t read = 0;
      while (read < codes.size()) {
        if (read + from.size() <= codes.size() &&
            std::equal(from.begin(), from.end(),
                       codes.begin() + static_cast<std::ptrdiff_t>(read))) {
          for (char32_t c : to) codes[write++] = c;
          read += from.size();
        } else {
          codes[write++] = codes[read++];
        }
      }
      codes.resize(write);
    }
  }

  /// Fills scratch.coeff (H x D, divided by the scale) from ids per the decode mode.
  /// When `count_out` is given it receives the number of decoded code points (before any
  /// repair), or -1 when decoding stopped before they were known.
  core::Result<void> coefficients(core::TokenSpan ids, core::ChunkShape shape, Scratch& scratch,
                                  const DecodeOptions& options,
                                  std::int64_t* count_out = nullptr) const {
    if (count_out != nullptr) *count_out = -1;
    const bool reference = options.mode == DecodeMode::reference;
    if (ids.empty()) return core::fail(core::Errc::empty_input, "no token ids");
    const auto vocab = static_cast<std::int64_t>(bpe_.vocab_size());
    core::TokenSpan kept = ids;
    for (std::size_t i = 0; i < ids.size(); ++i) {
      if (ids[i] < 0 || (!reference && ids[i] >= vocab)) {
        return core::fail(core::Errc::id_out_of_range, "token id " + std::to_string(ids[i]) +
                                                           " at position " + std::to_string(i) +
                                                           " is outside the vocabulary of " +
                                                           std::to_string(vocab));
      }
    }
    if (reference) {
      scratch.ids.clear();
      for (const core::TokenId id : ids) {
        if (id < vocab) scratch.ids.push_back(id);
      }
      kept = scratch.ids;
    }
    if (!codes_of_tokens(kept, scratch.codes)) {
      if (auto r = bpe_.decode_bytes(kept, scratch.bytes); !r) return r;
      if (auto r = decode_utf8(scratch.bytes, reference ? Utf8Errors::replace : Utf8Errors::reject,
                               scratch.codes);
          !r) {
        return r;
      }
    }
    if (reference && tokenizer_config_.clean_up_tokenization_spaces)
      clean_up_tokenization(scratch.codes);
    if (count_out != nullptr) *count_out = static_cast<std::int64_t>(scratch.codes.size());
    const auto want = static_cast<std::size_t>(shape.size());
    const auto dim = static_cast<std::size_t>(shape.dim);
    std::size_t count = scratch.codes.size();
    if (count != want) {
      const bool prefix_ok =
          options.mode == DecodeMode::prefix_rows && count > 0 && count < want && count % dim == 0;
      if (options.mode == DecodeMode::pad_or_truncate) {
        count = std::min(count, want);
      } else if (!prefix_ok) {
        return core::fail(core::Errc::wrong_count,
                          "decoded " + std::to_string(scratch.codes.size()) +
                              " coefficients, expected " + std::to_string(want) + " (" +
                              shape_text(shape.horizon, shape.dim) + ")");
      }
    }
    // The largest code first (a loop the compiler vectorizes); the first one outside the
    // alphabet is looked for only when there is one.
    const char32_t* all_codes = scratch.codes.data();
    char32_t largest = 0;
    for (std::size_t i = 0; i < count; ++i) largest = std::max(largest, all_codes[i]);
    if (!reference && static_cast<std::int64_t>(largest) > alphabet_top_) {
      for (std::size_t i = 0; i < count; ++i) {
        if (static_cast<std::int64_t>(scratch.codes[i]) > alphabet_top_) {
          return core::fail(
              core::Errc::out_of_alphabet,
              "coefficient " +
                  std::to_string(static_cast<std::int64_t>(scratch.codes[i]) + config_.min_token) +
                  " at position " + std::to_string(i) + " is outside the alphabet [" +
                  std::to_string(config_.min_token) + ", " +
                  std::to_string(config_.min_token + alphabet_top_) + "]");
        }
      }
    }
    auto& coeff = scratch.coeff;
    if (coeff.rows() != shape.horizon || coeff.cols() != shape.dim)
      coeff.resize(shape.horizon, shape.dim);
    // coeff(k, d) = (c_{k*D+d} + min_token) / scale_d, the codes past `count` 0.
    detail::dequantize_codes(scratch.codes.data(), count, config_.min_token, config_.scale, coeff);
    return core::ok();
  }

  /// Precomputes each token's decoded code points when its decoded bytes are valid UTF-8 on
  /// their own: ids made only of such tokens decode by concatenating them (valid pieces
  /// concatenate to valid UTF-8 and decode piece by piece), without the bytes.
  void index_token_codes() {
    token_codes_.clear();
    token_code_offsets_.assign(1, 0);
    token_whole_.assign(bpe_.vocab_size(), 0);
    std::string bytes;
    std::vector<char32_t> codes;
    for (std::size_t i = 0; i < bpe_.vocab_size(); ++i) {
      const core::TokenId id = static_cast<core::TokenId>(i);
      if (bpe_.decode_bytes(core::TokenSpan(&id, 1), bytes) &&
          decode_utf8(bytes, Utf8Errors::reject, codes)) {
        token_whole_[i] = 1;
        token_codes_.insert(token_codes_.end(), codes.begin(), codes.end());
      }
      token_code_offsets_.push_back(static_cast<std::uint32_t>(token_codes_.size()));
    }
    token_codes_.resize(token_codes_.size() + kCopyBlock, 0);  // room for the last block copy
  }

  /// The code points of `ids` (all in the vocabulary) into `codes` when every token decodes
  /// on its own (see index_token_codes); false (codes unspecified) otherwise.
  bool codes_of_tokens(core::TokenSpan ids, std::vector<char32_t>& codes) const {
    std::size_t total = 0;
    for (const core::TokenId id : ids) {
      const auto i = static_cast<std::size_t>(id);
      if (token_whole_[i] == 0) return false;
      total += token_code_offsets_[i + 1] - token_code_offsets_[i];
    }
    // Tokens of up to kCopyBlock code points are copied as one fixed-size block (the table and
    // `codes` have room for the overhang, which the next token or the final resize discards).
    codes.resize(total + kCopyBlock);
    char32_t* out = codes.data();
    for (const core::TokenId id : ids) {
      const auto i = static_cast<std::size_t>(id);
      const std::uint32_t begin = token_code_offsets_[i];
      const std::uint32_t len = token_code_offsets_[i + 1] - begin;
      if (len <= kCopyBlock) {
        std::memcpy(out, token_codes_.data() + begin, kCopyBlock * sizeof(char32_t));
      } else {
        std::memcpy(out, token_codes_.data() + begin, len * sizeof(char32_t));
      }
      out += len;
    }
    codes.resize(total);
    return true;
  }

  BpeTokenizer bpe_;
  ProcessorConfig config_;
  TokenizerConfig tokenizer_config_;
  std::int64_t alphabet_top_ = kMaxCodePoint;
  static constexpr std::uint32_t kCopyBlock = 8;  // code points copied per token in one block
  std::vector<char32_t> token_codes_;             // decoded code points of the tokens, concatenated
  std::vector<std::uint32_t>
      token_code_offsets_;                 // token i: token_codes_[offsets[i], offsets[i + 1])
  std::vector<std::uint8_t> token_whole_;  // 1: token i's bytes are valid UTF-8 on their own
};

}  // namespace lrft::tokenizer
