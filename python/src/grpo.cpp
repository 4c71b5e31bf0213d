/// \file
/// lrft.GrpoOptions, lrft.group_advantages and lrft.grpo_loss on numpy arrays (float64 or
/// float32), the loss with its analytic gradient d loss / d logp for the caller to backpropagate.

#include "common.hpp"

#include "lrft/core/json_io.hpp"
#include "lrft/rl/advantages.hpp"
#include "lrft/rl/grpo_loss.hpp"
#include "lrft/rl/grpo_options.hpp"

#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <Eigen/Core>

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <vector>

namespace lrft::python {

namespace {

using rl::GrpoOptions;

/// `base` with the keyword arguments applied, validated as grpo.json is (unknown keys, wrong
/// types and values out of range raise ValueError / TypeError naming the key).
GrpoOptions grpo_options_with(const GrpoOptions& base, const py::kwargs& kwargs) {
  nlohmann::json json = rl::to_json(base);
  if (!base.max_len) json.erase("max_len");
  for (const auto& [key, value] : kwargs)
    json[key.cast<std::string>()] = to_json(value, key.cast<std::string>());
  try {
    return rl::grpo_options_from_json(json, "GrpoOptions");
  } catch (const core::FileError& e) {
    throw py::value_error(e.what());
  }
}

/// The options of a call: `options` (a GrpoOptions or None) with the keyword arguments applied.
GrpoOptions call_options(py::handle options, const py::kwargs& kwargs) {
  GrpoOptions base;
  if (!options.is_none()) {
    if (!py::isinstance<GrpoOptions>(options)) {
      throw py::type_error("options must be a lrft.GrpoOptions or None, got " + type_name(options));
    }
    base = options.cast<GrpoOptions>();
  }
  return kwargs.empty() ? base : grpo_options_with(base, kwargs);
}

[[noreturn]] void raise_failure(const char* what, const core::Error& error) {
  throw py::value_error(std::string(what) + ": " + std::string(core::to_string(error.code)) + ": " +
                        error.message);
}

/// Group ids as integers: an integer array as it is; otherwise (verl's uid strings, a list of
/// ints or of any hashable values, an object or str array) each distinct value numbered in order
/// of first appearance. TypeError naming the position of a value that cannot be a key.
std::vector<std::int64_t> group_indices(py::handle group_ids) {
  std::vector<std::int64_t> out;
  if (is_array_like(group_ids)) {
    const py::array a = require_array(group_ids, "group_ids");
    const char kind = a.dtype().kind();
    if (a.ndim() != 1) {
      throw py::value_error("group_ids must have 1 dimension(s), got " + std::to_string(a.ndim()));
    }
    if (kind == 'i' || kind == 'u') {
      const auto ids = require_typed<std::int64_t>(a.attr("astype")("int64"), "group_ids", 1);
      out.assign(ids.data(), ids.data() + ids.size());
      return out;
    }
    if (kind != 'U' && kind != 'S' && kind != 'O') {
      throw py::type_error("group_ids must hold integers or strings (verl's uid), got dtype " +
                           std::string(py::str(a.dtype())));
    }
  } else if (!py::isinstance<py::list>(group_ids) && !py::isinstance<py::tuple>(group_ids)) {
    throw py::type_error("group_ids must be a list or array of group ids (ints or strings), got " +
                         type_name(group_ids));
  }
  py::dict index;
  std::size_t i = 0;
  for (const py::handle id : group_ids) {
    if (id.is_none() || PyFloat_Check(id.ptr()) != 0) {
      throw py::type_error("group_ids[" + std::to_string(i) + "] must be an int or a str, got " +
                           type_name(id));
    }
    py::object key = py::reinterpret_borrow<py::object>(id);
    if (PyObject_Hash(key.ptr()) == -1) {
      PyErr_Clear();
      throw py::type_error("group_ids[" + std::to_string(i) + "] (a " + type_name(id) +
                           ") cannot be a group id");
    }
    if (!index.contains(key)) index[key] = py::int_(py::len(index));
    out.push_back(index[key].cast<std::int64_t>());
    ++i;
  }
  return out;
}

template <typename Scalar>
py::array_t<Scalar> advantages_impl(py::handle rewards_obj, py::handle group_size,
                                    py::handle group_ids, const GrpoOptions& options) {
  const auto rewards = require_typed<Scalar>(rewards_obj, "rewards", 1);
  const std::span<const Scalar> r(rewards.data(), static_cast<std::size_t>(rewards.size()));
  py::array_t<Scalar> out(rewards.size());
  const std::span<Scalar> a(out.mutable_data(), r.size());
  core::Result<void> done;
  if (!group_ids.is_none()) {
    const std::vector<std::int64_t> ids = group_indices(group_ids);
    const std::span<const std::int64_t> g(ids.data(), ids.size());
    py::gil_scoped_release release;
    done = rl::group_advantages<Scalar>(r, g, a, options);
  } else {
    if (PyIndex_Check(group_size.ptr()) == 0 || PyBool_Check(group_size.ptr()) != 0) {
      throw py::type_error("group_size must be an int, got " + type_name(group_size));
    }
    const auto g = group_size.cast<core::Index>();
    py::gil_scoped_release release;
    done = rl::group_advantages<Scalar>(r, g, a, options);
  }
  if (!done) raise_failure("group_advantages", done.error());
  return out;
}

template <typename Scalar>
using RowMajor = rl::TokenMatrix<Scalar>;

template <typename Scalar>
Eigen::Map<const RowMajor<Scalar>> as_matrix(const py::array_t<Scalar, py::array::c_style>& a) {
  return {a.data(), static_cast<core::Index>(a.shape(0)), static_cast<core::Index>(a.shape(1))};
}

template <typename Scalar>
py::dict loss_impl(py::handle logp_obj, py::handle old_obj, py::handle mask_obj, py::handle adv_obj,
                   py::handle ref_obj, py::handle num_items, bool with_grad,
                   const GrpoOptions& options) {
  const auto logp = require_typed<Scalar>(logp_obj, "logp", 2);
  const auto old_logp = require_typed<Scalar>(old_obj, "old_logp", 2);
  // A boolean padding mask (what frameworks keep) is taken as 0 / 1 of logp's dtype.
  py::handle mask_source = mask_obj;
  py::object converted;
  if (is_array_like(mask_obj) && require_array(mask_obj, "mask").dtype().kind() == 'b') {
    converted = require_array(mask_obj, "mask").attr("astype")(py::dtype::of<Scalar>());
    mask_source = converted;
  }
  const auto mask = require_typed<Scalar>(mask_source, "mask", 2);
  const auto adv = require_typed<Scalar>(adv_obj, "advantages", 1);
  std::optional<py::array_t<Scalar, py::array::c_style>> ref;
  if (!ref_obj.is_none()) ref = require_typed<Scalar>(ref_obj, "ref_logp", 2);
  std::optional<Scalar> items;
  if (!num_items.is_none()) items = num_items.cast<Scalar>();

  const RowMajor<Scalar> no_ref;
  const auto ref_map =
      ref ? as_matrix<Scalar>(*ref) : Eigen::Map<const RowMajor<Scalar>>(no_ref.data(), 0, 0);
  const rl::GrpoBatch<Scalar> batch{
      as_matrix<Scalar>(logp),
      as_matrix<Scalar>(old_logp),
      ref_map,
      as_matrix<Scalar>(mask),
      std::span<const Scalar>(adv.data(), static_cast<std::size_t>(adv.size())),
      items};
  py::object grad = py::none();
  core::Result<rl::GrpoLoss<Scalar>> result = rl::GrpoLoss<Scalar>{};
  if (with_grad) {
    py::array_t<Scalar> g({logp.shape(0), logp.shape(1)});
    Eigen::Map<RowMajor<Scalar>> g_map(g.mutable_data(), static_cast<core::Index>(logp.shape(0)),
                                       static_cast<core::Index>(logp.shape(1)));
    {
      py::gil_scoped_release release;
      result = rl::grpo_loss<Scalar>(batch, options, g_map);
    }
    grad = g;
  } else {
    py::gil_scoped_release release;
    result = rl::grpo_loss<Scalar>(batch, options);
  }
  if (!result) raise_failure("grpo_loss", result.error());
  py::dict out;
  out["loss"] = static_cast<double>(result->loss);
  out["policy_loss"] = static_cast<double>(result->policy_loss);
  out["kl"] = static_cast<double>(result->kl);
  out["clip_fraction"] = static_cast<double>(result->clip_fraction);
  out["tokens"] = static_cast<long long>(result->tokens);
  out["grad"] = grad;
  return out;
}

}  // namespace

void bind_grpo(py::module_& m) {
  py::class_<GrpoOptions>(
      m, "GrpoOptions",
      "Every setting of GRPO advantages and loss, with grpo.json's names and defaults "
      "(std, adv_eps, scale, clip_low, clip_high, kl_coef, kl, loss_type, max_len, importance, "
      "clip_ratio_c, log_ratio_clamp).")
      .def(py::init(
               [](const py::kwargs& kwargs) { return grpo_options_with(GrpoOptions{}, kwargs); }),
           "GrpoOptions(**settings): the defaults with the given settings (grpo.json's keys and "
           "values).")
      .def_static(
          "load",
          [](const std::filesystem::path& file) {
            return rl::grpo_options_from_json(core::read_json_file(file), file.string());
          },
          py::arg("file"), "Reads grpo.json; raises lrft.FileError naming the file and the field.")
      .def("replace", &grpo_options_with, "A copy with the given settings changed.")
      .def(
          "to_dict", [](const GrpoOptions& o) { return from_json(rl::to_json(o)); },
          "The settings as grpo.json's dict.")
      .def_property_readonly("std",
                             [](const GrpoOptions& o) { return std::string(rl::to_string(o.std)); })
      .def_readonly("adv_eps", &GrpoOptions::adv_eps)
      .def_property_readonly(
          "scale", [](const GrpoOptions& o) { return std::string(rl::to_string(o.scale)); })
      .def_readonly("clip_low", &GrpoOptions::clip_low)
      .def_readonly("clip_high", &GrpoOptions::clip_high)
      .def_readonly("kl_coef", &GrpoOptions::kl_coef)
      .def_property_readonly("kl",
                             [](const GrpoOptions& o) { return std::string(rl::to_string(o.kl)); })
      .def_property_readonly(
          "loss_type", [](const GrpoOptions& o) { return std::string(rl::to_string(o.loss_type)); })
      .def_property_readonly("max_len",
                             [](const GrpoOptions& o) -> py::object {
                               return o.max_len ? py::object(py::int_(*o.max_len))
                                                : py::object(py::none());
                             })
      .def_property_readonly(
          "importance",
          [](const GrpoOptions& o) { return std::string(rl::to_string(o.importance)); },
          "'token', 'sequence_sum' or 'sequence_mean' (given as 'sequence', TRL's GSPO spelling).")
      .def_readonly("clip_ratio_c", &GrpoOptions::clip_ratio_c,
                    "verl's dual clip c, or None (off).")
      .def_readonly("log_ratio_clamp", &GrpoOptions::log_ratio_clamp,
                    "The log-ratio clamp L, or None (off).")
      .def("__eq__",
           [](const GrpoOptions& a, py::handle b) {
             return py::isinstance<GrpoOptions>(b) &&
                    rl::to_json(a) == rl::to_json(b.cast<GrpoOptions>());
           })
      .def("__hash__",
           [](const GrpoOptions& o) { return py::hash(py::str(rl::to_json(o).dump())); })
      .def(py::pickle([](const GrpoOptions& o) { return py::make_tuple(rl::to_json(o).dump()); },
                      [](const py::tuple& t) {
                        return rl::grpo_options_from_json(
                            nlohmann::json::parse(t[0].cast<std::string>()), "GrpoOptions");
                      }))
      .def("__repr__",
           [](const GrpoOptions& o) { return "GrpoOptions(" + rl::to_json(o).dump() + ")"; });

  m.def(
      "group_advantages",
      [](py::handle rewards, py::handle group_size, py::handle group_ids, py::handle options,
         const py::kwargs& kwargs) {
        if (group_size.is_none() == group_ids.is_none()) {
          throw py::type_error(
              "group_advantages: pass exactly one of group_size (consecutive groups) and "
              "group_ids");
        }
        const GrpoOptions o = call_options(options, kwargs);
        const auto a = require_array(rewards, "rewards");
        if (a.dtype().is(py::dtype::of<float>()))
          return py::object(advantages_impl<float>(rewards, group_size, group_ids, o));
        if (a.dtype().is(py::dtype::of<double>()))
          return py::object(advantages_impl<double>(rewards, group_size, group_ids, o));
        throw py::type_error("rewards must have dtype float64 or float32, got " +
                             std::string(py::str(a.dtype())));
      },
      py::arg("rewards"), py::arg("group_size") = py::none(), py::kw_only(),
      py::arg("group_ids") = py::none(), py::arg("options") = py::none(),
      "Group-relative advantages (r - group mean) / (std + adv_eps) of a 1-D float64 / float32 "
      "array: groups "
      "of group_size consecutive completions (TRL's layout), or completions sharing a group id "
      "(group_ids: "
      "integers, or verl's uid strings). "
      "Settings from options and/or keyword arguments (std, adv_eps, scale). Raises ValueError on "
      "a "
      "non-finite reward or groups that do not fit.");

  m.def(
      "grpo_loss",
      [](py::handle logp, py::handle old_logp, py::handle mask, py::handle advantages,
         py::handle ref_logp, py::handle options, py::handle num_items_in_batch, bool with_grad,
         const py::kwargs& kwargs) {
        const GrpoOptions o = call_options(options, kwargs);
        const auto a = require_array(logp, "logp");
        if (a.dtype().is(py::dtype::of<float>())) {
          return loss_impl<float>(logp, old_logp, mask, advantages, ref_logp, num_items_in_batch,
                                  with_grad, o);
        }
        if (a.dtype().is(py::dtype::of<double>())) {
          return loss_impl<double>(logp, old_logp, mask, advantages, ref_logp, num_items_in_batch,
                                   with_grad, o);
        }
        throw py::type_error("logp must have dtype float64 or float32, got " +
                             std::string(py::str(a.dtype())));
      },
      py::arg("logp"), py::arg("old_logp"), py::arg("mask"), py::arg("advantages"),
      py::arg("ref_logp") = py::none(), py::kw_only(), py::arg("options") = py::none(),
      py::arg("num_items_in_batch") = py::none(), py::arg("with_grad") = true,
      "The GRPO loss of N completions padded to T tokens: logp, old_logp, mask (and ref_logp when "
      "kl_coef > 0) "
      "are N x T arrays of one dtype (mask may be bool), advantages has N. Returns a dict with "
      "loss, "
      "policy_loss, kl, clip_fraction, tokens and grad (N x T d loss / d logp, 0 at padding; None "
      "without "
      "with_grad). Settings from options and/or keyword arguments (loss_type, kl, kl_coef, "
      "clip_low, ...).");
}

}  // namespace lrft::python
