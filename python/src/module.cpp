/// \file
/// The module `lrft`: exceptions, the shared conversions of common.hpp, and the entry point
/// that binds each area (tokenizer.cpp, reward.cpp, grpo.cpp).

#include "common.hpp"

#include "lrft/core/errors.hpp"
#include "lrft/core/version.hpp"

#include <Python.h>

#include <cmath>
#include <limits>
#include <string>

namespace lrft::python {

using namespace pybind11::literals;

/// Binds FastLogitsProcessor (logits_processor.cpp).
void bind_logits_processor(py::module_& m);

namespace {

/// lrft.FileError, created in bind_errors.
PyObject* g_file_error = nullptr;
/// lrft.DecodeError, created in bind_errors.
PyObject* g_decode_error = nullptr;

bool is_index_like(py::handle obj) {
  return PyIndex_Check(obj.ptr()) != 0 && !PyBool_Check(obj.ptr()) &&
         !py::isinstance<py::array>(obj);
}

core::TokenId checked_id(long long value, const std::string& name, std::size_t i) {
  if (value < std::numeric_limits<core::TokenId>::min() ||
      value > std::numeric_limits<core::TokenId>::max()) {
    throw py::value_error(name + "[" + std::to_string(i) + "] = " + std::to_string(value) +
                          " does not fit a 32-bit token id");
  }
  return static_cast<core::TokenId>(value);
}

template <typename T>
void copy_ids(const py::array& a, const std::string& name, core::TokenIds& out) {
  const auto* data = static_cast<const T*>(a.data());
  const auto n = static_cast<std::size_t>(a.size());
  out.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    if constexpr (std::is_unsigned_v<T>) {
      if (data[i] > static_cast<T>(std::numeric_limits<core::TokenId>::max())) {
        throw py::value_error(name + "[" + std::to_string(i) + "] = " + std::to_string(data[i]) +
                              " does not fit a 32-bit token id");
      }
      out[i] = static_cast<core::TokenId>(data[i]);
    } else {
      out[i] = checked_id(static_cast<long long>(data[i]), name, i);
    }
  }
}

}  // namespace

void raise_decode_error(std::string_view code, const std::string& message) {
  py::object error =
      py::reinterpret_borrow<py::object>(g_decode_error)(std::string(code) + ": " + message);
  error.attr("code") = std::string(code);
  PyErr_SetObject(g_decode_error, error.ptr());
  throw py::error_already_set();
}

void bind_errors(py::module_& m) {
  // FileError is both an OSError (it is about a file) and a ValueError (the file's content is
  // malformed more often than it is missing), so either except clause catches it.
  py::tuple file_bases = py::make_tuple(py::handle(PyExc_OSError), py::handle(PyExc_ValueError));
  g_file_error = PyErr_NewExceptionWithDoc(
      "lrft.FileError",
      "A file lrft cannot read or that is malformed; .file and .field name "
      "the file and the JSON field at fault.",
      file_bases.ptr(), nullptr);
  if (g_file_error == nullptr) throw py::error_already_set();
  m.add_object("FileError", py::handle(g_file_error));
  g_decode_error = PyErr_NewExceptionWithDoc(
      "lrft.DecodeError",
      "Token ids that do not decode to a valid chunk; .code is the reason "
      "(wrong_count, id_out_of_range, invalid_utf8, ...).",
      PyExc_ValueError, nullptr);
  if (g_decode_error == nullptr) throw py::error_already_set();
  m.add_object("DecodeError", py::handle(g_decode_error));

  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const core::FileError& e) {
      py::object error = py::reinterpret_borrow<py::object>(g_file_error)(e.what());
      error.attr("file") = e.file();
      error.attr("field") = e.field();
      PyErr_SetObject(g_file_error, error.ptr());
    }
  });
}

std::string type_name(py::handle obj) {
  if (obj.is_none()) return "None";
  const py::handle type = py::type::handle_of(obj);
  const std::string module = py::str(type.attr("__module__"));
  const std::string name = py::str(type.attr("__qualname__"));
  return module == "builtins" ? name : module + "." + name;
}

