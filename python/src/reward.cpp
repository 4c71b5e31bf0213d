/// \file
/// lrft.LmMap, lrft.ProcessRewardOptions, lrft.ProcessReward (batch scoring into numpy arrays of
/// every term), lrft.format_check, and the reward functions for TRL's GRPOTrainer (TrlReward)
/// and verl's custom reward function (VerlReward: compute_score and its batched form).
///
/// Completions arrive as LM token ids (lists or integer arrays, mapped to action tokens with the
/// options' LmMap and eos) or as text in which action token k is NORA's `<robot_action_k>`.
/// Targets arrive as action-token ids, as such text, or as H x D normalized actions (encoded with
/// the tokenizer).

#include "common.hpp"
#include "tokenizer.hpp"

#include "lrft/core/json_io.hpp"
#include "lrft/core/parallel.hpp"
#include "lrft/reward/fast_decoder.hpp"
#include "lrft/reward/format_check.hpp"
#include "lrft/reward/process_reward.hpp"
#include "lrft/tokenizer/fast.hpp"

#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <array>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace lrft::python {

namespace {

using reward::LmMap;
using reward::ProcessRewardOptions;
using tokenizer::FastTokenizer;
using Reward = reward::ProcessReward<FastTokenizer>;

// ---------------------------------------------------------------------------------------------
// Options

/// The reward.json spelling of an LmMap (null for the identity).
nlohmann::json lm_map_json(const LmMap& map) {
  ProcessRewardOptions o;
  o.lm_map = map;
  return reward::to_json(o)["lm_map"];
}

/// `base` with keyword arguments applied (reward.json's keys; `lambda_` stands for `lambda`,
/// an LmMap object is accepted for lm_map), validated as reward.json is.
ProcessRewardOptions reward_options_with(const ProcessRewardOptions& base, const py::dict& kwargs) {
  nlohmann::json json = reward::to_json(base);
  for (auto it = json.begin(); it != json.end();) {
    it = it->is_null() ? json.erase(it) : std::next(it);
  }
  for (const auto& [key_obj, value] : kwargs) {
    std::string key = key_obj.cast<std::string>();
    if (key == "lambda_") key = "lambda";
    if (key == "lm_map" && py::isinstance<LmMap>(value)) {
      json[key] = lm_map_json(value.cast<LmMap>());
    } else {
      json[key] = to_json(value, key);
    }
    if (json[key].is_null()) json.erase(key);
  }
  try {
    return reward::process_reward_options_from_json(json, "ProcessRewardOptions");
  } catch (const core::FileError& e) {
    throw py::value_error(e.what());
  }
}

/// `options` (a ProcessRewardOptions or None) with the keyword arguments applied.
ProcessRewardOptions call_reward_options(py::handle options, const py::dict& kwargs) {
  ProcessRewardOptions base;
  if (!options.is_none()) {
    if (!py::isinstance<ProcessRewardOptions>(options)) {
      throw py::type_error("options must be a lrft.ProcessRewardOptions or None, got " + type_name(options));
    }
    base = options.cast<ProcessRewardOptions>();
  }
  return kwargs.empty() ? base : reward_options_with(base, kwargs);
}

std::shared_ptr<FastTokenizer> require_tokenizer(py::handle obj) {
  if (obj.is_none() || !py::isinstance<FastTokenizer>(obj)) {
    throw py::type_error("tokenizer must be a lrft.FastTokenizer, got " + type_name(obj));
  }
  return obj.cast<std::shared_ptr<FastTokenizer>>();
}

// ---------------------------------------------------------------------------------------------
// Completions and targets from Python values

/// The LM ids of a completion: its ids, or its text's action tokens mapped into the LM
/// vocabulary (ids that are no action token, and other text under strict_text, become -1, which
/// fails the format check as id_out_of_range).
core::TokenIds completion_lm_ids(py::handle obj, const std::string& name, const LmMap& map, std::size_t vocab,
                                 bool strict_text) {
  if (obj.is_none()) throw py::type_error(name + " must be token ids or text, got None");
  if (py::isinstance<py::str>(obj) || (py::isinstance<py::list>(obj) && py::len(obj) > 0 &&
                                       py::isinstance<py::dict>(py::reinterpret_borrow<py::list>(obj)[0]))) {
    core::TokenIds ids = parse_action_text(completion_text(obj, name), strict_text);
    for (auto& id : ids) {
      const bool in_table = map.kind() != LmMap::Kind::table || static_cast<std::size_t>(id) < map.table_values().size();
      id = (id >= 0 && static_cast<std::size_t>(id) < vocab && in_table) ? map.to_lm(id) : -1;
    }
    return ids;
  }
  return to_ids(obj, name);
}

/// A target as Python gave it: action-token ids (or text, parsed to them), or actions.
struct TargetSpec {
  bool is_actions = false;    ///< Actions (encoded by the tokenizer) rather than ids.
  core::TokenIds ids;         ///< Action-token ids (is_actions false).
  core::ActionChunk chunk;    ///< Normalized H x D actions (is_actions true).
};

/// How targets are read.
enum class TargetKind { automatic, ids, lm_ids, actions, text };

TargetKind target_kind(const std::string& kind) {
  if (kind == "auto") return TargetKind::automatic;
  if (kind == "ids") return TargetKind::ids;
  if (kind == "lm_ids") return TargetKind::lm_ids;
  if (kind == "actions") return TargetKind::actions;
  if (kind == "text") return TargetKind::text;
  throw py::value_error("target kind must be 'auto', 'ids', 'lm_ids', 'actions' or 'text', got '" + kind + "'");
}

/// Guesses what a target is from its Python type: str -> text; an integer array or a list of
/// ints -> ids; a 2-D numeric array, nested lists or an object array of rows -> actions.
TargetKind guess_kind(py::handle obj, const std::string& name) {
  if (py::isinstance<py::str>(obj)) return TargetKind::text;
  if (py::isinstance<py::array>(obj)) {
    const auto a = py::reinterpret_borrow<py::array>(obj);
    const char kind = a.dtype().kind();
    if ((kind == 'i' || kind == 'u') && a.ndim() == 1) return TargetKind::ids;
    if (kind == 'O' || a.ndim() == 2) return TargetKind::actions;
    throw py::type_error(name + ": cannot tell ids from actions in an array of dtype " + std::string(py::str(a.dtype())) +
                         " and " + std::to_string(a.ndim()) + " dimension(s); pass a 1-D integer array of ids or an "
                         "H x D array of actions");
  }
  if (py::isinstance<py::list>(obj) || py::isinstance<py::tuple>(obj)) {
    const auto seq = py::reinterpret_borrow<py::sequence>(obj);
    if (seq.size() == 0) return TargetKind::ids;
    const py::handle first = seq[0];
    if (py::isinstance<py::list>(first) || py::isinstance<py::tuple>(first) || py::isinstance<py::array>(first)) {
      return TargetKind::actions;
    }
    if (py::isinstance<py::float_>(first)) {
      throw py::type_error(name + " is a flat list of floats: pass target actions as H x D (nested lists or a 2-D "
                                  "array), or target ids as ints");
    }
    return TargetKind::ids;
  }
  throw py::type_error(name + " must be target ids, `<robot_action_k>` text or H x D actions, got " + type_name(obj));
}

TargetSpec target_spec(py::handle obj, const std::string& name, TargetKind kind, const LmMap& map,
                       std::optional<core::TokenId> eos, std::size_t vocab) {
  if (obj.is_none()) throw py::type_error(name + " must be target ids, text or actions, got None");
  if (kind == TargetKind::automatic) kind = guess_kind(obj, name);
  TargetSpec spec;
  switch (kind) {
    case TargetKind::actions:
      spec.is_actions = true;
      spec.chunk = to_chunk_lenient(obj, name);
      break;
    case TargetKind::text:
      spec.ids = parse_action_text(completion_text(obj, name), true);
      break;
    case TargetKind::lm_ids: {
      const core::TokenIds lm = to_ids(obj, name);
      if (auto r = reward::to_action_ids(lm, map, eos, vocab, spec.ids); !r) {
        throw py::value_error(name + ": " + r.error().message);
      }
      break;
    }
    case TargetKind::ids:
    case TargetKind::automatic: spec.ids = to_ids(obj, name); break;
  }
  return spec;
}

// ---------------------------------------------------------------------------------------------
// Scoring

/// The process reward bound to Python: the reward and the tokenizer it decodes with.
struct PyProcessReward {
  std::shared_ptr<FastTokenizer> tokenizer;  ///< Kept alive for `reward`, which points at it.
  Reward reward;                             ///< The reward over *tokenizer.

