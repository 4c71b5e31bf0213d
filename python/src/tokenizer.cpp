/// \file
/// lrft.FastTokenizer: load / save a Hugging Face tokenizer directory, fit, encode and decode
/// numpy chunks (H x D) and batches (N x H x D), and the format check of one id sequence.

#include "tokenizer.hpp"
#include "common.hpp"

#include "lrft/core/parallel.hpp"
#include "lrft/tokenizer/fast.hpp"
#include "lrft/tokenizer/hf_io.hpp"

#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <Eigen/Core>

#include <cstdint>
#include <fstream>
#include <iterator>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace lrft::python {

namespace {

using tokenizer::DecodeMode;
using tokenizer::DecodeOptions;
using tokenizer::FastTokenizer;
using RowMajorChunk = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// A chunk copied from an H x D float64 array.
core::ActionChunk chunk_from(const py::array_t<double, py::array::c_style>& a,
                             py::ssize_t offset = 0) {
  const auto h = static_cast<core::Index>(a.shape(a.ndim() - 2));
  const auto d = static_cast<core::Index>(a.shape(a.ndim() - 1));
  return Eigen::Map<const RowMajorChunk>(a.data() + offset, h, d);
}

/// Writes a chunk into row-major memory.
void chunk_to(const core::ActionChunk& chunk, double* out) {
  Eigen::Map<RowMajorChunk>(out, chunk.rows(), chunk.cols()) = chunk;
}

// The calling thread's buffers for single encode, decode and check calls, kept across calls
// (and tokenizers: the word cache empties itself when another tokenizer uses it), so that one
// call allocates nothing once warm.
FastTokenizer::Scratch& thread_scratch() {
  thread_local FastTokenizer::Scratch scratch;
  return scratch;
}

// The calling thread's ids and chunk for single encode, decode and check calls, kept across
// calls like thread_scratch, so that a warm call allocates only what it returns.
struct CallBuffers {
  core::TokenIds ids;
  core::ActionChunk chunk;
};
CallBuffers& thread_buffers() {
  thread_local CallBuffers buffers;
  return buffers;
}

std::string fit_text(std::size_t i) {
  return "chunks[" + std::to_string(i) + "]";
}

/// A tokenizer as pickle keeps it: the files of its Hugging Face directory (as save writes
/// them) and its alphabet bound, which the directory leaves out.
py::tuple tokenizer_state(const FastTokenizer& t) {
  namespace fs = std::filesystem;
  const py::object dir = py::module_::import("tempfile").attr("TemporaryDirectory")();
  const fs::path path = dir.attr("name").cast<std::string>();
  t.save(path);
  py::dict files;
  for (const auto& entry : fs::directory_iterator(path)) {
    std::ifstream in(entry.path(), std::ios::binary);
    const std::string content((std::istreambuf_iterator<char>(in)),
                              std::istreambuf_iterator<char>());
    files[py::str(entry.path().filename().string())] = py::bytes(content);
  }
  dir.attr("cleanup")();
  const auto top = t.max_token();
  return py::make_tuple(files, top ? py::object(py::int_(*top)) : py::object(py::none()));
}

std::shared_ptr<FastTokenizer> tokenizer_from_state(const py::tuple& state) {
  namespace fs = std::filesystem;
  if (state.size() != 2 || !py::isinstance<py::dict>(state[0])) {
    throw py::value_error("FastTokenizer: not a pickled FastTokenizer state");
  }
  const py::object dir = py::module_::import("tempfile").attr("TemporaryDirectory")();
  const fs::path path = dir.attr("name").cast<std::string>();
  for (const auto& [name, content] : state[0].cast<py::dict>()) {
    const std::string file = name.cast<std::string>();
    if (file.find('/') != std::string::npos || file.find("..") != std::string::npos) {
      throw py::value_error("FastTokenizer: a pickled state names the file '" + file + "'");
    }
    std::ofstream out(path / file, std::ios::binary);
    const std::string bytes = content.cast<std::string>();
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  }
  tokenizer::HfDirectory hf = tokenizer::read_hf_directory(path);
  dir.attr("cleanup")();
  if (!state[1].is_none()) hf.processor.max_token = state[1].cast<std::int64_t>();
  return std::make_shared<FastTokenizer>(std::move(hf.tokenizer), std::move(hf.processor),
                                         hf.tokenizer_config);
}

}  // namespace