bool is_array_like(py::handle obj) {
  if (obj.is_none() || py::isinstance<py::str>(obj) || py::isinstance<py::bytes>(obj) ||
      PyByteArray_Check(obj.ptr()) != 0 || py::isinstance<py::list>(obj) ||
      py::isinstance<py::tuple>(obj)) {
    return false;
  }
  return py::isinstance<py::array>(obj) || py::hasattr(obj, "__array__") ||
         PyObject_CheckBuffer(obj.ptr()) != 0;
}

py::array require_array(py::handle obj, const char* name) {
  if (py::isinstance<py::array>(obj)) return py::reinterpret_borrow<py::array>(obj);
  if (!is_array_like(obj)) {
    throw py::type_error(
        std::string(name) +
        " must be a numpy array (or an object with __array__ or the buffer protocol, such as a "
        "CPU torch tensor), got " +
        type_name(obj));
  }
  try {
    return py::module_::import("numpy").attr("asarray")(obj);
  } catch (const py::error_already_set& e) {
    throw py::type_error(std::string(name) + ": a " + type_name(obj) +
                         " that numpy.asarray cannot read (" + e.what() + "); pass a numpy array");
  }
}

core::TokenIds to_ids(py::handle obj, const std::string& name) {
  core::TokenIds out;
  to_ids(obj, name, out);
  return out;
}

void to_ids(py::handle obj, const std::string& name, core::TokenIds& out) {
  out.clear();
  if (is_array_like(obj)) {
    const py::array a = require_array(obj, name.c_str());
    const char kind = a.dtype().kind();
    if (kind != 'i' && kind != 'u') {
      throw py::type_error(name + " must hold integer token ids, got an array of dtype " +
                           std::string(py::str(a.dtype())));
    }
    if (a.ndim() != 1) {
      throw py::value_error(name + " must be a 1-D array of token ids, got " +
                            std::to_string(a.ndim()) + " dimensions");
    }
    if (!(a.flags() & py::array::c_style)) {
      throw py::value_error(name + " is not C-contiguous; pass numpy.ascontiguousarray(...) of it");
    }
    switch (a.itemsize() * (kind == 'u' ? -1 : 1)) {
      case 1:
        copy_ids<std::int8_t>(a, name, out);
        break;
      case 2:
        copy_ids<std::int16_t>(a, name, out);
        break;
      case 4:
        copy_ids<std::int32_t>(a, name, out);
        break;
      case 8:
        copy_ids<std::int64_t>(a, name, out);
        break;
      case -1:
        copy_ids<std::uint8_t>(a, name, out);
        break;
      case -2:
        copy_ids<std::uint16_t>(a, name, out);
        break;
      case -4:
        copy_ids<std::uint32_t>(a, name, out);
        break;
      case -8:
        copy_ids<std::uint64_t>(a, name, out);
        break;
      default:
        throw py::type_error(name + ": unsupported integer dtype " +
                             std::string(py::str(a.dtype())));
    }
    return;
  }
  if (!py::isinstance<py::list>(obj) && !py::isinstance<py::tuple>(obj)) {
    throw py::type_error(name +
                         " must be a list of int token ids or a 1-D integer numpy array, got " +
                         type_name(obj));
  }
  const auto seq = py::reinterpret_borrow<py::sequence>(obj);
  out.reserve(seq.size());
  std::size_t i = 0;
  for (const py::handle item : seq) {
    if (PyLong_CheckExact(item.ptr())) {  // the common case, without the generic checks below
      int overflow = 0;
      const long long value = PyLong_AsLongLongAndOverflow(item.ptr(), &overflow);
      if (overflow == 0) {
        out.push_back(checked_id(value, name, i++));
        continue;
      }
    }
    if (!is_index_like(item)) {
      throw py::type_error(name + "[" + std::to_string(i) + "] must be an int token id, got " +
                           type_name(item));
    }
    const long long value =
        PyLong_AsLongLong(py::reinterpret_steal<py::object>(PyNumber_Index(item.ptr())).ptr());
    if (value == -1 && PyErr_Occurred()) {
      PyErr_Clear();
      throw py::value_error(name + "[" + std::to_string(i) + "] does not fit a 32-bit token id");
    }
    out.push_back(checked_id(value, name, i));
    ++i;
  }
}