  PyProcessReward(std::shared_ptr<FastTokenizer> t, ProcessRewardOptions options)
      : tokenizer(std::move(t)), reward(*tokenizer, std::move(options)) {}
};

/// Every term of a batch of completions.
struct Scores {
  std::vector<Reward::Breakdown> items;  ///< One per completion.

  /// The terms as numpy arrays (fcr, qacr, ctar, total, valid) and the error names.
  [[nodiscard]] py::dict to_python() const {
    const auto n = static_cast<py::ssize_t>(items.size());
    py::array_t<double> fcr(n), qacr(n), ctar(n), total(n);
    py::array_t<bool> valid(n);
    py::list errors(items.size());
    for (std::size_t i = 0; i < items.size(); ++i) {
      const auto& b = items[i];
      fcr.mutable_data()[i] = b.fcr;
      qacr.mutable_data()[i] = b.qacr;
      ctar.mutable_data()[i] = b.ctar;
      total.mutable_data()[i] = b.total;
      valid.mutable_data()[i] = b.valid;
      errors[i] = b.error ? py::object(py::str(std::string(core::to_string(*b.error)))) : py::object(py::none());
    }
    py::dict out;
    out["total"] = total;
    out["fcr"] = fcr;
    out["qacr"] = qacr;
    out["ctar"] = ctar;
    out["valid"] = valid;
    out["error"] = errors;
    return out;
  }
};

/// Targets decoded (or encoded) in parallel; ValueError naming the first that fails.
std::vector<Reward::Target> make_targets(const PyProcessReward& r, const std::vector<TargetSpec>& specs,
                                         py::handle shape_obj, bool ctar_against_actions, int threads) {
  const core::ChunkShape tokenizer_shape = r.tokenizer->shape();
  bool need_shape = false;
  for (const auto& s : specs) need_shape = need_shape || !s.is_actions;
  const core::ChunkShape shape = need_shape ? to_shape(shape_obj, tokenizer_shape, "targets") : core::ChunkShape{};
  for (std::size_t i = 0; i < specs.size(); ++i) {
    if (specs[i].is_actions && !shape_obj.is_none()) {
      const core::ChunkShape given = to_shape(shape_obj, {}, "targets");
      if (given.horizon != specs[i].chunk.rows() || given.dim != specs[i].chunk.cols()) {
        throw py::value_error("targets[" + std::to_string(i) + "] has shape (" + std::to_string(specs[i].chunk.rows()) +
                              ", " + std::to_string(specs[i].chunk.cols()) + "), shape is (" +
                              std::to_string(given.horizon) + ", " + std::to_string(given.dim) + ")");
      }
    }
  }
  std::vector<Reward::Target> targets(specs.size());
  std::vector<std::optional<std::string>> errors(specs.size());
  {
    py::gil_scoped_release release;
    const int workers = threads > 0 ? threads : core::default_thread_count();
    std::vector<Reward::Workspace> workspaces(static_cast<std::size_t>(workers));
    std::vector<FastTokenizer::Scratch> scratch(static_cast<std::size_t>(workers));
    core::parallel_for(
        static_cast<core::Index>(specs.size()),
        [&](core::Index b, int worker) {
          const auto i = static_cast<std::size_t>(b);
          const auto w = static_cast<std::size_t>(worker);
          const TargetSpec& s = specs[i];
          if (s.is_actions) {
            core::TokenIds ids;
            if (auto e = r.tokenizer->encode_into(s.chunk, ids, scratch[w]); !e) {
              errors[i] = "does not encode: " + e.error().message;
              return;
            }
            if (ctar_against_actions) {
              targets[i] = r.reward.make_target(std::move(ids), s.chunk);
              return;
            }
            auto t = r.reward.decode_target(ids, {s.chunk.rows(), s.chunk.cols()}, workspaces[w]);
            if (t) {
              targets[i] = std::move(*t);
            } else {
              errors[i] = "its encoding does not decode: " + t.error().message;
            }
            return;
          }
          auto t = r.reward.decode_target(s.ids, shape, workspaces[w]);
          if (t) {
            targets[i] = std::move(*t);
          } else {
            errors[i] = "does not decode: " + t.error().message;
          }
        },
        workers);
  }
  for (std::size_t i = 0; i < errors.size(); ++i) {
    if (errors[i]) throw py::value_error("target " + std::to_string(i) + " " + *errors[i]);
  }
  return targets;
}

Scores score_all(const PyProcessReward& r, const std::vector<Reward::Target>& targets,
                 const std::vector<core::TokenIds>& completions, int threads) {
  Scores scores;
  scores.items.resize(completions.size());
  py::gil_scoped_release release;
  r.reward.score_batch(targets, completions, scores.items, threads);
  return scores;
}

/// Converts a list of Python completions to LM ids.
std::vector<core::TokenIds> completions_from(const PyProcessReward& r, py::handle obj, const std::string& name,
                                             bool strict_text) {
  if (obj.is_none()) throw py::type_error(name + " must be a list of completions, got None");
  const bool object_array =
      py::isinstance<py::array>(obj) && py::reinterpret_borrow<py::array>(obj).dtype().kind() == 'O';
  if (!py::isinstance<py::list>(obj) && !py::isinstance<py::tuple>(obj) && !object_array) {
    throw py::type_error(name + " must be a list of completions (token-id lists or text), got " + type_name(obj));
  }
  std::vector<core::TokenIds> out;
  std::size_t i = 0;
  for (const py::handle c : obj) {
    out.push_back(completion_lm_ids(c, name + "[" + std::to_string(i++) + "]", r.reward.options().lm_map,
                                    r.tokenizer->vocab_size(), strict_text));
  }
  return out;
}

/// Converts a list (or an N x H x D array) of Python targets.
std::vector<TargetSpec> targets_from(const PyProcessReward& r, py::handle obj, const std::string& name, TargetKind kind) {
  if (obj.is_none()) throw py::type_error(name + " must be a list of targets, got None");
  std::vector<TargetSpec> out;
  const auto& o = r.reward.options();
  if (py::isinstance<py::array>(obj)) {
    const auto a = py::reinterpret_borrow<py::array>(obj);
    if (a.ndim() == 3 && a.dtype().kind() != 'O') {
      for (py::ssize_t i = 0; i < a.shape(0); ++i) {
        TargetSpec s;
        s.is_actions = true;
        s.chunk = to_chunk_lenient(a[py::int_(i)], name + "[" + std::to_string(i) + "]");
        out.push_back(std::move(s));
      }
      return out;
    }
  }
  if (!py::isinstance<py::list>(obj) && !py::isinstance<py::tuple>(obj) && !py::isinstance<py::array>(obj)) {
    throw py::type_error(name + " must be a list of targets (ids, text or H x D actions) or an N x H x D array, got " +
                         type_name(obj));
  }
  std::size_t i = 0;
  for (const py::handle t : obj) {
    out.push_back(target_spec(t, name + "[" + std::to_string(i++) + "]", kind, o.lm_map, o.eos_id, r.tokenizer->vocab_size()));
  }
  return out;
}

/// Which term a reward function returns.
std::size_t component_index(const std::string& component) {
  static constexpr std::array<const char*, 4> kNames = {"total", "fcr", "qacr", "ctar"};
  for (std::size_t i = 0; i < kNames.size(); ++i) {
    if (component == kNames[i]) return i;
  }
  throw py::value_error("component must be 'total', 'fcr', 'qacr' or 'ctar', got '" + component + "'");
}

double component_of(const Reward::Breakdown& b, std::size_t component) {
  switch (component) {
    case 1: return b.fcr;
    case 2: return b.qacr;
    case 3: return b.ctar;
    default: return b.total;
  }
}

// ---------------------------------------------------------------------------------------------
// TRL and verl

/// Settings shared by the TRL and verl reward functions.
struct AdapterSettings {
  py::object shape = py::none();   ///< (H, D) for id / text targets; None: the tokenizer's.
  std::size_t component = 0;       ///< Which term is returned (0 total, 1 fcr, 2 qacr, 3 ctar).
  bool strict_text = true;         ///< Other text than action tokens fails the format check.
  bool ctar_against_actions = false;  ///< CTAR against target actions rather than their decoded encoding.
  TargetKind target_kind = TargetKind::automatic;  ///< How targets are read.
  int threads = 0;                 ///< Workers (0: all cores).
};

/// A reward function for TRL's GRPOTrainer: reward_funcs=[TrlReward(...)].
struct TrlReward {
  PyProcessReward reward;        ///< The process reward.
  AdapterSettings settings;      ///< Shared settings.
  std::optional<std::string> target_column;  ///< The keyword column of targets; None: auto.
  bool use_completion_ids = false;  ///< Score TRL's completion_ids rather than completions.
  std::string name;              ///< Reported as __name__ (TRL logs rewards/<name>).
  py::object last = py::none();  ///< The last call's terms (a dict of arrays).

