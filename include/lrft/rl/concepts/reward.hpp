#pragma once
/// \file
/// Reward: anything that scores a group of completions against a target (the process reward
/// of lrft::reward is one model; a user's own reward is another).

#include "lrft/core/types.hpp"

#include <concepts>
#include <cstddef>
#include <span>

namespace lrft::rl {

/// A reward that scores G completions of one prompt against that prompt's target.
///
/// Contract:
///  - `R::Target` is whatever the reward compares against (a demonstration's tokens and chunk).
///  - `R::Breakdown` is one completion's score: `b.total` (convertible to double, finite) is the
///    reward GRPO optimizes, `b.valid` says whether the completion was well-formed, and
///    `b.terms()` returns the components named by `R::term_names()` (same size, in order;
///    both may be empty).
///  - `r.score_group(target, completions, out)` (const): on entry out.size() ==
///    completions.size(); on exit out[i] scores completions[i]. It must not depend on the order
///    or number of completions scored together (no hidden state between calls).
template <class R>
concept Reward = requires(const R& r, const typename R::Target& target,
                          std::span<const core::TokenIds> completions,
                          std::span<typename R::Breakdown> out, const typename R::Breakdown& b) {
  typename R::Target;
  typename R::Breakdown;
  { r.score_group(target, completions, out) } -> std::same_as<void>;
  { b.total } -> std::convertible_to<double>;
  { b.valid } -> std::convertible_to<bool>;
  { b.terms().size() } -> std::convertible_to<std::size_t>;
  { R::term_names().size() } -> std::convertible_to<std::size_t>;
};

}  // namespace lrft::rl