DecodeOptions decode_options(const std::string& mode) {
  DecodeOptions options;
  if (mode == "strict") {
    options.mode = DecodeMode::strict;
  } else if (mode == "reference") {
    options.mode = DecodeMode::reference;
  } else if (mode == "pad_or_truncate") {
    options.mode = DecodeMode::pad_or_truncate;
  } else if (mode == "prefix_rows") {
    options.mode = DecodeMode::prefix_rows;
  } else {
    throw py::value_error(
        "mode must be one of 'strict', 'reference', 'pad_or_truncate', 'prefix_rows', got '" +
        mode + "'");
  }
  return options;
}

FormatCheck FormatCheck::from(const core::Result<void>& r) {
  if (r) return FormatCheck{true, std::nullopt, ""};
  return FormatCheck{false, std::string(core::to_string(r.error().code)), r.error().message};
}

py::array_t<double> chunk_to_numpy(const core::ActionChunk& chunk) {
  py::array_t<double> out(
      {static_cast<py::ssize_t>(chunk.rows()), static_cast<py::ssize_t>(chunk.cols())});
  chunk_to(chunk, out.mutable_data());
  return out;
}

void bind_tokenizer(py::module_& m) {
  py::class_<FormatCheck>(m, "FormatCheck",
                          "The outcome of a format check: ok, or the reason (code) and a message.")
      .def_readonly("ok", &FormatCheck::ok, "Whether the ids decode to a valid chunk.")
      .def_readonly(
          "code", &FormatCheck::code,
          "None when ok, else the reason: 'empty_input', 'id_out_of_range', 'invalid_utf8', "
          "'not_scalar_value', 'out_of_alphabet', 'wrong_count' or 'non_finite'.")
      .def_readonly("message", &FormatCheck::message, "What exactly is wrong ('' when ok).")
      .def("__bool__", [](const FormatCheck& c) { return c.ok; })
      .def("__repr__", [](const FormatCheck& c) {
        return c.ok ? std::string("FormatCheck(ok=True)")
                    : "FormatCheck(ok=False, code='" + *c.code + "', message='" + c.message + "')";
      });

  py::class_<FastTokenizer, std::shared_ptr<FastTokenizer>>(
      m, "FastTokenizer",
      "The FAST action tokenizer (DCT, quantization, byte-level BPE), token for token the Python "
      "UniversalActionProcessor of physical-intelligence/fast on Hugging Face tokenizers.")
      .def_static(
          "load",
          [](const std::filesystem::path& directory) {
            return std::make_shared<FastTokenizer>(FastTokenizer::load(directory));
          },
          py::arg("directory"),
          "Loads a tokenizer directory in the Hugging Face layout (tokenizer.json, "
          "processor_config.json, ...). "
          "Raises lrft.FileError (an OSError and a ValueError) naming the file and field.")
      .def(
          "save",
          [](const FastTokenizer& t, const std::filesystem::path& directory) { t.save(directory); },
          py::arg("directory"),
          "Writes the tokenizer as a Hugging Face directory (loadable by AutoProcessor).")
      .def_static(
          "fit",
          [](py::handle chunks, std::size_t vocab_size, py::object scale,
             std::uint64_t min_frequency, const std::string& initial_alphabet,
             std::optional<std::size_t> max_token_length, std::int64_t alphabet_margin,
             int threads) {
            const auto a = require_float64(chunks, "chunks", 3);
            if (a.shape(0) == 0) throw py::value_error("chunks is empty (shape[0] == 0)");
            tokenizer::FastFitOptions options;
            options.vocab_size = vocab_size;
            options.min_frequency = min_frequency;
            options.max_token_length = max_token_length;
            options.alphabet_margin = alphabet_margin;
            options.threads = threads;
            if (scale.is_none())
              throw py::type_error("scale must be a float or a sequence of floats, got None");
            if (py::isinstance<py::float_>(scale) || py::isinstance<py::int_>(scale)) {
              options.scale = {scale.cast<double>()};
            } else {
              options.scale = scale.cast<std::vector<double>>();
            }
            if (initial_alphabet == "range") {
              options.initial_alphabet = tokenizer::InitialAlphabet::range;
            } else if (initial_alphabet == "none") {
              options.initial_alphabet = tokenizer::InitialAlphabet::none;
            } else {
              throw py::value_error("initial_alphabet must be 'range' or 'none', got '" +
                                    initial_alphabet + "'");
            }
            const auto n = static_cast<std::size_t>(a.shape(0));
            const py::ssize_t stride = a.shape(1) * a.shape(2);
            std::vector<core::ActionChunk> data;
            data.reserve(n);
            for (std::size_t i = 0; i < n; ++i)
              data.push_back(chunk_from(a, static_cast<py::ssize_t>(i) * stride));
            py::gil_scoped_release release;
            return std::make_shared<FastTokenizer>(FastTokenizer::fit(data, options));
          },
          py::arg("chunks"), py::kw_only(), py::arg("vocab_size") = 1024, py::arg("scale") = 10.0,
          py::arg("min_frequency") = 2, py::arg("initial_alphabet") = "range",
          py::arg("max_token_length") = 10000, py::arg("alphabet_margin") = 0,
          py::arg("threads") = 0,
          "Fits a tokenizer to an N x H x D float64 array as UniversalActionProcessor.fit does "
          "(the BPE "
          "trained with Hugging Face's BpeTrainer semantics). scale: one float or one per "
          "dimension. "
          "alphabet_margin: coefficients added to the alphabet on each side (0, the reference's), "
          "so "
          "that chunks a little outside the fitting data still encode and decode exactly.")
      .def_property_readonly(
          "shape",
          [](const FastTokenizer& t) -> py::object {
            const auto s = t.shape();
            if (!s.valid()) return py::none();
            return py::make_tuple(s.horizon, s.dim);
          },
          "(time_horizon, action_dim) of processor_config.json, or None when it leaves them null.")
      .def_property_readonly("vocab_size", &FastTokenizer::vocab_size, "The number of token ids.")
      .def_property_readonly("scale", &FastTokenizer::scale,
                             "The scale: one value, or one per dimension.")
      .def_property_readonly("min_token", &FastTokenizer::min_token,
                             "The smallest quantized coefficient.")
      .def_property_readonly("max_token", &FastTokenizer::max_token,
                             "The largest coefficient of the alphabet, or None when unbounded.")
      .def(
          "encode",
          [](const FastTokenizer& t, py::handle chunk) {
            const auto a = require_float64(chunk, "chunk", 2);
            // One call's work is a few microseconds: it keeps the GIL (releasing and taking it
            // back would cost a good part of that) and this thread's buffers and word cache.
            CallBuffers& b = thread_buffers();
            b.chunk = Eigen::Map<const RowMajorChunk>(a.data(), a.shape(0), a.shape(1));
            const core::Result<void> r = t.encode_into(b.chunk, b.ids, thread_scratch());
            if (!r) {
              throw py::value_error("chunk: " + std::string(core::to_string(r.error().code)) +
                                    ": " + r.error().message);
            }
            return ids_to_list(b.ids);
          },
          py::arg("chunk"), "Encodes an H x D float64 array into a list of token ids.")
      .def(
          "encode_batch",
          [](const FastTokenizer& t, py::handle chunks, int threads) {
            const auto a = require_float64(chunks, "chunks", 3);
            const auto n = static_cast<core::Index>(a.shape(0));
            const auto h = static_cast<core::Index>(a.shape(1));
            const auto d = static_cast<core::Index>(a.shape(2));
            const double* data = a.data();
            std::vector<core::TokenIds> ids(static_cast<std::size_t>(n));
            std::vector<std::optional<core::Error>> errors(static_cast<std::size_t>(n));
            {
              py::gil_scoped_release release;
              const int workers = threads > 0 ? threads : core::default_thread_count();
              std::vector<FastTokenizer::Scratch> scratch(static_cast<std::size_t>(workers));
              core::parallel_for(
                  n,
                  [&](core::Index i, int worker) {
                    const core::ActionChunk c =
                        Eigen::Map<const RowMajorChunk>(data + i * h * d, h, d);
                    auto r = t.encode_into(c, ids[static_cast<std::size_t>(i)],
                                           scratch[static_cast<std::size_t>(worker)]);
                    if (!r) errors[static_cast<std::size_t>(i)] = r.error();
                  },
                  workers);
            }
            for (std::size_t i = 0; i < errors.size(); ++i) {
              if (errors[i]) {
                throw py::value_error(fit_text(i) + ": " +
                                      std::string(core::to_string(errors[i]->code)) + ": " +
                                      errors[i]->message);
              }
            }
            py::list out(ids.size());
            for (std::size_t i = 0; i < ids.size(); ++i) out[i] = ids_to_list(ids[i]);
            return out;
          },
          py::arg("chunks"), py::kw_only(), py::arg("threads") = 0,
          "Encodes an N x H x D float64 array into N lists of token ids, in parallel without the "
          "GIL.")
      .def(
          "decode",
          [](const FastTokenizer& t, py::handle ids_obj, py::handle shape_obj,
             const std::string& mode) {
            CallBuffers& b = thread_buffers();
            to_ids(ids_obj, "ids", b.ids);
            const core::ChunkShape shape = to_shape(shape_obj, t.shape(), "decode");
            const DecodeOptions options = decode_options(mode);
            const core::Result<void> r =
                t.decode_into(b.ids, shape, b.chunk, thread_scratch(), options);
            if (!r) raise_decode_error(core::to_string(r.error().code), r.error().message);
            return chunk_to_numpy(b.chunk);
          },
          py::arg("ids"), py::arg("shape") = py::none(), py::kw_only(), py::arg("mode") = "strict",
          "Decodes token ids into an H x D float64 array; raises lrft.DecodeError (a ValueError, "
          "with .code) "
          "when they are not a valid chunk. shape defaults to the tokenizer's; mode is 'strict', "
          "'reference', "
          "'pad_or_truncate' or 'prefix_rows'.")
      .def(
          "decode_batch",
          [](const FastTokenizer& t, py::handle ids_obj, py::handle shape_obj,
             const std::string& mode, int threads, py::handle pad_id, py::handle mask) {
            const std::vector<core::TokenIds> ids =
                to_id_rows(ids_obj, "ids", mask, optional_id(pad_id, "pad_id"));
            const core::ChunkShape shape = to_shape(shape_obj, t.shape(), "decode_batch");
            const DecodeOptions options = decode_options(mode);
            const auto n = static_cast<py::ssize_t>(ids.size());
            py::array_t<double> chunks(
                {n, static_cast<py::ssize_t>(shape.horizon), static_cast<py::ssize_t>(shape.dim)});
            py::array_t<bool> valid(n);
            double* out = chunks.mutable_data();
            bool* ok = valid.mutable_data();
            {
              py::gil_scoped_release release;
              const int workers = threads > 0 ? threads : core::default_thread_count();
              std::vector<FastTokenizer::Scratch> scratch(static_cast<std::size_t>(workers));
              std::vector<core::ActionChunk> decoded(static_cast<std::size_t>(workers));
              core::parallel_for(
                  static_cast<core::Index>(n),
                  [&](core::Index i, int worker) {
                    auto& chunk = decoded[static_cast<std::size_t>(worker)];
                    const auto r =
                        t.decode_into(ids[static_cast<std::size_t>(i)], shape, chunk,
                                      scratch[static_cast<std::size_t>(worker)], options);
                    ok[i] = r.has_value();
                    if (!r) chunk.setZero(shape.horizon, shape.dim);
                    chunk_to(chunk, out + i * shape.size());
                  },
                  workers);
            }
            return py::make_tuple(chunks, valid);
          },
          py::arg("ids"), py::arg("shape") = py::none(), py::kw_only(), py::arg("mode") = "strict",
          py::arg("threads") = 0, py::arg("pad_id") = py::none(), py::arg("mask") = py::none(),
          "Decodes N id sequences (a list of id lists, or an N x T integer array padded with "
          "pad_id or with a "
          "mask of the tokens to keep) into (chunks, valid): an N x H x D float64 array (zeros "
          "where invalid) "
          "and an N-element bool mask, in parallel without the GIL.")
      .def(
          "check",
          [](const FastTokenizer& t, py::handle ids_obj, py::handle shape_obj,
             const std::string& mode) {
            CallBuffers& b = thread_buffers();
            to_ids(ids_obj, "ids", b.ids);
            const core::ChunkShape shape = to_shape(shape_obj, t.shape(), "check");
            return FormatCheck::from(t.check(b.ids, shape, thread_scratch(), decode_options(mode)));
          },
          py::arg("ids"), py::arg("shape") = py::none(), py::kw_only(), py::arg("mode") = "strict",
          "The format check of action-token ids: a FormatCheck (truthy when they decode to a valid "
          "chunk).")
      .def("__eq__",
           [](const FastTokenizer& a, py::handle other) {
             if (!py::isinstance<FastTokenizer>(other)) return false;
             const auto& b = other.cast<const FastTokenizer&>();
             const auto& ca = a.config();
             const auto& cb = b.config();
             return ca.scale == cb.scale && ca.min_token == cb.min_token &&
                    ca.max_token == cb.max_token && ca.vocab_size == cb.vocab_size &&
                    ca.time_horizon == cb.time_horizon && ca.action_dim == cb.action_dim &&
                    a.bpe().to_json() == b.bpe().to_json();
           })
      .def("__hash__",
           [](const FastTokenizer& t) {
             return py::hash(py::make_tuple(t.vocab_size(), t.min_token()));
           })
      .def(py::pickle(&tokenizer_state, &tokenizer_from_state))
      .def("__repr__", [](const FastTokenizer& t) {
        const auto s = t.shape();
        return "FastTokenizer(vocab_size=" + std::to_string(t.vocab_size()) + ", shape=" +
               (s.valid() ? "(" + std::to_string(s.horizon) + ", " + std::to_string(s.dim) + ")"
                          : std::string("None")) +
               ", min_token=" + std::to_string(t.min_token()) + ")";
      });
}

}  // namespace lrft::python