std::optional<core::TokenId> optional_id(py::handle obj, const char* name) {
  if (obj.is_none()) return std::nullopt;
  if (!is_index_like(obj))
    throw py::type_error(std::string(name) + " must be an int token id or None, got " +
                         type_name(obj));
  const auto value = obj.cast<long long>();
  if (value < std::numeric_limits<core::TokenId>::min() ||
      value > std::numeric_limits<core::TokenId>::max()) {
    throw py::value_error(std::string(name) + " = " + std::to_string(value) +
                          " does not fit a 32-bit token id");
  }
  return static_cast<core::TokenId>(value);
}

std::vector<core::TokenIds> to_id_lists(py::handle obj, const std::string& name) {
  if (!py::isinstance<py::list>(obj) && !py::isinstance<py::tuple>(obj)) {
    throw py::type_error(name + " must be a list of token-id lists, got " + type_name(obj));
  }
  const auto seq = py::reinterpret_borrow<py::sequence>(obj);
  std::vector<core::TokenIds> out;
  out.reserve(seq.size());
  std::size_t i = 0;
  for (const py::handle item : seq)
    out.push_back(to_ids(item, name + "[" + std::to_string(i++) + "]"));
  return out;
}

py::list ids_to_list(const core::TokenIds& ids) {
  py::list out(ids.size());
  for (std::size_t i = 0; i < ids.size(); ++i) out[i] = py::int_(ids[i]);
  return out;
}

std::string completion_text(py::handle obj, const std::string& name) {
  if (py::isinstance<py::str>(obj)) return obj.cast<std::string>();
  if (py::isinstance<py::list>(obj) || py::isinstance<py::tuple>(obj)) {
    std::string text;
    for (const py::handle message : py::reinterpret_borrow<py::sequence>(obj)) {
      if (!py::isinstance<py::dict>(message) || !message.contains("content")) {
        throw py::type_error(
            name +
            " must be a str or a list of message dicts with a 'content' key, got an item of type " +
            type_name(message));
      }
      const py::handle content = message["content"];
      if (!py::isinstance<py::str>(content)) {
        throw py::type_error(name + ": a message's 'content' must be a str, got " +
                             type_name(content));
      }
      text += content.cast<std::string>();
    }
    return text;
  }
  throw py::type_error(name + " must be a str (or a list of message dicts), got " + type_name(obj));
}

nlohmann::json to_json(py::handle obj, const std::string& name) {
  if (obj.is_none()) return nullptr;
  if (PyBool_Check(obj.ptr())) return obj.cast<bool>();
  if (py::isinstance<py::str>(obj)) return obj.cast<std::string>();
  if (is_index_like(obj)) return obj.cast<long long>();
  if (py::isinstance<py::float_>(obj) ||
      py::isinstance(obj, py::module_::import("numpy").attr("floating"))) {
    return obj.cast<double>();
  }
  if (py::isinstance<py::list>(obj) || py::isinstance<py::tuple>(obj)) {
    nlohmann::json out = nlohmann::json::array();
    std::size_t i = 0;
    for (const py::handle item : py::reinterpret_borrow<py::sequence>(obj)) {
      out.push_back(to_json(item, name + "[" + std::to_string(i++) + "]"));
    }
    return out;
  }
  if (py::isinstance<py::dict>(obj)) {
    nlohmann::json out = nlohmann::json::object();
    for (const auto& [key, value] : py::reinterpret_borrow<py::dict>(obj)) {
      if (!py::isinstance<py::str>(key))
        throw py::type_error(name + ": keys must be str, got " + type_name(key));
      const auto k = key.cast<std::string>();
      out[k] = to_json(value, name + "." + k);
    }
    return out;
  }
  throw py::type_error(name + ": cannot use a value of type " + type_name(obj));
}

py::object from_json(const nlohmann::json& value) {
  switch (value.type()) {
    case nlohmann::json::value_t::null:
      return py::none();
    case nlohmann::json::value_t::boolean:
      return py::bool_(value.get<bool>());
    case nlohmann::json::value_t::number_integer:
      return py::int_(value.get<long long>());
    case nlohmann::json::value_t::number_unsigned:
      return py::int_(value.get<unsigned long long>());
    case nlohmann::json::value_t::number_float:
      return py::float_(value.get<double>());
    case nlohmann::json::value_t::string:
      return py::str(value.get<std::string>());
    case nlohmann::json::value_t::array: {
      py::list out;
      for (const auto& item : value) out.append(from_json(item));
      return out;
    }
    case nlohmann::json::value_t::object: {
      py::dict out;
      for (const auto& [k, v] : value.items()) out[py::str(k)] = from_json(v);
      return out;
    }
    default:
      return py::none();
  }
}

