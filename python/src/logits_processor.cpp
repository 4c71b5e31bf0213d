/// \file
/// lrft.FastLogitsProcessor: the FAST format constraint (tokenizer/format_constraint.hpp) as a
/// Hugging Face logits processor, `(input_ids, scores) -> scores` on numpy arrays.
///
/// As in Hugging Face generation, the first call sees only the prompt: the completion of each
/// row starts where the first call's input_ids end. Every call rebuilds each row's format state
/// from its completion so far (a few table lookups per id), so rows may be reordered between
/// calls (beam search) and finished rows padded with any id: after the eos only the eos stays
/// allowed, so a finished row keeps one finite score.

#include "common.hpp"

#include "lrft/core/errors.hpp"
#include "lrft/core/types.hpp"
#include "lrft/tokenizer/fast.hpp"
#include "lrft/tokenizer/format_constraint.hpp"
#include "lrft/tokenizer/lm_map.hpp"

#include <pybind11/stl.h>

#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace lrft::python {

namespace {

using tokenizer::FastTokenizer;
using tokenizer::FormatConstraint;
using tokenizer::FormatState;
using tokenizer::LmMap;

/// The processor: the constraint's tables, the prompt length and the token limit.
class FastLogitsProcessor {
 public:
  FastLogitsProcessor(const FastTokenizer& tok, core::ChunkShape shape, const LmMap& map,
                      std::optional<core::TokenId> eos, std::optional<std::int64_t> max_new_tokens)
      : constraint_(tok, shape, {.lm_map = map, .eos_id = eos}), max_new_tokens_(max_new_tokens) {
    if (max_new_tokens_) (void)constraint_.start(max_new_tokens_);  // refuses a limit too small
  }

  [[nodiscard]] const FormatConstraint& constraint() const noexcept { return constraint_; }
  [[nodiscard]] std::optional<py::ssize_t> prompt_length() const noexcept { return prompt_length_; }
  void reset() noexcept { prompt_length_.reset(); }

  py::object call(py::handle input_ids, py::handle scores) {
    const py::array ids_any = require_array(input_ids, "input_ids");
    if (ids_any.dtype().kind() != 'i' && ids_any.dtype().kind() != 'u') {
      throw py::type_error("input_ids must hold integer token ids, got dtype " +
                           std::string(py::str(ids_any.dtype())));
    }
    if (ids_any.ndim() != 2) {
      throw py::value_error("input_ids must be batch x sequence, got " +
                            std::to_string(ids_any.ndim()) + " dimension(s)");
    }
    const auto ids =
        py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>::ensure(ids_any);
    if (!ids) throw py::error_already_set();
    py::array s = require_array(scores, "scores");
    if (s.ndim() != 2) {
      throw py::value_error("scores must be batch x vocabulary, got " + std::to_string(s.ndim()) +
                            " dimension(s)");
    }
    if (s.shape(0) != ids.shape(0)) {
      throw py::value_error("scores has " + std::to_string(s.shape(0)) + " rows, input_ids " +
                            std::to_string(ids.shape(0)));
    }
    if (static_cast<std::size_t>(s.shape(1)) < constraint_.min_row_size()) {
      throw py::value_error("scores has " + std::to_string(s.shape(1)) +
                            " columns; the action tokens and eos need " +
                            std::to_string(constraint_.min_row_size()));
    }
    if (!s.writeable()) throw py::value_error("scores is read-only; it is masked in place");
    const py::ssize_t length = ids.shape(1);
    if (!prompt_length_ || length <= *prompt_length_) prompt_length_ = length;  // a new generation
    if (s.dtype().is(py::dtype::of<float>())) {
      mask_rows<float>(ids, s);
    } else if (s.dtype().is(py::dtype::of<double>())) {
      mask_rows<double>(ids, s);
    } else {
      throw py::type_error("scores must have dtype float32 or float64, got " +
                           std::string(py::str(s.dtype())));
    }
    return s;
  }

 private:
  template <typename Scalar>
  void mask_rows(const py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>& ids,
                 py::array& s) {
    if (s.strides(1) != static_cast<py::ssize_t>(sizeof(Scalar))) {
      throw py::value_error(
          "scores must have contiguous rows; pass numpy.ascontiguousarray(scores)");
    }
    const auto ids_view = ids.unchecked<2>();
    auto* base = static_cast<char*>(s.mutable_data());
    const auto width = static_cast<std::size_t>(s.shape(1));
    for (py::ssize_t row = 0; row < ids.shape(0); ++row) {
      FormatState state = constraint_.start(max_new_tokens_);
      for (py::ssize_t j = *prompt_length_; j < ids.shape(1) && !state.ended(); ++j) {
        const std::int64_t id = ids_view(row, j);
        if (id < 0 || id > std::numeric_limits<core::TokenId>::max()) {
          throw py::value_error("FastLogitsProcessor: row " + std::to_string(row) +
                                ", completion token " + std::to_string(j - *prompt_length_) +
                                ": id " + std::to_string(id) + " is not a token id");
        }
        const auto r = constraint_.advance(state, static_cast<core::TokenId>(id));
        if (!r) {
          throw py::value_error("FastLogitsProcessor: row " + std::to_string(row) +
                                ", completion token " + std::to_string(j - *prompt_length_) +
                                " (id " + std::to_string(id) +
                                ") was not allowed: " + r.error().message);
        }
      }
      Scalar* data = reinterpret_cast<Scalar*>(base + row * s.strides(0));
      constraint_.mask_logits(state, std::span<Scalar>(data, width));
    }
  }

