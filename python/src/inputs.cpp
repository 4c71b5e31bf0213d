/// \file
/// Conversions of the arrays trainers hold (float32 actions, padded 2-D id arrays with a pad id
/// or a mask) into what lrft takes, each error naming the argument and the position.

#include "common.hpp"

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace lrft::python {

using namespace pybind11::literals;

py::array_t<double, py::array::c_style> require_float64(py::handle obj, const char* name,
                                                        py::ssize_t ndim) {
  py::array a = require_array(obj, name);
  if (a.dtype().is(py::dtype::of<float>())) {
    if (a.ndim() != ndim) {
      throw py::value_error(std::string(name) + " must have " + std::to_string(ndim) +
                            " dimension(s), got " + std::to_string(a.ndim()));
    }
    a = a.attr("astype")(py::dtype::of<double>(), "order"_a = "C");
  } else if (!a.dtype().is(py::dtype::of<double>())) {
    throw py::type_error(std::string(name) + " must have dtype float64 or float32, got " +
                         std::string(py::str(a.dtype())));
  }
  return require_typed<double>(a, name, ndim);
}

namespace {

/// The mask as a C-contiguous bool array of `shape`.
py::array_t<bool, py::array::c_style> mask_of(py::handle mask, const std::string& name,
                                              py::ssize_t rows, py::ssize_t cols) {
  const py::array m = require_array(mask, "mask");
  const char kind = m.dtype().kind();
  if (kind != 'b' && kind != 'i' && kind != 'u') {
    throw py::type_error("mask must be a bool or integer array, got dtype " +
                         std::string(py::str(m.dtype())));
  }
  if (m.ndim() != 2 || m.shape(0) != rows || m.shape(1) != cols) {
    std::string got = "(";
    for (py::ssize_t k = 0; k < m.ndim(); ++k) got += (k ? ", " : "") + std::to_string(m.shape(k));
    throw py::value_error("mask must have the shape of " + name + " (" + std::to_string(rows) +
                          ", " + std::to_string(cols) + "), got " + got + ")");
  }
  if (kind != 'b') {
    const auto v = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>::ensure(m);
    const std::int64_t* data = v.data();
    for (py::ssize_t k = 0; k < rows * cols; ++k) {
      if (data[k] != 0 && data[k] != 1) {
        throw py::value_error("mask[" + std::to_string(k / cols) + "][" + std::to_string(k % cols) +
                              "] = " + std::to_string(data[k]) + " is neither 0 nor 1");
      }
    }
  }
  return py::array_t<bool, py::array::c_style | py::array::forcecast>::ensure(m);
}

}  // namespace

std::vector<core::TokenIds> to_id_rows(py::handle obj, const std::string& name, py::handle mask,
                                       std::optional<core::TokenId> pad_id) {
  std::vector<core::TokenIds> rows;
  if (is_array_like(obj)) {
    const py::array a = require_array(obj, name.c_str());
    if (a.ndim() != 2 || a.dtype().kind() == 'O') {
      // A 1-D object array of id lists (what a dataset column can hold) reads as a list.
      if (a.ndim() == 1 && a.dtype().kind() == 'O') {
        std::size_t i = 0;
        for (const py::handle item : a)
          rows.push_back(to_ids(item, name + "[" + std::to_string(i++) + "]"));
      } else {
        throw py::value_error(
            name + " must be a list of id sequences or a 2-D integer array (rows x tokens), got " +
            std::to_string(a.ndim()) + " dimension(s) of dtype " + std::string(py::str(a.dtype())));
      }
    } else {
      const auto n = a.shape(0);
      const auto t = a.shape(1);
      std::optional<py::array_t<bool, py::array::c_style>> m;
      if (!mask.is_none()) m = mask_of(mask, name, n, t);
      const py::object contiguous = py::module_::import("numpy").attr("ascontiguousarray")(a);
      for (py::ssize_t i = 0; i < n; ++i) {
        core::TokenIds row = to_ids(contiguous[py::int_(i)], name + "[" + std::to_string(i) + "]");
        if (m) {
          const bool* keep = m->data() + i * t;
          std::size_t w = 0;
          for (py::ssize_t k = 0; k < t; ++k) {
            if (keep[k]) row[w++] = row[static_cast<std::size_t>(k)];
          }
          row.resize(w);
        }
        rows.push_back(std::move(row));
      }
    }
  } else {
    if (!mask.is_none())
      throw py::type_error("mask is given only with a 2-D id array; " + name + " is a " +
                           type_name(obj));
    rows = to_id_lists(obj, name);
  }
  if (pad_id) {
    for (auto& row : rows) {
      while (!row.empty() && row.back() == *pad_id) row.pop_back();
    }
  }
  return rows;
}

}  // namespace lrft::python
