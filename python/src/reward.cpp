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
#include "lrft/reward/action_text.hpp"
#include "lrft/reward/fast_decoder.hpp"
#include "lrft/reward/format_check.hpp"
#include "lrft/reward/process_reward.hpp"
#include "lrft/tokenizer/fast.hpp"

#include <pybind11/stl.h>
#include <pybind11/stl/filesystem.h>

#include <array>
#include <limits>
#include <map>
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
      throw py::type_error("options must be a lrft.ProcessRewardOptions or None, got " +
                           type_name(options));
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

/// Where a completion given as ids ends, besides the options' eos_id (whose first occurrence
/// ends it): trailing pad ids are dropped, and with trailing_eos a last id that is no action
/// token is the end-of-sequence id the trainer kept (TRL keeps it in completion_ids) and is
/// dropped too. Text completions are read as they are.
struct IdEnd {
  std::optional<core::TokenId> pad_id;  ///< Trailing ids equal to it are padding.
  bool trailing_eos = true;             ///< A last non-action id ends the completion.

  /// Applies both rules to the LM ids of one completion.
  void apply(core::TokenIds& ids, const LmMap& map, std::size_t vocab) const {
    if (pad_id) {
      while (!ids.empty() && ids.back() == *pad_id) ids.pop_back();
    }
    if (trailing_eos && !ids.empty() && map.to_action(ids.back(), vocab) < 0) ids.pop_back();
  }
};

/// `base` with the settings pad_id and trailing_eos taken out of `kwargs` (removed from it).
IdEnd id_end_from(py::dict& kwargs, IdEnd base) {
  if (kwargs.contains("pad_id")) {
    base.pad_id = optional_id(kwargs["pad_id"], "pad_id");
    PyDict_DelItemString(kwargs.ptr(), "pad_id");
  }
  if (kwargs.contains("trailing_eos")) {
    const py::object v = kwargs["trailing_eos"];
    if (!PyBool_Check(v.ptr()))
      throw py::type_error("trailing_eos must be a bool, got " + type_name(v));
    base.trailing_eos = v.cast<bool>();
    PyDict_DelItemString(kwargs.ptr(), "trailing_eos");
  }
  return base;
}

/// Whether a completion is text (a str, or a conversational list of message dicts).
bool is_text_completion(py::handle obj) {
  return py::isinstance<py::str>(obj) ||
         (py::isinstance<py::list>(obj) && py::len(obj) > 0 &&
          py::isinstance<py::dict>(py::reinterpret_borrow<py::list>(obj)[0]));
}

/// The LM ids of a completion: its ids (ended as `end` says), or its text's action tokens
/// mapped into the LM vocabulary (ids that are no action token, and other text under
/// strict_text, become -1, which fails the format check as id_out_of_range).
core::TokenIds completion_lm_ids(py::handle obj, const std::string& name, const LmMap& map,
                                 std::size_t vocab, bool strict_text, const IdEnd& end = {}) {
  if (obj.is_none()) throw py::type_error(name + " must be token ids or text, got None");
  if (is_text_completion(obj)) {
    core::TokenIds ids = reward::parse_action_text(completion_text(obj, name), strict_text);
    for (auto& id : ids) {
      const bool in_table = map.kind() != LmMap::Kind::table ||
                            static_cast<std::size_t>(id) < map.table_values().size();
      id = (id >= 0 && static_cast<std::size_t>(id) < vocab && in_table) ? map.to_lm(id) : -1;
    }
    return ids;
  }
  core::TokenIds ids = to_ids(obj, name);
  end.apply(ids, map, vocab);
  return ids;
}

/// A target as Python gave it: action-token ids (or text, parsed to them), or actions.
struct TargetSpec {
  bool is_actions = false;  ///< Actions (encoded by the tokenizer) rather than ids.
  core::TokenIds ids;       ///< Action-token ids (is_actions false).
  core::ActionChunk chunk;  ///< Normalized H x D actions (is_actions true).
};

/// How targets are read.
enum class TargetKind { automatic, ids, lm_ids, actions, text };

TargetKind target_kind(const std::string& kind) {
  if (kind == "auto") return TargetKind::automatic;
  if (kind == "ids") return TargetKind::ids;
  if (kind == "lm_ids") return TargetKind::lm_ids;
  if (kind == "actions") return TargetKind::actions;
  if (kind == "text") return TargetKind::text;
  throw py::value_error("target kind must be 'auto', 'ids', 'lm_ids', 'actions' or 'text', got '" +
                        kind + "'");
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
    throw py::type_error(name + ": cannot tell ids from actions in an array of dtype " +
                         std::string(py::str(a.dtype())) + " and " + std::to_string(a.ndim()) +
                         " dimension(s); pass a 1-D integer array of ids or an "
                         "H x D array of actions");
  }
  if (py::isinstance<py::list>(obj) || py::isinstance<py::tuple>(obj)) {
    const auto seq = py::reinterpret_borrow<py::sequence>(obj);
    if (seq.size() == 0) return TargetKind::ids;
    const py::handle first = seq[0];
    if (py::isinstance<py::list>(first) || py::isinstance<py::tuple>(first) ||
        py::isinstance<py::array>(first)) {
      return TargetKind::actions;
    }
    if (py::isinstance<py::float_>(first)) {
      throw py::type_error(
          name +
          " is a flat list of floats: pass target actions as H x D (nested lists or a 2-D "
          "array), or target ids as ints");
    }
    return TargetKind::ids;
  }
  throw py::type_error(name +
                       " must be target ids, `<robot_action_k>` text or H x D actions, got " +
                       type_name(obj));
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
      spec.ids = reward::parse_action_text(completion_text(obj, name), true);
      break;
    case TargetKind::lm_ids: {
      const core::TokenIds lm = to_ids(obj, name);
      if (auto r = reward::to_action_ids(lm, map, eos, vocab, spec.ids); !r) {
        throw py::value_error(name + ": " + r.error().message);
      }
      break;
    }
    case TargetKind::ids:
    case TargetKind::automatic:
      spec.ids = to_ids(obj, name);
      break;
  }
  return spec;
}

// ---------------------------------------------------------------------------------------------
// Scoring

/// The process reward bound to Python: the reward and the tokenizer it decodes with.
struct PyProcessReward {
  std::shared_ptr<FastTokenizer> tokenizer;  ///< Kept alive for `reward`, which points at it.
  Reward reward;                             ///< The reward over *tokenizer.
  IdEnd end;                                 ///< Where id completions end.