  /// Scores `completions` against the targets in kwargs[target column], one per completion.
  py::list call(const py::args& args, const py::kwargs& kwargs) {
    py::object completions = py::none();
    if (kwargs.contains("completions")) completions = kwargs["completions"];
    if (args.size() == 1 && completions.is_none()) completions = args[0];
    if (args.size() == 2 && completions.is_none()) completions = args[1];  // (prompts, completions)
    if (args.size() > 2) throw py::type_error(name + ": expected (completions, **kwargs)");
    if (use_completion_ids) {
      if (!kwargs.contains("completion_ids")) {
        throw py::type_error(name + ": use_completion_ids=True but the call has no completion_ids keyword");
      }
      completions = kwargs["completion_ids"];
    }
    if (completions.is_none()) throw py::type_error(name + ": completions is missing or None");
    std::string column;
    if (target_column) {
      column = *target_column;
    } else {
      for (const char* c : {"target_ids", "target_actions", "target_text"}) {
        if (kwargs.contains(c)) {
          column = c;
          break;
        }
      }
      if (column.empty()) {
        throw py::type_error(name + ": no target column among the keyword arguments (expected a dataset column "
                                    "named target_ids, target_actions or target_text, or pass target_column=...)");
      }
    }
    if (!kwargs.contains(column.c_str())) {
      throw py::type_error(name + ": the keyword argument '" + column + "' (the target column) is missing");
    }
    const py::object column_values = kwargs[column.c_str()];
    TargetKind kind = settings.target_kind;
    if (kind == TargetKind::automatic && !target_column) {
      kind = column == "target_ids" ? TargetKind::ids : column == "target_actions" ? TargetKind::actions : TargetKind::text;
    }
    const std::vector<core::TokenIds> lm = completions_from(reward, completions, "completions", settings.strict_text);
    const std::vector<TargetSpec> specs = targets_from(reward, column_values, column, kind);
    if (specs.size() != lm.size()) {
      throw py::value_error(name + ": " + std::to_string(lm.size()) + " completions but " + std::to_string(specs.size()) +
                            " values in the column '" + column + "'");
    }
    if (lm.empty()) return py::list();
    const auto targets = make_targets(reward, specs, settings.shape, settings.ctar_against_actions, settings.threads);
    const Scores scores = score_all(reward, targets, lm, settings.threads);
    last = scores.to_python();
    py::list out(scores.items.size());
    for (std::size_t i = 0; i < scores.items.size(); ++i) out[i] = component_of(scores.items[i], settings.component);
    return out;
  }
};

/// verl's custom reward function: compute_score for one sample, compute_score_batch for a batch.
struct VerlReward {
  PyProcessReward reward;    ///< The process reward.
  AdapterSettings settings;  ///< Shared settings.
  bool return_dict = false;  ///< Return {"score", "fcr", "qacr", "ctar", "valid"} instead of a float.

