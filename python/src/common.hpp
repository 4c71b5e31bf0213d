#pragma once
/// \file
/// What every part of the Python module shares: strict conversion of numpy arrays and Python
/// values into lrft's types (a clear TypeError or ValueError for every kind of bad input), the
/// text of a TRL completion, and Python -> JSON for option keyword arguments. (NORA's
/// `<robot_action_k>` text is parsed by the library: lrft/reward/action_text.hpp.)

#include "lrft/core/types.hpp"

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <nlohmann/json.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::python {

namespace py = pybind11;

/// Registers the module's exception types and translators (lrft.FileError, lrft.DecodeError).
void bind_errors(py::module_& m);
/// Binds FastTokenizer and the format check.
void bind_tokenizer(py::module_& m);
/// Binds LmMap, ProcessRewardOptions, ProcessReward and the TRL / verl reward functions.
void bind_reward(py::module_& m);
/// Binds GrpoOptions, group_advantages and grpo_loss.
void bind_grpo(py::module_& m);

/// Raises lrft.DecodeError (a ValueError) with the Errc name in `code`.
[[noreturn]] void raise_decode_error(std::string_view code, const std::string& message);

/// The type name of a Python object, for error messages ("list", "numpy.ndarray").
std::string type_name(py::handle obj);

/// Whether `obj` is an array or reads as one: a numpy array, or an object with `__array__` or
/// the buffer protocol (a CPU torch tensor, array.array); never None, text, bytes, a list or tuple.
bool is_array_like(py::handle obj);

/// `obj` as a numpy array: itself, or numpy.asarray of an object is_array_like accepts.
/// TypeError for anything else (None, a list); nothing else is checked.
py::array require_array(py::handle obj, const char* name);

/// Checks a numpy array of dtype T with `ndim` dimensions, C-contiguous (TypeError on another
/// dtype, ValueError on another ndim or non-contiguous memory) and returns it typed.
template <typename T>
py::array_t<T, py::array::c_style> require_typed(py::handle obj, const char* name,
                                                 py::ssize_t ndim) {
  py::array a = require_array(obj, name);
  if (!a.dtype().is(py::dtype::of<T>())) {
    throw py::type_error(std::string(name) + " must have dtype " +
                         std::string(py::str(py::dtype::of<T>())) + ", got " +
                         std::string(py::str(a.dtype())));
  }
  if (a.ndim() != ndim) {
    throw py::value_error(std::string(name) + " must have " + std::to_string(ndim) +
                          " dimension(s), got " + std::to_string(a.ndim()));
  }
  if (!(a.flags() & py::array::c_style)) {
    throw py::value_error(std::string(name) +
                          " is not C-contiguous; pass numpy.ascontiguousarray(...) of it");
  }
  return py::reinterpret_borrow<py::array_t<T, py::array::c_style>>(a);
}

/// A sequence of token ids: a list or tuple of Python ints (numpy integers accepted), or a 1-D
/// C-contiguous numpy array of an integer dtype. TypeError on None, text, floats or bools;
/// ValueError on values outside int32.
core::TokenIds to_ids(py::handle obj, const std::string& name);

/// to_ids into `out` (cleared first), whose storage a caller can keep across calls.
void to_ids(py::handle obj, const std::string& name, core::TokenIds& out);

/// None, or one token id (TypeError on another type, ValueError outside int32).
std::optional<core::TokenId> optional_id(py::handle obj, const char* name);

/// A list (or tuple) of id sequences, each as to_ids accepts.
std::vector<core::TokenIds> to_id_lists(py::handle obj, const std::string& name);

/// An array of actions or values as float64: a float64 array as it is (C-contiguous, else
/// ValueError), a float32 one converted; TypeError on other dtypes, ValueError on another ndim.
py::array_t<double, py::array::c_style> require_float64(py::handle obj, const char* name,
                                                        py::ssize_t ndim);

/// Rows of token ids as trainers hold them: a list (or tuple) of id sequences as to_ids reads
/// them, or a padded 2-D integer array (one row each, a torch tensor included). `mask` (None,
/// or a 2-D array of the same shape, bool or 0 / 1) keeps the tokens where it is set; `pad_id`
/// drops the trailing ids equal to it. ValueError naming the argument and the row otherwise.
std::vector<core::TokenIds> to_id_rows(py::handle obj, const std::string& name, py::handle mask,
                                       std::optional<core::TokenId> pad_id);

/// Token ids as a Python list of ints.
py::list ids_to_list(const core::TokenIds& ids);

/// The text of a TRL completion: a str, or a conversational completion (a list of message
/// dicts) whose "content" strings are joined. TypeError otherwise.
std::string completion_text(py::handle obj, const std::string& name);

/// A Python value (None, bool, int, float, str, list, tuple, dict with str keys, numpy scalar)
/// as JSON; TypeError naming `name` for anything else.
nlohmann::json to_json(py::handle obj, const std::string& name);

/// JSON as a Python value.
py::object from_json(const nlohmann::json& value);

/// A chunk shape from an (H, D) tuple, or `fallback` when obj is None; ValueError when neither
/// gives positive sides.
core::ChunkShape to_shape(py::handle obj, core::ChunkShape fallback, const char* what);

/// An H x D float64 chunk from a numpy array or nested lists of numbers (targets from dataset
/// columns); ValueError on ragged rows, another rank or non-finite values.
core::ActionChunk to_chunk_lenient(py::handle obj, const std::string& name);

}  // namespace lrft::python