core::ChunkShape to_shape(py::handle obj, core::ChunkShape fallback, const char* what) {
  if (obj.is_none()) {
    if (!fallback.valid()) {
      throw py::value_error(
          std::string(what) +
          ": the tokenizer's processor_config.json gives no time_horizon / action_dim; pass "
          "shape=(H, D)");
    }
    return fallback;
  }
  if (!py::isinstance<py::tuple>(obj) && !py::isinstance<py::list>(obj)) {
    throw py::type_error(std::string(what) + ": shape must be a tuple (H, D), got " +
                         type_name(obj));
  }
  const auto seq = py::reinterpret_borrow<py::sequence>(obj);
  if (seq.size() != 2 || !is_index_like(seq[0]) || !is_index_like(seq[1])) {
    throw py::value_error(std::string(what) + ": shape must be two ints (H, D)");
  }
  const core::ChunkShape shape{seq[0].cast<core::Index>(), seq[1].cast<core::Index>()};
  if (!shape.valid()) {
    throw py::value_error(std::string(what) + ": shape (" + std::to_string(shape.horizon) + ", " +
                          std::to_string(shape.dim) + ") must be positive");
  }
  return shape;
}

core::ActionChunk to_chunk_lenient(py::handle obj, const std::string& name) {
  if (obj.is_none()) throw py::type_error(name + " must be an H x D array of actions, got None");
  py::module_ np = py::module_::import("numpy");
  py::object arr;
  if (py::isinstance<py::array>(obj) &&
      py::reinterpret_borrow<py::array>(obj).dtype().kind() != 'O') {
    arr = obj.cast<py::object>();
  } else if (py::isinstance<py::array>(obj) || py::isinstance<py::list>(obj) ||
             py::isinstance<py::tuple>(obj)) {
    // Rows one by one: nested lists, or the object arrays of arrays that parquet columns give.
    py::list rows;
    for (const py::handle row : obj) {
      if (py::isinstance<py::str>(row))
        throw py::type_error(name + " must hold numbers, got a str");
      try {
        rows.append(np.attr("asarray")(row, "dtype"_a = "float64"));
      } catch (const py::error_already_set&) {
        throw py::type_error(name + " must hold numbers (a row of type " + type_name(row) +
                             " does not convert)");
      }
    }
    try {
      arr = np.attr("stack")(rows);
    } catch (const py::error_already_set&) {
      throw py::value_error(name +
                            " must be an H x D array of actions (its rows differ in length)");
    }
  } else {
    throw py::type_error(name + " must be an H x D array (or nested lists) of actions, got " +
                         type_name(obj));
  }
  const auto a = py::reinterpret_borrow<py::array>(arr);
  const char kind = a.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u') {
    throw py::type_error(name + " must hold numbers, got dtype " + std::string(py::str(a.dtype())));
  }
  if (a.ndim() != 2) {
    throw py::value_error(name + " must be an H x D array of actions, got " +
                          std::to_string(a.ndim()) + " dimension(s)");
  }
  const auto d = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(a);
  if (!d) throw py::error_already_set();
  core::ActionChunk chunk(d.shape(0), d.shape(1));
  for (py::ssize_t t = 0; t < d.shape(0); ++t) {
    for (py::ssize_t j = 0; j < d.shape(1); ++j) {
      const double v = d.at(t, j);
      if (!std::isfinite(v)) {
        throw py::value_error(name + "[" + std::to_string(t) + "][" + std::to_string(j) +
                              "] is not finite");
      }
      chunk(t, j) = v;
    }
  }
  if (chunk.size() == 0) throw py::value_error(name + " is empty");
  return chunk;
}

}  // namespace lrft::python

PYBIND11_MODULE(lrft, m) {
  m.doc() =
      "lrft: FAST action tokenization, the LifeLong-RFT process reward and GRPO math on numpy "
      "arrays, "
      "with reward functions for TRL's GRPOTrainer and verl.";
  m.attr("__version__") = lrft::kVersion;
  lrft::python::bind_errors(m);
  lrft::python::bind_tokenizer(m);
  lrft::python::bind_reward(m);
  lrft::python::bind_grpo(m);
  lrft::python::bind_logits_processor(m);
}