  [[nodiscard]] py::object result(const Reward::Breakdown& b) const {
    const double score = component_of(b, settings.component);
    if (!return_dict) return py::float_(score);
    py::dict d;
    d["score"] = score;
    d["fcr"] = static_cast<double>(b.fcr);
    d["qacr"] = static_cast<double>(b.qacr);
    d["ctar"] = static_cast<double>(b.ctar);
    d["valid"] = b.valid;
    return d;
  }

  py::list batch(py::handle solutions, py::handle ground_truths) {
    const std::vector<core::TokenIds> lm = completions_from(reward, solutions, "solution_strs", settings.strict_text);
    const std::vector<TargetSpec> specs = targets_from(reward, ground_truths, "ground_truths", settings.target_kind);
    if (specs.size() != lm.size()) {
      throw py::value_error("compute_score_batch: " + std::to_string(lm.size()) + " solution_strs but " +
                            std::to_string(specs.size()) + " ground_truths");
    }
    py::list out(lm.size());
    if (lm.empty()) return out;
    const auto targets = make_targets(reward, specs, settings.shape, settings.ctar_against_actions, settings.threads);
    const Scores scores = score_all(reward, targets, lm, settings.threads);
    for (std::size_t i = 0; i < scores.items.size(); ++i) out[i] = result(scores.items[i]);
    return out;
  }