  PyProcessReward(std::shared_ptr<FastTokenizer> t, ProcessRewardOptions options, IdEnd e = {})
      : tokenizer(std::move(t)), reward(*tokenizer, std::move(options)), end(e) {}

  /// What pickle keeps: the tokenizer, reward.json's settings as text, pad_id and trailing_eos.
  [[nodiscard]] py::tuple state() const {
    return py::make_tuple(tokenizer, reward::to_json(reward.options()).dump(),
                          end.pad_id ? py::object(py::int_(*end.pad_id)) : py::object(py::none()),
                          end.trailing_eos);
  }

  /// The reward pickled by state().
  static PyProcessReward from_state(const py::tuple& t) {
    if (t.size() != 4) throw py::value_error("ProcessReward: not a pickled ProcessReward state");
    IdEnd e;
    e.pad_id = optional_id(t[2], "pad_id");
    e.trailing_eos = t[3].cast<bool>();
    return PyProcessReward(t[0].cast<std::shared_ptr<FastTokenizer>>(),
                           reward::process_reward_options_from_json(
                               nlohmann::json::parse(t[1].cast<std::string>()), "ProcessReward"),
                           e);
  }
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
      errors[i] = b.error ? py::object(py::str(std::string(core::to_string(*b.error))))
                          : py::object(py::none());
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
std::vector<Reward::Target> make_targets(const PyProcessReward& r,
                                         const std::vector<TargetSpec>& specs, py::handle shape_obj,
                                         bool ctar_against_actions, int threads,
                                         const std::string& name = "targets",
                                         const std::vector<std::size_t>* rows = nullptr) {
  const core::ChunkShape tokenizer_shape = r.tokenizer->shape();
  bool need_shape = false;
  for (const auto& s : specs) need_shape = need_shape || !s.is_actions;
  const core::ChunkShape shape =
      need_shape ? to_shape(shape_obj, tokenizer_shape, "targets") : core::ChunkShape{};
  for (std::size_t i = 0; i < specs.size(); ++i) {
    if (specs[i].is_actions && !shape_obj.is_none()) {
      const core::ChunkShape given = to_shape(shape_obj, {}, "targets");
      if (given.horizon != specs[i].chunk.rows() || given.dim != specs[i].chunk.cols()) {
        throw py::value_error("targets[" + std::to_string(i) + "] has shape (" +
                              std::to_string(specs[i].chunk.rows()) + ", " +
                              std::to_string(specs[i].chunk.cols()) + "), shape is (" +
                              std::to_string(given.horizon) + ", " + std::to_string(given.dim) +
                              ")");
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
    if (errors[i]) {
      const std::size_t row = rows == nullptr ? i : (*rows)[i];
      throw py::value_error(name + "[" + std::to_string(row) + "] (the target of row " +
                            std::to_string(row) + ") " + *errors[i]);
    }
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
std::vector<core::TokenIds> completions_from(const PyProcessReward& r, py::handle obj,
                                             const std::string& name, bool strict_text,
                                             py::handle mask = py::none()) {
  if (obj.is_none()) throw py::type_error(name + " must be a list of completions, got None");
  const LmMap& map = r.reward.options().lm_map;
  const std::size_t vocab = r.tokenizer->vocab_size();
  const bool object_array =
      is_array_like(obj) && require_array(obj, name.c_str()).dtype().kind() == 'O';
  if (is_array_like(obj) && !object_array) {
    // A padded N x T array of LM ids (a torch tensor included), with a mask or the pad id.
    std::vector<core::TokenIds> rows = to_id_rows(obj, name, mask, r.end.pad_id);
    for (auto& row : rows) r.end.apply(row, map, vocab);
    return rows;
  }
  if (!mask.is_none())
    throw py::type_error("mask is given only with a 2-D array of completion ids");
  if (!py::isinstance<py::list>(obj) && !py::isinstance<py::tuple>(obj) && !object_array) {
    throw py::type_error(
        name + " must be a list of completions (token-id lists or text) or a 2-D id array, got " +
        type_name(obj));
  }
  std::vector<core::TokenIds> out;
  std::size_t i = 0;
  for (const py::handle c : obj) {
    out.push_back(completion_lm_ids(c, name + "[" + std::to_string(i++) + "]", map, vocab,
                                    strict_text, r.end));
  }
  return out;
}

/// Converts a list (or an N x H x D array) of Python targets.
std::vector<TargetSpec> targets_from(const PyProcessReward& r, py::handle obj,
                                     const std::string& name, TargetKind kind) {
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
  if (!py::isinstance<py::list>(obj) && !py::isinstance<py::tuple>(obj) &&
      !py::isinstance<py::array>(obj)) {
    throw py::type_error(
        name +
        " must be a list of targets (ids, text or H x D actions) or an N x H x D array, got " +
        type_name(obj));
  }
  std::size_t i = 0;
  for (const py::handle t : obj) {
    out.push_back(target_spec(t, name + "[" + std::to_string(i++) + "]", kind, o.lm_map, o.eos_id,
                              r.tokenizer->vocab_size()));
  }
  return out;
}

/// Which term a reward function returns.
std::size_t component_index(const std::string& component) {
  static constexpr std::array<const char*, 4> kNames = {"total", "fcr", "qacr", "ctar"};
  for (std::size_t i = 0; i < kNames.size(); ++i) {
    if (component == kNames[i]) return i;
  }
  throw py::value_error("component must be 'total', 'fcr', 'qacr' or 'ctar', got '" + component +
                        "'");
}

double component_of(const Reward::Breakdown& b, std::size_t component) {
  switch (component) {
    case 1:
      return b.fcr;
    case 2:
      return b.qacr;
    case 3:
      return b.ctar;
    default:
      return b.total;
  }
}

// ---------------------------------------------------------------------------------------------
// TRL and verl

/// Settings shared by the TRL and verl reward functions.
struct AdapterSettings {
  py::object shape = py::none();  ///< (H, D) for id / text targets; None: the tokenizer's.
  std::size_t component = 0;      ///< Which term is returned (0 total, 1 fcr, 2 qacr, 3 ctar).
  bool strict_text = true;        ///< Other text than action tokens fails the format check.
  bool ctar_against_actions =
      false;  ///< CTAR against target actions rather than their decoded encoding.
  TargetKind target_kind = TargetKind::automatic;  ///< How targets are read.
  std::string target_kind_name = "auto";           ///< target_kind as it was spelled.
  int threads = 0;                                 ///< Workers (0: all cores).

  /// The settings as the constructors' keyword arguments (for pickling and equality).
  [[nodiscard]] py::dict to_kwargs() const {
    static constexpr std::array<const char*, 4> kNames = {"total", "fcr", "qacr", "ctar"};
    py::dict d;
    d["shape"] = shape;
    d["component"] = kNames[component];
    d["strict_text"] = strict_text;
    d["ctar_against"] = ctar_against_actions ? "actions" : "decoded";
    d["target_kind"] = target_kind_name;
    d["threads"] = threads;
    return d;
  }
};

AdapterSettings adapter_settings(py::object shape, const std::string& component, bool strict_text,
                                 const std::string& ctar_against,
                                 const std::string& target_kind_name, int threads) {
  AdapterSettings s;
  if (!shape.is_none()) (void)to_shape(shape, {}, "shape");
  s.shape = shape.is_none() ? shape : py::object(py::tuple(shape));
  s.component = component_index(component);
  s.strict_text = strict_text;
  if (ctar_against != "decoded" && ctar_against != "actions") {
    throw py::value_error("ctar_against must be 'decoded' or 'actions', got '" + ctar_against +
                          "'");
  }
  s.ctar_against_actions = ctar_against == "actions";
  s.target_kind = target_kind(target_kind_name);
  s.target_kind_name = target_kind_name;
  s.threads = threads;
  return s;
}

/// A reward from a constructor's keyword arguments: pad_id and trailing_eos, the rest
/// reward.json's settings applied to `options`.
PyProcessReward make_reward(py::handle tokenizer, py::handle options, const py::kwargs& kwargs) {
  py::dict rest;
  for (const auto& [k, v] : kwargs) rest[k] = v;
  const IdEnd end = id_end_from(rest, IdEnd{});
  return PyProcessReward(require_tokenizer(tokenizer), call_reward_options(options, rest), end);
}

/// The reward with `kwargs` (reward.json's keys, pad_id, trailing_eos) applied to its settings.
PyProcessReward derive_reward(const PyProcessReward& r, py::dict kwargs) {
  const IdEnd end = id_end_from(kwargs, r.end);
  return PyProcessReward(
      r.tokenizer,
      kwargs.empty() ? r.reward.options() : reward_options_with(r.reward.options(), kwargs), end);
}

/// Whether `key` is a setting of the process reward (reward.json's keys, lambda_, pad_id,
/// trailing_eos).
bool is_reward_setting(const std::string& key) {
  static const nlohmann::json keys = reward::to_json(ProcessRewardOptions{});
  return keys.contains(key) || key == "lambda_" || key == "pad_id" || key == "trailing_eos";
}

/// A reward function for TRL's GRPOTrainer: reward_funcs=[TrlReward(...)].
struct TrlReward {
  PyProcessReward reward;                    ///< The process reward.
  AdapterSettings settings;                  ///< Shared settings.
  std::optional<std::string> target_column;  ///< The keyword column of targets; None: auto.
  bool use_completion_ids = false;  ///< Score TRL's completion_ids rather than completions.
  std::string name;                 ///< Reported as __name__ (TRL logs rewards/<name>).
  bool log_terms = true;            ///< Log the call's mean terms through TRL's log_metric.
  py::object last = py::none();     ///< The last call's terms (a dict of arrays).
  bool warned_text = false;         ///< The skip_special_tokens warning was given once.

  /// The constructor's arguments, for pickling and equality.
  [[nodiscard]] py::tuple state() const {
    return py::make_tuple(
        reward.state(), settings.to_kwargs(),
        target_column ? py::object(py::str(*target_column)) : py::object(py::none()),
        use_completion_ids, name, log_terms);
  }

  /// Warns once when text completions hold no action token at all while the call has
  /// completion_ids: the sign of action tokens that detokenization dropped.
  void warn_if_tokens_vanished(py::handle completions, const py::kwargs& kwargs) {
    if (warned_text || use_completion_ids || !kwargs.contains("completion_ids")) return;
    if (!py::isinstance<py::list>(completions) || py::len(completions) == 0) return;
    for (const py::handle c : completions) {
      if (!is_text_completion(c)) return;
      if (completion_text(c, "completions").find(reward::action_token_prefix) != std::string::npos)
        return;
    }
    warned_text = true;
    PyErr_WarnEx(
        PyExc_RuntimeWarning,
        (name +
         ": no completion holds a <robot_action_k> token, so every one scores 0. TRL (and verl) "
         "decode completions with skip_special_tokens=True, which drops action tokens registered "
         "as special tokens; score the generated ids with use_completion_ids=True instead.")
            .c_str(),
        1);
  }

  /// Scores `completions` against the targets in kwargs[target column], one per completion;
  /// None for the rows whose target is None.
  py::list call(const py::args& args, const py::kwargs& kwargs) {
    py::object completions = py::none();
    if (kwargs.contains("completions")) completions = kwargs["completions"];
    if (args.size() == 1 && completions.is_none()) completions = args[0];
    if (args.size() == 2 && completions.is_none()) completions = args[1];  // (prompts, completions)
    if (args.size() > 2) throw py::type_error(name + ": expected (completions, **kwargs)");
    if (use_completion_ids) {
      if (!kwargs.contains("completion_ids")) {
        throw py::type_error(
            name + ": use_completion_ids=True but the call has no completion_ids keyword");
      }
      completions = kwargs["completion_ids"];
    }
    if (completions.is_none()) throw py::type_error(name + ": completions is missing or None");
    warn_if_tokens_vanished(completions, kwargs);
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
        throw py::type_error(
            name +
            ": no target column among the keyword arguments (expected a dataset column "
            "named target_ids, target_actions or target_text, or pass target_column=...)");
      }
    }
    if (!kwargs.contains(column.c_str())) {
      throw py::type_error(name + ": the keyword argument '" + column +
                           "' (the target column) is missing");
    }
    const py::object column_values = kwargs[column.c_str()];
    TargetKind kind = settings.target_kind;
    if (kind == TargetKind::automatic && !target_column) {
      kind = column == "target_ids"       ? TargetKind::ids
             : column == "target_actions" ? TargetKind::actions
                                          : TargetKind::text;
    }
    const std::vector<core::TokenIds> lm =
        completions_from(reward, completions, "completions", settings.strict_text);
    if (column_values.is_none() ||
        (!py::isinstance<py::list>(column_values) && !py::isinstance<py::tuple>(column_values) &&
         !is_array_like(column_values))) {
      throw py::type_error(name + ": the column '" + column +
                           "' must be a list with one target per completion, got " +
                           type_name(column_values));
    }
    // Rows whose target is None do not take this reward (TRL's convention): they get None.
    std::vector<std::size_t> rows;
    py::list present;
    const bool whole_array =
        is_array_like(column_values) && require_array(column_values, column.c_str()).ndim() == 3;
    std::size_t n_column = 0;
    if (whole_array) {
      n_column = py::len(column_values);
      for (std::size_t i = 0; i < n_column; ++i) rows.push_back(i);
    } else {
      for (const py::handle v : column_values) {
        if (!v.is_none()) {
          rows.push_back(n_column);
          present.append(v);
        }
        ++n_column;
      }
    }
    if (n_column != lm.size()) {
      throw py::value_error(name + ": " + std::to_string(lm.size()) + " completions but " +
                            std::to_string(n_column) + " values in the column '" + column + "'");
    }
    if (lm.empty()) return py::list();
    std::vector<TargetSpec> specs;
    if (whole_array) {
      specs = targets_from(reward, column_values, column, kind);
    } else {
      specs.reserve(rows.size());
      for (std::size_t k = 0; k < rows.size(); ++k) {
        specs.push_back(target_spec(present[k], column + "[" + std::to_string(rows[k]) + "]", kind,
                                    reward.reward.options().lm_map, reward.reward.options().eos_id,
                                    reward.tokenizer->vocab_size()));
      }
    }
    std::vector<core::TokenIds> scored;
    scored.reserve(rows.size());
    for (const std::size_t i : rows) scored.push_back(lm[i]);
    Scores scores;
    if (!rows.empty()) {
      const auto targets =
          make_targets(reward, specs, settings.shape, settings.ctar_against_actions,
                       settings.threads, column, &rows);
      scores = score_all(reward, targets, scored, settings.threads);
    }
    record(scores, rows, lm.size(), kwargs);
    py::list out(lm.size());
    for (std::size_t i = 0; i < lm.size(); ++i) out[i] = py::none();
    for (std::size_t k = 0; k < rows.size(); ++k)
      out[rows[k]] = component_of(scores.items[k], settings.component);
    return out;
  }

  /// Keeps the terms in `last` (NaN, invalid and error "no_target" for rows without a target)
  /// and logs their means over the scored rows through TRL's log_metric when it is given.
  void record(const Scores& scores, const std::vector<std::size_t>& rows, std::size_t n,
              const py::kwargs& kwargs) {
    Scores all;
    all.items.resize(n);
    std::vector<bool> scored(n, false);
    for (std::size_t k = 0; k < rows.size(); ++k) {
      all.items[rows[k]] = scores.items[k];
      scored[rows[k]] = true;
    }
    py::dict d = all.to_python();
    const double nan = std::numeric_limits<double>::quiet_NaN();
    for (const char* key : {"total", "fcr", "qacr", "ctar"}) {
      auto a = d[key].cast<py::array_t<double>>();
      for (std::size_t i = 0; i < n; ++i) {
        if (!scored[i]) a.mutable_data()[i] = nan;
      }
    }
    py::list errors = d["error"];
    for (std::size_t i = 0; i < n; ++i) {
      if (!scored[i]) errors[i] = py::str("no_target");
    }
    last = d;
    if (!log_terms || rows.empty() || !kwargs.contains("log_metric") ||
        kwargs["log_metric"].is_none())
      return;
    const py::object log_metric = kwargs["log_metric"];
    double fcr = 0, qacr = 0, ctar = 0, valid = 0;
    for (const auto& b : scores.items) {
      fcr += b.fcr;
      qacr += b.qacr;
      ctar += b.ctar;
      valid += b.valid ? 1.0 : 0.0;
    }
    const auto count = static_cast<double>(scores.items.size());
    log_metric(name + "/fcr", fcr / count);
    log_metric(name + "/qacr", qacr / count);
    log_metric(name + "/ctar", ctar / count);
    log_metric(name + "/valid", valid / count);
  }
};

/// verl's custom reward function: compute_score for one sample, compute_score_batch for a batch.
struct VerlReward {
  PyProcessReward reward;    ///< The process reward.
  AdapterSettings settings;  ///< Shared settings.
  bool return_dict =
      false;  ///< Return {"score", "fcr", "qacr", "ctar", "valid"} instead of a float.
  /// Rewards with the settings of verl's reward_kwargs applied, by their JSON.
  std::map<std::string, std::shared_ptr<VerlReward>> derived;

  /// The constructor's arguments, for pickling and equality.
  [[nodiscard]] py::tuple state() const {
    return py::make_tuple(reward.state(), settings.to_kwargs(), return_dict);
  }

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

  /// The reward that serves a call with `kwargs`: this one, or one with verl's reward_kwargs
  /// (reward.json's settings, pad_id, trailing_eos, component) applied. The keyword arguments
  /// verl's reward loop adds for reward models (reward_router_address, reward_model_tokenizer)
  /// are accepted and not used; any other raises TypeError, so that a misspelt reward_kwargs
  /// entry is never ignored.
  VerlReward& with(const py::kwargs& kwargs, const char* what) {
    py::dict settings_kwargs;
    std::optional<std::string> component;
    for (const auto& [key_obj, value] : kwargs) {
      const auto key = key_obj.cast<std::string>();
      if (key == "reward_router_address" || key == "reward_model_tokenizer") continue;
      if (key == "component") {
        component = value.cast<std::string>();
      } else if (is_reward_setting(key)) {
        settings_kwargs[key_obj] = value;
      } else {
        throw py::type_error(
            std::string(what) + ": unknown keyword argument '" + key +
            "' (from verl's reward_kwargs?); VerlReward takes reward.json's settings (alpha, beta, "
            "omega, lambda, gripper_threshold, ...), pad_id, trailing_eos and component");
      }
    }
    if (settings_kwargs.empty() && !component) return *this;
    const std::string key =
        to_json(settings_kwargs, "reward_kwargs").dump() + "|" + component.value_or("");
    auto it = derived.find(key);
    if (it == derived.end()) {
      AdapterSettings s = settings;
      if (component) s.component = component_index(*component);
      auto made = std::make_shared<VerlReward>(
          VerlReward{derive_reward(reward, settings_kwargs), s, return_dict, {}});
      it = derived.emplace(key, std::move(made)).first;
    }
    return *it->second;
  }

  py::list batch(py::handle solutions, py::handle ground_truths) {
    const std::vector<core::TokenIds> lm =
        completions_from(reward, solutions, "solution_strs", settings.strict_text);
    const std::vector<TargetSpec> specs =
        targets_from(reward, ground_truths, "ground_truths", settings.target_kind);
    if (specs.size() != lm.size()) {
      throw py::value_error("compute_score_batch: " + std::to_string(lm.size()) +
                            " solution_strs but " + std::to_string(specs.size()) +
                            " ground_truths");
    }
    py::list out(lm.size());
    if (lm.empty()) return out;
    const auto targets = make_targets(reward, specs, settings.shape, settings.ctar_against_actions,
                                      settings.threads, "ground_truths");
    const Scores scores = score_all(reward, targets, lm, settings.threads);
    for (std::size_t i = 0; i < scores.items.size(); ++i) out[i] = result(scores.items[i]);
    return out;
  }

  py::object single(py::handle solution, py::handle ground_truth) {
    const std::vector<core::TokenIds> lm{
        completion_lm_ids(solution, "solution_str", reward.reward.options().lm_map,
                          reward.tokenizer->vocab_size(), settings.strict_text, reward.end)};
    std::vector<TargetSpec> specs;
    const auto& o = reward.reward.options();
    specs.push_back(target_spec(ground_truth, "ground_truth", settings.target_kind, o.lm_map,
                                o.eos_id, reward.tokenizer->vocab_size()));
    const auto targets = make_targets(reward, specs, settings.shape, settings.ctar_against_actions,
                                      1, "ground_truth");
    const Scores scores = score_all(reward, targets, lm, 1);
    return result(scores.items[0]);
  }
};

}  // namespace

void bind_reward(py::module_& m) {
  py::class_<LmMap>(
      m, "LmMap",
      "Where action tokens live in a language model's vocabulary: identity, offset (NORA: "
      "151665 + k), from_end (pi0-FAST: vocab_size - 1 - skip - k) or a table.")
      .def(py::init<>(), "The identity map (completions hold action-token ids).")
      .def_static(
          "identity", [] { return LmMap(); }, "The identity map.")
      .def_static("offset", &LmMap::offset, py::arg("offset"),
                  "Action token k is LM id offset + k (NORA: 151665).")
      .def_static(
          "from_end", &LmMap::from_end, py::arg("vocab_size"), py::arg("skip") = 128,
          "Action token k is LM id vocab_size - 1 - skip - k (openpi pi0-FAST on PaliGemma).")
      .def_static(
          "table", [](py::handle ids) { return LmMap::table(to_ids(ids, "table")); },
          py::arg("table"), "Action token k is LM id table[k].")
      .def_property_readonly("kind",
                             [](const LmMap& map) {
                               switch (map.kind()) {
                                 case LmMap::Kind::identity:
                                   return "identity";
                                 case LmMap::Kind::offset:
                                   return "offset";
                                 case LmMap::Kind::from_end:
                                   return "from_end";
                                 case LmMap::Kind::table:
                                   return "table";
                               }
                               return "identity";
                             })
      .def(
          "to_action",
          [](const LmMap& map, core::TokenId lm_id, std::size_t action_vocab) -> py::object {
            const core::TokenId k = map.to_action(lm_id, action_vocab);
            return k < 0 ? py::object(py::none()) : py::object(py::int_(k));
          },
          py::arg("lm_id"), py::arg("action_vocab"),
          "The action token of an LM id, or None when it maps to none.")
      .def("to_lm", &LmMap::to_lm, py::arg("action_id"), "The LM id of action token k.")
      .def(
          "to_dict", [](const LmMap& map) { return from_json(lm_map_json(map)); },
          "reward.json's lm_map value.")
      .def("__eq__",
           [](const LmMap& a, py::handle b) {
             return py::isinstance<LmMap>(b) && lm_map_json(a) == lm_map_json(b.cast<LmMap>());
           })
      .def("__hash__", [](const LmMap& map) { return py::hash(py::str(lm_map_json(map).dump())); })
      .def(py::pickle(
          [](const LmMap& map) { return py::make_tuple(lm_map_json(map).dump()); },
          [](const py::tuple& t) {
            ProcessRewardOptions o = reward::process_reward_options_from_json(
                nlohmann::json{{"lm_map", nlohmann::json::parse(t[0].cast<std::string>())}},
                "LmMap");
            return o.lm_map;
          }))
      .def("__repr__", [](const LmMap& map) { return "LmMap(" + lm_map_json(map).dump() + ")"; });

  py::class_<ProcessRewardOptions>(m, "ProcessRewardOptions",
                                   "Every setting of the process reward, with reward.json's names "
                                   "and defaults: alpha 5, beta 0.8, "
                                   "omega 0.7, lambda 0.1 (pass lambda_ or **{'lambda': x}), "
                                   "pose_dims, gripper_dims, gripper_threshold, "
                                   "lm_map (an LmMap or reward.json's dict), eos_id, strict_utf8, "
                                   "decode ('strict' or 'pad_or_truncate').")
      .def(py::init([](const py::kwargs& kwargs) {
        return reward_options_with(ProcessRewardOptions{}, kwargs);
      }))
      .def_static(
          "load",
          [](const std::filesystem::path& file) {
            return reward::process_reward_options_from_json(core::read_json_file(file),
                                                            file.string());
          },
          py::arg("file"),
          "Reads reward.json; raises lrft.FileError naming the file and the field.")
      .def(
          "replace",
          [](const ProcessRewardOptions& o, const py::kwargs& kwargs) {
            return reward_options_with(o, kwargs);
          },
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
      .def_property_readonly(
          "decode",
          [](const ProcessRewardOptions& o) { return std::string(reward::to_string(o.decode)); },
          "How QACR and CTAR read a completion: 'strict' (the paper's: an invalid one scores 0) or "
          "'pad_or_truncate' (as a FAST policy executes it; FCR stays the strict check).")
      .def("__eq__",
           [](const ProcessRewardOptions& a, py::handle b) {
             return py::isinstance<ProcessRewardOptions>(b) &&
                    reward::to_json(a) == reward::to_json(b.cast<ProcessRewardOptions>());
           })
      .def("__hash__",
           [](const ProcessRewardOptions& o) {
             return py::hash(py::str(reward::to_json(o).dump()));
           })
      .def(py::pickle(
          [](const ProcessRewardOptions& o) { return py::make_tuple(reward::to_json(o).dump()); },
          [](const py::tuple& t) {
            return reward::process_reward_options_from_json(
                nlohmann::json::parse(t[0].cast<std::string>()), "ProcessRewardOptions");
          }))
      .def("__repr__", [](const ProcessRewardOptions& o) {
        return "ProcessRewardOptions(" + reward::to_json(o).dump() + ")";
      });

  m.def(
      "format_check",
      [](py::handle tokenizer_obj, py::handle completion, py::handle shape_obj, py::handle lm_map,
         py::handle eos_id, const std::string& mode, bool strict_text, py::handle pad_id,
         bool trailing_eos) {
        const auto t = require_tokenizer(tokenizer_obj);
        const LmMap map = lm_map.is_none() ? LmMap() : lm_map.cast<LmMap>();
        const std::optional<core::TokenId> eos = optional_id(eos_id, "eos_id");
        const core::ChunkShape shape = to_shape(shape_obj, t->shape(), "format_check");
        const IdEnd end{optional_id(pad_id, "pad_id"), trailing_eos};
        const core::TokenIds lm =
            completion_lm_ids(completion, "completion", map, t->vocab_size(), strict_text, end);
        core::TokenIds action;
        if (auto r = reward::to_action_ids(lm, map, eos, t->vocab_size(), action); !r)
          return FormatCheck::from(r);
        FastTokenizer::Scratch scratch;
        return FormatCheck::from(t->check(action, shape, scratch, decode_options(mode)));
      },
      py::arg("tokenizer"), py::arg("completion"), py::arg("shape") = py::none(), py::kw_only(),
      py::arg("lm_map") = py::none(), py::arg("eos_id") = py::none(), py::arg("mode") = "strict",
      py::arg("strict_text") = true, py::arg("pad_id") = py::none(), py::arg("trailing_eos") = true,
      "The format check (FCR) of one completion: LM ids mapped to action tokens with lm_map "
      "(stopping at "
      "eos_id; trailing pad_id dropped; with trailing_eos a last id that is no action token ends "
      "it), or "
      "`<robot_action_k>` text; then the tokenizer's check. Returns a FormatCheck.");

  m.def(
      "format_check_batch",
      [](py::handle tokenizer_obj, py::handle completions, py::handle shape_obj, py::handle lm_map,
         py::handle eos_id, const std::string& mode, bool strict_text, int threads,
         py::handle pad_id, bool trailing_eos, py::handle mask) {
        const auto t = require_tokenizer(tokenizer_obj);
        const LmMap map = lm_map.is_none() ? LmMap() : lm_map.cast<LmMap>();
        const std::optional<core::TokenId> eos = optional_id(eos_id, "eos_id");
        const core::ChunkShape shape = to_shape(shape_obj, t->shape(), "format_check_batch");
        const tokenizer::DecodeOptions options = decode_options(mode);
        const IdEnd end{optional_id(pad_id, "pad_id"), trailing_eos};
        std::vector<core::TokenIds> lm;
        if (is_array_like(completions) &&
            require_array(completions, "completions").dtype().kind() != 'O') {
          lm = to_id_rows(completions, "completions", mask, end.pad_id);
          for (auto& row : lm) end.apply(row, map, t->vocab_size());
        } else {
          if (completions.is_none() ||
              (!py::isinstance<py::list>(completions) && !py::isinstance<py::tuple>(completions))) {
            throw py::type_error(
                "completions must be a list of completions or a 2-D id array, got " +
                type_name(completions));
          }
          std::size_t i = 0;
          for (const py::handle c : completions) {
            lm.push_back(completion_lm_ids(c, "completions[" + std::to_string(i++) + "]", map,
                                           t->vocab_size(), strict_text, end));
          }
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
                auto r = reward::to_action_ids(lm[static_cast<std::size_t>(k)], map, eos,
                                               t->vocab_size(), action[w]);
                if (r) r = t->check(action[w], shape, scratch[w], options);
                ok[k] = r.has_value();
                if (!r) codes[static_cast<std::size_t>(k)] = r.error().code;
              },
              workers);
        }
        py::list errors(lm.size());
        for (std::size_t k = 0; k < codes.size(); ++k) {
          errors[k] = codes[k] ? py::object(py::str(std::string(core::to_string(*codes[k]))))
                               : py::object(py::none());
        }
        return py::make_tuple(valid, errors);
      },
      py::arg("tokenizer"), py::arg("completions"), py::arg("shape") = py::none(), py::kw_only(),
      py::arg("lm_map") = py::none(), py::arg("eos_id") = py::none(), py::arg("mode") = "strict",
      py::arg("strict_text") = true, py::arg("threads") = 0, py::arg("pad_id") = py::none(),
      py::arg("trailing_eos") = true, py::arg("mask") = py::none(),
      "format_check over a list of completions (or a padded N x T id array with pad_id or mask) "
      "without the "
      "GIL: (valid, errors), a bool array and a list of error codes (None where valid).");

  py::class_<PyProcessReward>(
      m, "ProcessReward",
      "The LifeLong-RFT process reward r = omega QACR + (1 - omega) CTAR + lambda FCR over "
      "a FastTokenizer.")
      .def(py::init([](py::handle tokenizer, py::handle options, const py::kwargs& kwargs) {
             return make_reward(tokenizer, options, kwargs);
           }),
           py::arg("tokenizer"), py::arg("options") = py::none(),
           "ProcessReward(tokenizer, options=None, **settings): settings as ProcessRewardOptions "
           "takes them, plus "
           "pad_id (trailing ids equal to it are padding) and trailing_eos (default True: a last "
           "id that is no "
           "action token, the end-of-sequence id a trainer keeps, ends a completion given as ids).")
      .def_property_readonly("options", [](const PyProcessReward& r) { return r.reward.options(); })
      .def_property_readonly("pad_id", [](const PyProcessReward& r) { return r.end.pad_id; })
      .def_property_readonly("trailing_eos",
                             [](const PyProcessReward& r) { return r.end.trailing_eos; })
      .def("__eq__",
           [](const PyProcessReward& a, py::handle b) {
             return py::isinstance<PyProcessReward>(b) &&
                    a.state().equal(b.cast<const PyProcessReward&>().state());
           })
      .def(py::pickle([](const PyProcessReward& r) { return r.state(); },
                      [](const py::tuple& t) { return PyProcessReward::from_state(t); }))
      .def_property_readonly("tokenizer", [](const PyProcessReward& r) { return r.tokenizer; })
      .def(
          "score_batch",
          [](const PyProcessReward& r, py::handle targets, py::handle completions, py::handle shape,
             const std::string& target_kind_name, const std::string& ctar_against, bool strict_text,
             int threads, py::handle mask) {
            const AdapterSettings s =
                adapter_settings(py::reinterpret_borrow<py::object>(shape), "total", strict_text,
                                 ctar_against, target_kind_name, threads);
            const std::vector<TargetSpec> specs =
                targets_from(r, targets, "targets", s.target_kind);
            const std::vector<core::TokenIds> lm =
                completions_from(r, completions, "completions", strict_text, mask);
            if (specs.empty() || lm.empty()) throw py::value_error("score_batch: empty batch");
            if (lm.size() % specs.size() != 0) {
              throw py::value_error("score_batch: " + std::to_string(lm.size()) +
                                    " completions do not form equal groups for " +
                                    std::to_string(specs.size()) + " targets");
            }
            const auto made = make_targets(r, specs, shape, s.ctar_against_actions, threads);
            return score_all(r, made, lm, threads).to_python();
          },
          py::arg("targets"), py::arg("completions"), py::arg("shape") = py::none(), py::kw_only(),
          py::arg("target_kind") = "auto", py::arg("ctar_against") = "actions",
          py::arg("strict_text") = true, py::arg("threads") = 0, py::arg("mask") = py::none(),
          "Scores B targets x G completions (prompt-major: completions[b * G + g] answers "
          "targets[b]) without the "
          "GIL. targets: action-token id lists, `<robot_action_k>` text, H x D actions, or an N x "
          "H x D array; "
          "completions: LM id lists, text, or an N x T id array padded with the reward's pad_id or "
          "with `mask` "
          "(N x T, the tokens to keep). Returns a dict of numpy arrays total, fcr, qacr, ctar "
          "(float64) and "
          "valid (bool), and error (a list of error codes, None where valid).")
      .def(
          "score",
          [](const PyProcessReward& r, py::handle target, py::handle completion, py::handle shape,
             const std::string& target_kind_name, const std::string& ctar_against,
             bool strict_text) {
            const AdapterSettings s =
                adapter_settings(py::reinterpret_borrow<py::object>(shape), "total", strict_text,
                                 ctar_against, target_kind_name, 1);
            std::vector<TargetSpec> specs;
            specs.push_back(target_spec(target, "target", s.target_kind, r.reward.options().lm_map,
                                        r.reward.options().eos_id, r.tokenizer->vocab_size()));
            std::vector<core::TokenIds> lm;
            lm.push_back(completion_lm_ids(completion, "completion", r.reward.options().lm_map,
                                           r.tokenizer->vocab_size(), strict_text, r.end));
            const auto made = make_targets(r, specs, shape, s.ctar_against_actions, 1);
            const Scores scores = score_all(r, made, lm, 1);
            const auto& b = scores.items[0];
            py::dict out;
            out["total"] = static_cast<double>(b.total);
            out["fcr"] = static_cast<double>(b.fcr);
            out["qacr"] = static_cast<double>(b.qacr);
            out["ctar"] = static_cast<double>(b.ctar);
            out["valid"] = b.valid;
            out["error"] = b.error ? py::object(py::str(std::string(core::to_string(*b.error))))
                                   : py::object(py::none());
            return out;
          },
          py::arg("target"), py::arg("completion"), py::arg("shape") = py::none(), py::kw_only(),
          py::arg("target_kind") = "auto", py::arg("ctar_against") = "actions",
          py::arg("strict_text") = true,
          "Scores one completion against one target: a dict of floats total, fcr, qacr, ctar, "
          "valid and error.");

  py::class_<TrlReward>(m, "TrlReward",
                        "A reward function for TRL's GRPOTrainer(reward_funcs=[...]): called as "
                        "f(completions=..., completion_ids=..., **dataset_columns), returns one "
                        "float per completion.")
      .def(py::init([](py::handle tokenizer, py::handle options, py::object target_column,
                       py::object shape, const std::string& component, const std::string& name,
                       bool use_completion_ids, bool strict_text, const std::string& ctar_against,
                       const std::string& target_kind_name, int threads, bool log_terms,
                       const py::kwargs& kwargs) {
             TrlReward r{make_reward(tokenizer, options, kwargs),
                         adapter_settings(std::move(shape), component, strict_text, ctar_against,
                                          target_kind_name, threads),
                         std::nullopt,
                         use_completion_ids,
                         name,
                         log_terms};
             if (!target_column.is_none()) r.target_column = target_column.cast<std::string>();
             if (r.name.empty())
               r.name = component == "total" ? "lrft_process_reward" : "lrft_" + component;
             return r;
           }),
           py::arg("tokenizer"), py::arg("options") = py::none(), py::kw_only(),
           py::arg("target_column") = py::none(), py::arg("shape") = py::none(),
           py::arg("component") = "total", py::arg("name") = "",
           py::arg("use_completion_ids") = false, py::arg("strict_text") = true,
           py::arg("ctar_against") = "actions", py::arg("target_kind") = "auto",
           py::arg("threads") = 1, py::arg("log_terms") = true,
           "TrlReward(tokenizer, options=None, *, target_column=None, shape=None, "
           "component='total', name='', "
           "use_completion_ids=False, strict_text=True, ctar_against='actions', "
           "target_kind='auto', threads=1, "
           "log_terms=True, **settings). Targets come from the dataset column target_column, or "
           "the first of "
           "target_ids (action-token ids), target_actions (H x D normalized actions) and "
           "target_text "
           "(`<robot_action_k>` text) present; a row whose target is None scores None. settings: "
           "reward.json's "
           "keys, pad_id and trailing_eos (as ProcessReward takes them). With log_terms, the mean "
           "fcr, qacr, ctar "
           "and valid of each call go to TRL's log_metric as <name>/fcr, ...")
      .def("__call__", &TrlReward::call,
           "Scores completions against the targets of the keyword columns.")
      // `__name__` (which TRL logs as rewards/<name>) cannot be a property: assigning one to the
      // class would rename the class. Instance lookup falls back to __getattr__, which has it.
      .def("__getattr__",
           [](const TrlReward& r, const std::string& attr) -> py::object {
             if (attr == "__name__") return py::str(r.name);
             throw py::attribute_error("'TrlReward' object has no attribute '" + attr + "'");
           })
      .def_property_readonly(
          "last", [](const TrlReward& r) { return r.last; },
          "The last call's terms: a dict of numpy arrays (total, fcr, qacr, ctar, valid, error).")
      .def_property_readonly("options",
                             [](const TrlReward& r) { return r.reward.reward.options(); })
      .def_property_readonly("tokenizer", [](const TrlReward& r) { return r.reward.tokenizer; })
      .def("__eq__",
           [](const TrlReward& a, py::handle b) {
             return py::isinstance<TrlReward>(b) &&
                    a.state().equal(b.cast<const TrlReward&>().state());
           })
      .def(py::pickle([](const TrlReward& r) { return r.state(); },
                      [](const py::tuple& t) {
                        if (t.size() != 6)
                          throw py::value_error("TrlReward: not a pickled TrlReward state");
                        const py::dict s = t[1];
                        TrlReward r{PyProcessReward::from_state(t[0]),
                                    adapter_settings(s["shape"], s["component"].cast<std::string>(),
                                                     s["strict_text"].cast<bool>(),
                                                     s["ctar_against"].cast<std::string>(),
                                                     s["target_kind"].cast<std::string>(),
                                                     s["threads"].cast<int>()),
                                    std::nullopt,
                                    t[3].cast<bool>(),
                                    t[4].cast<std::string>(),
                                    t[5].cast<bool>()};
                        if (!t[2].is_none()) r.target_column = t[2].cast<std::string>();
                        return r;
                      }));

  // verl's compute_score(data_source, solution_str, ground_truth, extra_info=None); served both
  // as compute_score and as the object's __call__. data_source and extra_info are not used.
  // Keyword arguments beyond verl's four are its reward_kwargs (honoured: see VerlReward::with).
  const auto verl_single_score = [](VerlReward& r, py::handle /*data_source*/,
                                    py::handle solution_str, py::handle ground_truth,
                                    py::handle /*extra_info*/, const py::kwargs& kwargs) {
    return r.with(kwargs, "compute_score").single(solution_str, ground_truth);
  };

  py::class_<VerlReward>(
      m, "VerlReward",
      "verl's custom reward function: compute_score(data_source, solution_str, ground_truth, "
      "extra_info=None) -> float, and compute_score_batch(data_sources, solution_strs, "
      "ground_truths, extra_infos) -> list (for reward_model.reward_manager=batch).")
      .def(py::init([](py::handle tokenizer, py::handle options, py::object shape,
                       const std::string& component, bool return_dict, bool strict_text,
                       const std::string& ctar_against, const std::string& target_kind_name,
                       int threads, const py::kwargs& kwargs) {
             return VerlReward{make_reward(tokenizer, options, kwargs),
                               adapter_settings(std::move(shape), component, strict_text,
                                                ctar_against, target_kind_name, threads),
                               return_dict,
                               {}};
           }),
           py::arg("tokenizer"), py::arg("options") = py::none(), py::kw_only(),
           py::arg("shape") = py::none(), py::arg("component") = "total",
           py::arg("return_dict") = false, py::arg("strict_text") = true,
           py::arg("ctar_against") = "actions", py::arg("target_kind") = "auto",
           py::arg("threads") = 1,
           "VerlReward(tokenizer, options=None, *, shape=None, component='total', "
           "return_dict=False, "
           "strict_text=True, ctar_against='actions', target_kind='auto', threads=1, **settings).")
      .def("compute_score", verl_single_score, py::arg("data_source"), py::arg("solution_str"),
           py::arg("ground_truth"), py::arg("extra_info") = py::none(),
           "The reward of one response (text with `<robot_action_k>` tokens, or LM ids) against "
           "its ground truth "
           "(action-token ids, such text, or H x D actions).")
      .def("__call__", verl_single_score, py::arg("data_source"), py::arg("solution_str"),
           py::arg("ground_truth"), py::arg("extra_info") = py::none(), "Same as compute_score.")
      .def(
          "compute_score_batch",
          [](VerlReward& r, py::handle data_sources, py::handle solution_strs,
             py::handle ground_truths, py::handle extra_infos, const py::kwargs& kwargs) {
            (void)extra_infos;
            VerlReward& used = r.with(kwargs, "compute_score_batch");
            if (!data_sources.is_none() && py::len(data_sources) != py::len(solution_strs)) {
              throw py::value_error(
                  "compute_score_batch: " + std::to_string(py::len(data_sources)) +
                  " data_sources for " + std::to_string(py::len(solution_strs)) + " solution_strs");
            }
            return used.batch(solution_strs, ground_truths);
          },
          py::arg("data_sources"), py::arg("solution_strs"), py::arg("ground_truths"),
          py::arg("extra_infos") = py::none(),
          "The rewards of a batch, in parallel without the GIL (verl's BatchRewardManager calls it "
          "with these "
          "keyword arguments).")
      .def_property_readonly("options",
                             [](const VerlReward& r) { return r.reward.reward.options(); })
      .def_property_readonly("tokenizer", [](const VerlReward& r) { return r.reward.tokenizer; })
      .def("__eq__",
           [](const VerlReward& a, py::handle b) {
             return py::isinstance<VerlReward>(b) &&
                    a.state().equal(b.cast<const VerlReward&>().state());
           })
      .def(py::pickle([](const VerlReward& r) { return r.state(); },
                      [](const py::tuple& t) {
                        if (t.size() != 3)
                          throw py::value_error("VerlReward: not a pickled VerlReward state");
                        const py::dict s = t[1];
                        return VerlReward{
                            PyProcessReward::from_state(t[0]),
                            adapter_settings(s["shape"], s["component"].cast<std::string>(),
                                             s["strict_text"].cast<bool>(),
                                             s["ctar_against"].cast<std::string>(),
                                             s["target_kind"].cast<std::string>(),
                                             s["threads"].cast<int>()),
                            t[2].cast<bool>(),
                            {}};
                      }));
}

}  // namespace lrft::python