  FormatConstraint constraint_;
  std::optional<std::int64_t> max_new_tokens_;
  std::optional<py::ssize_t> prompt_length_;
};

}  // namespace

void bind_logits_processor(py::module_& m) {
  py::class_<FastLogitsProcessor>(
      m, "FastLogitsProcessor",
      "Format-constrained decoding for FAST tokens as a Hugging Face logits processor: "
      "processor(input_ids, scores) sets the scores of every id that cannot lead to a valid "
      "time_horizon x action_dim chunk (or ends the sequence too early) to -inf, in place, and "
      "returns scores. input_ids: batch x sequence integers; scores: batch x vocabulary float32 or "
      "float64 (numpy). The first call sees only the prompt; the completion starts where its "
      "input_ids end (call reset() before reusing the processor for another prompt length). Ids "
      "are "
      "action ids without an lm_map, else LM ids through it; eos_id is the model's end-of-sequence "
      "id (default: the action vocabulary size without an lm_map; required with one). "
      "max_new_tokens keeps the end reachable within that many new tokens, the eos included.")
      .def(py::init([](const FastTokenizer& tok, py::object time_horizon, py::object action_dim,
                       py::object lm_map, py::object eos_id, py::object max_new_tokens) {
             core::ChunkShape shape = tok.shape();
             if (!time_horizon.is_none()) shape.horizon = time_horizon.cast<core::Index>();
             if (!action_dim.is_none()) shape.dim = action_dim.cast<core::Index>();
             if (!shape.valid()) {
               throw py::value_error(
                   "FastLogitsProcessor: time_horizon and action_dim must be positive (the "
                   "tokenizer's processor_config.json gives " +
                   std::to_string(tok.shape().horizon) + " x " + std::to_string(tok.shape().dim) +
                   ")");
             }
             LmMap map;
             if (!lm_map.is_none()) {
               if (!py::isinstance<LmMap>(lm_map)) {
                 throw py::type_error("lm_map must be an lrft.LmMap or None, got " +
                                      type_name(lm_map));
               }
               map = lm_map.cast<LmMap>();
             }
             std::optional<core::TokenId> eos = optional_id(eos_id, "eos_id");
             if (!eos) {
               if (map.kind() != LmMap::Kind::identity) {
                 throw py::value_error(
                     "FastLogitsProcessor: eos_id is required with an lm_map (the LM's "
                     "eos_token_id)");
               }
               eos = static_cast<core::TokenId>(tok.vocab_size());
             }
             std::optional<std::int64_t> limit;
             if (!max_new_tokens.is_none()) limit = max_new_tokens.cast<std::int64_t>();
             try {
               return FastLogitsProcessor(tok, shape, map, eos, limit);
             } catch (const core::InvalidArgument& e) {
               throw py::value_error(e.what());
             }
           }),
           py::arg("tokenizer"), py::kw_only(), py::arg("time_horizon") = py::none(),
           py::arg("action_dim") = py::none(), py::arg("lm_map") = py::none(),
           py::arg("eos_id") = py::none(), py::arg("max_new_tokens") = py::none())
      .def("__call__", &FastLogitsProcessor::call, py::arg("input_ids"), py::arg("scores"),
           "Masks scores in place (batch x vocabulary) given input_ids (batch x sequence); returns "
           "scores.")
      .def("reset", &FastLogitsProcessor::reset,
           "Forgets the prompt length: the next call starts a new generation.")
      .def(
          "allowed",
          [](const FastLogitsProcessor& p, py::handle completion) {
            const core::TokenIds ids = to_ids(completion, "completion");
            FormatState s = p.constraint().start();
            for (std::size_t j = 0; j < ids.size(); ++j) {
              if (auto r = p.constraint().advance(s, ids[j]); !r) {
                throw py::value_error("completion[" + std::to_string(j) +
                                      "] = " + std::to_string(ids[j]) +
                                      " is not allowed: " + r.error().message);
              }
            }
            py::array_t<bool> out(static_cast<py::ssize_t>(p.constraint().min_row_size()));
            auto view = out.mutable_unchecked<1>();
            for (py::ssize_t i = 0; i < out.shape(0); ++i) {
              view(i) = p.constraint().allowed(s, static_cast<core::TokenId>(i));
            }
            return out;
          },
          py::arg("completion"),
          "The ids allowed after `completion` (a list of ids after the prompt), as a bool array "
          "over "
          "ids 0 .. one past the largest id the constraint masks.")
      .def_property_readonly(
          "prompt_length", &FastLogitsProcessor::prompt_length,
          "The prompt length the first call saw (None before it): completions start there.")
      .def_property_readonly(
          "min_tokens", [](const FastLogitsProcessor& p) { return p.constraint().min_tokens(); },
          "The fewest action tokens of a valid chunk.");
}

}  // namespace lrft::python