  py::object single(py::handle solution, py::handle ground_truth) {
    py::list solutions;
    solutions.append(solution);
    py::list truths;
    truths.append(ground_truth);
    return batch(solutions, truths)[0];
  }
};

AdapterSettings adapter_settings(py::object shape, const std::string& component, bool strict_text,
                                 const std::string& ctar_against, const std::string& target_kind_name, int threads) {
  AdapterSettings s;
  if (!shape.is_none()) (void)to_shape(shape, {}, "shape");
  s.shape = std::move(shape);
  s.component = component_index(component);
  s.strict_text = strict_text;
  if (ctar_against != "decoded" && ctar_against != "actions") {
    throw py::value_error("ctar_against must be 'decoded' or 'actions', got '" + ctar_against + "'");
  }
  s.ctar_against_actions = ctar_against == "actions";
  s.target_kind = target_kind(target_kind_name);
  s.threads = threads;
  return s;
}

/// Splits a constructor's kwargs: those that are process-reward options are returned.
py::dict option_kwargs(const py::kwargs& kwargs) {
  py::dict out;
  for (const auto& [k, v] : kwargs) out[k] = v;
  return out;
}

}  // namespace

void bind_reward(py::module_& m) {
  py::class_<LmMap>(m, "LmMap",
                    "Where action tokens live in a language model's vocabulary: identity, offset (NORA: "
                    "151665 + k), from_end (pi0-FAST: vocab_size - 1 - skip - k) or a table.")
      .def(py::init<>(), "The identity map (completions hold action-token ids).")
      .def_static("identity", [] { return LmMap(); }, "The identity map.")
      .def_static("offset", &LmMap::offset, py::arg("offset"), "Action token k is LM id offset + k (NORA: 151665).")
      .def_static("from_end", &LmMap::from_end, py::arg("vocab_size"), py::arg("skip") = 128,
                  "Action token k is LM id vocab_size - 1 - skip - k (openpi pi0-FAST on PaliGemma).")
      .def_static(
          "table", [](py::handle ids) { return LmMap::table(to_ids(ids, "table")); }, py::arg("table"),
          "Action token k is LM id table[k].")
      .def_property_readonly("kind", [](const LmMap& map) {
        switch (map.kind()) {
          case LmMap::Kind::identity: return "identity";
          case LmMap::Kind::offset: return "offset";
          case LmMap::Kind::from_end: return "from_end";
          case LmMap::Kind::table: return "table";
        }
        return "identity";
      })
      .def(
          "to_action",
          [](const LmMap& map, core::TokenId lm_id, std::size_t action_vocab) -> py::object {
            const core::TokenId k = map.to_action(lm_id, action_vocab);
            return k < 0 ? py::object(py::none()) : py::object(py::int_(k));
          },
          py::arg("lm_id"), py::arg("action_vocab"), "The action token of an LM id, or None when it maps to none.")
      .def("to_lm", &LmMap::to_lm, py::arg("action_id"), "The LM id of action token k.")
      .def("to_dict", [](const LmMap& map) { return from_json(lm_map_json(map)); }, "reward.json's lm_map value.")
      .def("__repr__", [](const LmMap& map) { return "LmMap(" + lm_map_json(map).dump() + ")"; });

  py::class_<ProcessRewardOptions>(
      m, "ProcessRewardOptions",
      "Every setting of the process reward, with reward.json's names and defaults: alpha 5, beta 0.8, "
      "omega 0.7, lambda 0.1 (pass lambda_ or **{'lambda': x}), pose_dims, gripper_dims, gripper_threshold, "
      "lm_map (an LmMap or reward.json's dict), eos_id, strict_utf8.")
      .def(py::init([](const py::kwargs& kwargs) { return reward_options_with(ProcessRewardOptions{}, kwargs); }))
      .def_static(
          "load",
          [](const std::filesystem::path& file) {
            return reward::process_reward_options_from_json(core::read_json_file(file), file.string());
          },
          py::arg("file"), "Reads reward.json; raises lrft.FileError naming the file and the field.")
      .def(
          "replace", [](const ProcessRewardOptions& o, const py::kwargs& kwargs) { return reward_options_with(o, kwargs); },
          "A copy with the given settings changed.")
      .def("to_dict", [](const ProcessRewardOptions& o) { return from_json(reward::to_json(o)); })
      .def_readonly("alpha", &ProcessRewardOptions::alpha)
      .def_readonly("beta", &ProcessRewardOptions::beta)
      .def_readonly("omega", &ProcessRewardOptions::omega)
      .def_readonly("lambda_", &ProcessRewardOptions::lambda)
      .def_readonly("pose_dims", &ProcessRewardOptions::pose_dims)
      .def_readonly("gripper_dims", &ProcessRewardOptions::gripper_dims)
      .def_readonly("gripper_threshold", &ProcessRewardOptions::gripper_threshold)
      .def_readonly("lm_map", &ProcessRewardOptions::lm_map)
      .def_readonly("eos_id", &ProcessRewardOptions::eos_id)
      .def_readonly("strict_utf8", &ProcessRewardOptions::strict_utf8)
      .def("__repr__", [](const ProcessRewardOptions& o) { return "ProcessRewardOptions(" + reward::to_json(o).dump() + ")"; });

  m.def(
      "format_check",
      [](py::handle tokenizer_obj, py::handle completion, py::handle shape_obj, py::handle lm_map, py::handle eos_id,
         const std::string& mode, bool strict_text) {
        const auto t = require_tokenizer(tokenizer_obj);
        const LmMap map = lm_map.is_none() ? LmMap() : lm_map.cast<LmMap>();
        const std::optional<core::TokenId> eos = optional_id(eos_id, "eos_id");
        const core::ChunkShape shape = to_shape(shape_obj, t->shape(), "format_check");
        const core::TokenIds lm = completion_lm_ids(completion, "completion", map, t->vocab_size(), strict_text);
        core::TokenIds action;
        if (auto r = reward::to_action_ids(lm, map, eos, t->vocab_size(), action); !r) return FormatCheck::from(r);
        FastTokenizer::Scratch scratch;
        return FormatCheck::from(t->check(action, shape, scratch, decode_options(mode)));
      },
      py::arg("tokenizer"), py::arg("completion"), py::arg("shape") = py::none(), py::kw_only(),
      py::arg("lm_map") = py::none(), py::arg("eos_id") = py::none(), py::arg("mode") = "strict",
      py::arg("strict_text") = true,
      "The format check (FCR) of one completion: LM ids mapped to action tokens with lm_map (stopping at "
      "eos_id), or `<robot_action_k>` text; then the tokenizer's check. Returns a FormatCheck.");

  m.def(
      "format_check_batch",
      [](py::handle tokenizer_obj, py::handle completions, py::handle shape_obj, py::handle lm_map, py::handle eos_id,
         const std::string& mode, bool strict_text, int threads) {
        const auto t = require_tokenizer(tokenizer_obj);
        const LmMap map = lm_map.is_none() ? LmMap() : lm_map.cast<LmMap>();
        const std::optional<core::TokenId> eos = optional_id(eos_id, "eos_id");
        const core::ChunkShape shape = to_shape(shape_obj, t->shape(), "format_check_batch");
        const tokenizer::DecodeOptions options = decode_options(mode);
        if (completions.is_none() || (!py::isinstance<py::list>(completions) && !py::isinstance<py::tuple>(completions))) {
          throw py::type_error("completions must be a list of completions, got " + type_name(completions));
        }
        std::vector<core::TokenIds> lm;
        std::size_t i = 0;
        for (const py::handle c : completions) {
          lm.push_back(completion_lm_ids(c, "completions[" + std::to_string(i++) + "]", map, t->vocab_size(), strict_text));
        }
        const auto n = static_cast<py::ssize_t>(lm.size());
        py::array_t<bool> valid(n);
        bool* ok = valid.mutable_data();
        std::vector<std::optional<core::Errc>> codes(lm.size());
        {
          py::gil_scoped_release release;
          const int workers = threads > 0 ? threads : core::default_thread_count();
          std::vector<FastTokenizer::Scratch> scratch(static_cast<std::size_t>(workers));
          std::vector<core::TokenIds> action(static_cast<std::size_t>(workers));
          core::parallel_for(
              static_cast<core::Index>(n),
              [&](core::Index k, int worker) {
                const auto w = static_cast<std::size_t>(worker);
                auto r = reward::to_action_ids(lm[static_cast<std::size_t>(k)], map, eos, t->vocab_size(), action[w]);
                if (r) r = t->check(action[w], shape, scratch[w], options);
                ok[k] = r.has_value();
                if (!r) codes[static_cast<std::size_t>(k)] = r.error().code;
              },
              workers);
        }
        py::list errors(lm.size());
        for (std::size_t k = 0; k < codes.size(); ++k) {
          errors[k] = codes[k] ? py::object(py::str(std::string(core::to_string(*codes[k])))) : py::object(py::none());
        }
        return py::make_tuple(valid, errors);
      },
      py::arg("tokenizer"), py::arg("completions"), py::arg("shape") = py::none(), py::kw_only(),
      py::arg("lm_map") = py::none(), py::arg("eos_id") = py::none(), py::arg("mode") = "strict",
      py::arg("strict_text") = true, py::arg("threads") = 0,
      "format_check over a list of completions without the GIL: (valid, errors), a bool array and a list of "
      "error codes (None where valid).");

  py::class_<PyProcessReward>(m, "ProcessReward",
                              "The LifeLong-RFT process reward r = omega QACR + (1 - omega) CTAR + lambda FCR over "
                              "a FastTokenizer.")
      .def(py::init([](py::handle tokenizer, py::handle options, const py::kwargs& kwargs) {
             return PyProcessReward(require_tokenizer(tokenizer), call_reward_options(options, option_kwargs(kwargs)));
           }),
           py::arg("tokenizer"), py::arg("options") = py::none(),
           "ProcessReward(tokenizer, options=None, **settings): settings as ProcessRewardOptions takes them.")
      .def_property_readonly("options", [](const PyProcessReward& r) { return r.reward.options(); })
      .def_property_readonly("tokenizer", [](const PyProcessReward& r) { return r.tokenizer; })
      .def(
          "score_batch",
          [](const PyProcessReward& r, py::handle targets, py::handle completions, py::handle shape,
             const std::string& target_kind_name, const std::string& ctar_against, bool strict_text, int threads) {
            const AdapterSettings s = adapter_settings(py::reinterpret_borrow<py::object>(shape), "total", strict_text,
                                                       ctar_against, target_kind_name, threads);
            const std::vector<TargetSpec> specs = targets_from(r, targets, "targets", s.target_kind);
            const std::vector<core::TokenIds> lm = completions_from(r, completions, "completions", strict_text);
            if (specs.empty() || lm.empty()) throw py::value_error("score_batch: empty batch");
            if (lm.size() % specs.size() != 0) {
              throw py::value_error("score_batch: " + std::to_string(lm.size()) +
                                    " completions do not form equal groups for " + std::to_string(specs.size()) +
                                    " targets");
            }
            const auto made = make_targets(r, specs, shape, s.ctar_against_actions, threads);
            return score_all(r, made, lm, threads).to_python();
          },
          py::arg("targets"), py::arg("completions"), py::arg("shape") = py::none(), py::kw_only(),
          py::arg("target_kind") = "auto", py::arg("ctar_against") = "actions", py::arg("strict_text") = true,
          py::arg("threads") = 0,
          "Scores B targets x G completions (prompt-major: completions[b * G + g] answers targets[b]) without the "
          "GIL. targets: action-token id lists, `<robot_action_k>` text, H x D actions, or an N x H x D array; "
          "completions: LM id lists or text. Returns a dict of numpy arrays total, fcr, qacr, ctar (float64) and "
          "valid (bool), and error (a list of error codes, None where valid).")
      .def(
          "score",
          [](const PyProcessReward& r, py::handle target, py::handle completion, py::handle shape,
             const std::string& target_kind_name, const std::string& ctar_against, bool strict_text) {
            const AdapterSettings s = adapter_settings(py::reinterpret_borrow<py::object>(shape), "total", strict_text,
                                                       ctar_against, target_kind_name, 1);
            std::vector<TargetSpec> specs;
            specs.push_back(target_spec(target, "target", s.target_kind, r.reward.options().lm_map,
                                        r.reward.options().eos_id, r.tokenizer->vocab_size()));
            std::vector<core::TokenIds> lm;
            lm.push_back(completion_lm_ids(completion, "completion", r.reward.options().lm_map, r.tokenizer->vocab_size(),
                                           strict_text));
            const auto made = make_targets(r, specs, shape, s.ctar_against_actions, 1);
            const Scores scores = score_all(r, made, lm, 1);
            const auto& b = scores.items[0];
            py::dict out;
            out["total"] = static_cast<double>(b.total);
            out["fcr"] = static_cast<double>(b.fcr);
            out["qacr"] = static_cast<double>(b.qacr);
            out["ctar"] = static_cast<double>(b.ctar);
            out["valid"] = b.valid;
            out["error"] = b.error ? py::object(py::str(std::string(core::to_string(*b.error)))) : py::object(py::none());
            return out;
          },
          py::arg("target"), py::arg("completion"), py::arg("shape") = py::none(), py::kw_only(),
          py::arg("target_kind") = "auto", py::arg("ctar_against") = "actions", py::arg("strict_text") = true,
          "Scores one completion against one target: a dict of floats total, fcr, qacr, ctar, valid and error.");

  py::class_<TrlReward>(m, "TrlReward",
                        "A reward function for TRL's GRPOTrainer(reward_funcs=[...]): called as "
                        "f(completions=..., completion_ids=..., **dataset_columns), returns one float per completion.")
      .def(py::init([](py::handle tokenizer, py::handle options, py::object target_column, py::object shape,
                       const std::string& component, const std::string& name, bool use_completion_ids,
                       bool strict_text, const std::string& ctar_against, const std::string& target_kind_name,
                       int threads, const py::kwargs& kwargs) {
             TrlReward r{PyProcessReward(require_tokenizer(tokenizer), call_reward_options(options, option_kwargs(kwargs))),
                         adapter_settings(std::move(shape), component, strict_text, ctar_against, target_kind_name, threads),
                         std::nullopt, use_completion_ids, name};
             if (!target_column.is_none()) r.target_column = target_column.cast<std::string>();
             if (r.name.empty()) r.name = component == "total" ? "lrft_process_reward" : "lrft_" + component;
             return r;
           }),
           py::arg("tokenizer"), py::arg("options") = py::none(), py::kw_only(), py::arg("target_column") = py::none(),
           py::arg("shape") = py::none(), py::arg("component") = "total", py::arg("name") = "",
           py::arg("use_completion_ids") = false, py::arg("strict_text") = true, py::arg("ctar_against") = "actions",
           py::arg("target_kind") = "auto", py::arg("threads") = 1,
           "TrlReward(tokenizer, options=None, *, target_column=None, shape=None, component='total', name='', "
           "use_completion_ids=False, strict_text=True, ctar_against='actions', target_kind='auto', threads=1, "
           "**settings). Targets come from the dataset column target_column, or the first of target_ids "
           "(action-token ids), target_actions (H x D normalized actions) and target_text (`<robot_action_k>` "
           "text) present.")
      .def("__call__", &TrlReward::call, "Scores completions against the targets of the keyword columns.")
      // `__name__` (which TRL logs as rewards/<name>) cannot be a property: assigning one to the
      // class would rename the class. Instance lookup falls back to __getattr__, which has it.
      .def("__getattr__",
           [](const TrlReward& r, const std::string& attr) -> py::object {
             if (attr == "__name__") return py::str(r.name);
             throw py::attribute_error("'TrlReward' object has no attribute '" + attr + "'");
           })
      .def_property_readonly("last", [](const TrlReward& r) { return r.last; },
                             "The last call's terms: a dict of numpy arrays (total, fcr, qacr, ctar, valid, error).")
      .def_property_readonly("options", [](const TrlReward& r) { return r.reward.reward.options(); });

  // verl's compute_score(data_source, solution_str, ground_truth, extra_info=None); served both
  // as compute_score and as the object's __call__. data_source and extra_info are not used.
  const auto verl_single_score = [](VerlReward& r, py::handle /*data_source*/, py::handle solution_str,
                                    py::handle ground_truth, py::handle /*extra_info*/,
                                    const py::kwargs&) { return r.single(solution_str, ground_truth); };

  py::class_<VerlReward>(m, "VerlReward",
                         "verl's custom reward function: compute_score(data_source, solution_str, ground_truth, "
                         "extra_info=None) -> float, and compute_score_batch(data_sources, solution_strs, "
                         "ground_truths, extra_infos) -> list (for reward_model.reward_manager=batch).")
      .def(py::init([](py::handle tokenizer, py::handle options, py::object shape, const std::string& component,
                       bool return_dict, bool strict_text, const std::string& ctar_against,
                       const std::string& target_kind_name, int threads, const py::kwargs& kwargs) {
             return VerlReward{PyProcessReward(require_tokenizer(tokenizer), call_reward_options(options, option_kwargs(kwargs))),
                               adapter_settings(std::move(shape), component, strict_text, ctar_against, target_kind_name,
                                                threads),
                               return_dict};
           }),
           py::arg("tokenizer"), py::arg("options") = py::none(), py::kw_only(), py::arg("shape") = py::none(),
           py::arg("component") = "total", py::arg("return_dict") = false, py::arg("strict_text") = true,
           py::arg("ctar_against") = "actions", py::arg("target_kind") = "auto", py::arg("threads") = 1,
           "VerlReward(tokenizer, options=None, *, shape=None, component='total', return_dict=False, "
           "strict_text=True, ctar_against='actions', target_kind='auto', threads=1, **settings).")
      .def(
          "compute_score",
          verl_single_score,
          py::arg("data_source"), py::arg("solution_str"), py::arg("ground_truth"), py::arg("extra_info") = py::none(),
          "The reward of one response (text with `<robot_action_k>` tokens, or LM ids) against its ground truth "
          "(action-token ids, such text, or H x D actions).")
      .def(
          "__call__",
          verl_single_score,
          py::arg("data_source"), py::arg("solution_str"), py::arg("ground_truth"), py::arg("extra_info") = py::none(),
          "Same as compute_score.")
      .def(
          "compute_score_batch",
          [](VerlReward& r, py::handle data_sources, py::handle solution_strs, py::handle ground_truths,
             py::handle extra_infos, const py::kwargs&) {
            (void)extra_infos;
            if (!data_sources.is_none() && py::len(data_sources) != py::len(solution_strs)) {
              throw py::value_error("compute_score_batch: " + std::to_string(py::len(data_sources)) +
                                    " data_sources for " + std::to_string(py::len(solution_strs)) + " solution_strs");
            }
            return r.batch(solution_strs, ground_truths);
          },
          py::arg("data_sources"), py::arg("solution_strs"), py::arg("ground_truths"),
          py::arg("extra_infos") = py::none(),
          "The rewards of a batch, in parallel without the GIL (verl's BatchRewardManager calls it with these "
          "keyword arguments).")
      .def_property_readonly("options", [](const VerlReward& r) { return r.reward.reward.options(); });
}

}  // namespace lrft::python
