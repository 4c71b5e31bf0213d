#pragma once
/// \file
/// The GRPO loss of a padded batch of N completions by T tokens and its analytic gradient
/// J_loss_logp = d loss / d logp for every token, so that any framework can backpropagate it.
///
/// Per token (TRL GRPOTrainer._compute_loss; verl compute_policy_loss and kl_penalty):
///
///     ratio    = exp(logp - old_logp)                     (importance "token"), or one ratio per
///                exp(sum_t m_t (logp_t - old_t))          completion ("sequence"), or
///                exp(sum_t m_t (logp_t - old_t) / len)    ("sequence_mean", TRL's GSPO "sequence")
///     clipped  = clamp(ratio, 1 - clip_low, 1 + clip_high)
///     l_t      = -min(ratio * A, clipped * A) + kl_coef * KL_t
///     KL_t     = k1: logp - ref | k2: 0.5 (logp - ref)^2 | k3: exp(ref - logp) - (ref - logp) - 1
///                | low_var_kl: k3 of clamp(ref - logp, -20, 20), clamped to [-10, 10] | abs: |logp - ref|
///
/// aggregated with the padding mask m (loss_type, TRL's names):
///
///     grpo     mean_i ( sum_t m_it l_it / max(1, len_i) )
///     bnpo     sum_it m_it l_it / max(1, sum_it m_it)
///     dr_grpo  sum_it m_it l_it / (N * max_len)            max_len defaults to T
///     dapo     sum_it m_it l_it / num_items_in_batch        defaults to max(1, sum_it m_it)
///
/// Padded positions (m = 0) are never read for their values, so they may hold anything.

#include "lrft/core/errors.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/rl/grpo_options.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <optional>
#include <span>
#include <string>
#include <type_traits>

namespace lrft::rl {

/// A batch of per-token values: one row per completion, one column per token position.
template <typename Scalar>
using TokenMatrix = Eigen::Matrix<Scalar, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// A read-only view of a TokenMatrix (an Eigen::Map of a framework's buffer works).
template <typename Scalar>
using TokenMatrixRef = Eigen::Ref<const TokenMatrix<Scalar>>;

/// The inputs of the GRPO loss for N completions padded to T tokens.
template <typename Scalar>
struct GrpoBatch {
  TokenMatrixRef<Scalar> logp;      ///< N x T log-probs under the policy being optimized.
  TokenMatrixRef<Scalar> old_logp;  ///< N x T log-probs under the policy that sampled.
  TokenMatrixRef<Scalar> ref_logp;  ///< N x T log-probs under the frozen reference; 0 x 0 when kl_coef is 0.
  TokenMatrixRef<Scalar> mask;      ///< N x T, 1 for completion tokens and 0 for padding.
  std::span<const Scalar> advantages;  ///< N advantages, one per completion.
  /// dapo's normalizer (TRL's num_items_in_batch): the token count of the whole generation
  /// batch when this call sees a micro-batch of it; default the mask's sum.
  std::optional<Scalar> num_items_in_batch = std::nullopt;
};

/// The loss and what a trainer logs about it.
template <typename Scalar>
struct GrpoLoss {
  Scalar loss = 0;           ///< The aggregated loss (clipped surrogate plus kl_coef * KL).
  Scalar policy_loss = 0;    ///< The clipped-surrogate part of `loss`.
  Scalar kl = 0;             ///< Mean KL estimator over completion tokens (0 without ref_logp).
  Scalar clip_fraction = 0;  ///< Share of tokens (sequences, for sequence ratios) whose gradient the clip stops.
  core::Index tokens = 0;    ///< Number of completion tokens (mask sum).
};

namespace detail {

enum class KlKind { none, k1, k2, k3, low_var_kl, abs };

inline constexpr core::Index kLossTile = 128;

template <typename Scalar>
using LossTileArray = Eigen::Array<Scalar, Eigen::Dynamic, 1, Eigen::ColMajor, kLossTile, 1>;
template <typename Scalar>
using ConstSegment = Eigen::Map<const Eigen::Array<Scalar, Eigen::Dynamic, 1>>;
template <typename Scalar>
using Segment = Eigen::Map<Eigen::Array<Scalar, Eigen::Dynamic, 1>>;

/// The KL estimator k and its derivative dk / dlogp on one tile; diff = ref - logp.
template <KlKind Kind, typename Scalar>
void kl_tile(const LossTileArray<Scalar>& diff, LossTileArray<Scalar>& k, LossTileArray<Scalar>& dk) {
  if constexpr (Kind == KlKind::k1) {
    k = -diff;
    dk.setOnes(diff.size());
  } else if constexpr (Kind == KlKind::k2) {
    k = Scalar(0.5) * diff.square();
    dk = -diff;
  } else if constexpr (Kind == KlKind::k3) {
    const LossTileArray<Scalar> e = diff.exp();
    k = e - diff - Scalar(1);
    dk = Scalar(1) - e;
  } else if constexpr (Kind == KlKind::low_var_kl) {
    const LossTileArray<Scalar> c = diff.max(Scalar(-20)).min(Scalar(20));
    const LossTileArray<Scalar> e = c.exp();
    const LossTileArray<Scalar> raw = e - c - Scalar(1);
    k = raw.max(Scalar(-10)).min(Scalar(10));
    dk = (diff.abs() <= Scalar(20) && raw.abs() <= Scalar(10)).select(Scalar(1) - e, Scalar(0));
  } else if constexpr (Kind == KlKind::abs) {
    k = diff.abs();
    dk = -diff.sign();
  }
}

struct LossSums {
  double loss = 0;
  double policy = 0;
  double kl = 0;
  double clipped = 0;
};

/// Finds the first non-finite value at a completion token of row i; returns the failure.
template <typename Scalar>
core::Result<void> locate_non_finite(const GrpoBatch<Scalar>& b, core::Index i, bool with_ref) {
  const core::Index t_count = b.logp.cols();
  for (core::Index t = 0; t < t_count; ++t) {
    if (b.mask(i, t) == Scalar(0)) continue;
    auto check = [&](const char* name, Scalar v) -> core::Result<void> {
      if (std::isfinite(v)) return core::ok();
      return core::fail(core::Errc::non_finite, std::string(name) + "[" + std::to_string(i) + "][" +
                                                    std::to_string(t) + "] = " + std::to_string(v) +
                                                    " is not finite");
    };
    if (auto r = check("logp", b.logp(i, t)); !r) return r;
    if (auto r = check("old_logp", b.old_logp(i, t)); !r) return r;
    if (with_ref) {
      if (auto r = check("ref_logp", b.ref_logp(i, t)); !r) return r;
    }
  }
  return core::ok();
}

// Eigen's packet types are SIMD vector types whose alignment attributes GCC reports as ignored
// when they are template arguments; Eigen silences the same warning in its own headers.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wignored-attributes"
#endif

/// One lane group of the fused token-ratio kernel: everything of one packet of tokens in
/// registers (Eigen's vectorized exp), the gradient stored, the sums accumulated. kSign is the
/// sign of the row's advantage. kAllOn: every lane is a completion token (`on` is not read), so
/// the selects by `on` are dropped; the values are those of the general kernel with `on` all true.
template <KlKind Kind, int kSign, bool kAllOn, typename Scalar, typename Packet>
EIGEN_STRONG_INLINE void token_packet(const Packet& lp, const Packet& old, const Packet& ref, const Packet& on,
                                      const Packet& adv, const Packet& lo, const Packet& hi, const Packet& w,
                                      const Packet& w_beta, Packet& check, Packet& pg_sum, Packet& k_sum,
                                      Packet& clipped, Packet& grad) {
  namespace ei = Eigen::internal;
  const Packet zero = ei::pzero(lp);
  const Packet one = ei::pset1<Packet>(Scalar(1));
  const auto keep = [&](const Packet& x) {
    if constexpr (kAllOn) {
      return x;
    } else {
      return ei::pselect(on, x, zero);
    }
  };
  // A NaN or infinity at a completion token makes this running sum non-finite.
  Packet inputs = ei::padd(lp, old);
  if constexpr (Kind != KlKind::none) inputs = ei::padd(inputs, ref);
  check = ei::padd(check, keep(inputs));
  Packet dpg = zero;
  if constexpr (kSign != 0) {
    const Packet ratio = ei::pexp(ei::psub(lp, old));
    const Packet neg_adv_ratio = ei::pnegate(ei::pmul(adv, ratio));
    Packet pg;
    Packet flow;
    Packet clip;
    if constexpr (kSign > 0) {
      pg = ei::pnegate(ei::pmul(adv, ei::pmin(ratio, hi)));
      flow = ei::pcmp_le(ratio, hi);
      clip = ei::pcmp_lt(hi, ratio);
    } else {
      pg = ei::pnegate(ei::pmul(adv, ei::pmax(ratio, lo)));
      flow = ei::pcmp_le(lo, ratio);
      clip = ei::pcmp_lt(ratio, lo);
    }
    dpg = ei::pselect(flow, neg_adv_ratio, zero);
    pg_sum = ei::padd(pg_sum, keep(pg));
    if constexpr (kAllOn) {
      clipped = ei::padd(clipped, ei::pselect(clip, one, zero));
    } else {
      clipped = ei::padd(clipped, ei::pselect(ei::pand(on, clip), one, zero));
    }
  }
  Packet total = ei::pmul(w, dpg);
  if constexpr (Kind != KlKind::none) {
    const Packet diff = ei::psub(ref, lp);
    Packet k;
    Packet dk;
    if constexpr (Kind == KlKind::k1) {
      k = ei::pnegate(diff);
      dk = one;
    } else if constexpr (Kind == KlKind::k2) {
      k = ei::pmul(ei::pset1<Packet>(Scalar(0.5)), ei::pmul(diff, diff));
      dk = ei::pnegate(diff);
    } else if constexpr (Kind == KlKind::k3) {
      const Packet e = ei::pexp(diff);
      k = ei::psub(ei::psub(e, diff), one);
      dk = ei::psub(one, e);
    } else if constexpr (Kind == KlKind::low_var_kl) {
      const Packet c = ei::pmin(ei::pmax(diff, ei::pset1<Packet>(Scalar(-20))), ei::pset1<Packet>(Scalar(20)));
      const Packet e = ei::pexp(c);
      const Packet raw = ei::psub(ei::psub(e, c), one);
      k = ei::pmin(ei::pmax(raw, ei::pset1<Packet>(Scalar(-10))), ei::pset1<Packet>(Scalar(10)));
      const Packet inside = ei::pand(ei::pcmp_le(ei::pabs(diff), ei::pset1<Packet>(Scalar(20))),
                                     ei::pcmp_le(ei::pabs(raw), ei::pset1<Packet>(Scalar(10))));
      dk = ei::pselect(inside, ei::psub(one, e), zero);
    } else {  // abs
      k = ei::pabs(diff);
      const Packet positive = ei::pcmp_lt(zero, diff);
      const Packet negative = ei::pcmp_lt(diff, zero);
      dk = ei::psub(ei::pselect(negative, one, zero), ei::pselect(positive, one, zero));
    }
    k_sum = ei::padd(k_sum, keep(k));
    total = ei::padd(total, ei::pmul(w_beta, dk));
  }
  grad = keep(total);
}

/// One completion (row i) of the loss with token ratios, fused into one pass over its tokens.
/// Tokens [0, on_until) are all completion tokens and [off_from, T) all padding (known from the
/// mask: a prefix of ones): their packets skip the selects, or are skipped, which leaves every
/// sum and gradient exactly as the general kernel computes them (adding +0 changes no sum, as
/// the sums start at +0 and so are never -0).
template <KlKind Kind, int kSign, typename Scalar>
core::Result<void> token_row(const GrpoBatch<Scalar>& b, core::Index i, Scalar w, const GrpoOptions& o, Scalar* grad,
                             LossSums& sums, core::Index on_until, core::Index off_from) {
  namespace ei = Eigen::internal;
  using Packet = typename ei::packet_traits<Scalar>::type;
  constexpr core::Index kLanes = ei::packet_traits<Scalar>::size;
  const core::Index t_count = b.logp.cols();
  const Scalar* lp_row = b.logp.row(i).data();
  const Scalar* old_row = b.old_logp.row(i).data();
  const Scalar* ref_row = Kind == KlKind::none ? nullptr : b.ref_logp.row(i).data();
  const Scalar* m_row = b.mask.row(i).data();
  const Packet adv = ei::pset1<Packet>(b.advantages[static_cast<std::size_t>(i)]);
  const Packet lo = ei::pset1<Packet>(Scalar(1) - static_cast<Scalar>(o.clip_low));
  const Packet hi = ei::pset1<Packet>(Scalar(1) + static_cast<Scalar>(o.clip_high));
  const Packet wp = ei::pset1<Packet>(w);
  const Packet w_beta = ei::pset1<Packet>(w * static_cast<Scalar>(o.kl_coef));
  const Packet one = ei::pset1<Packet>(Scalar(1));
  Packet check = ei::pset1<Packet>(Scalar(0));
  Packet pg_sum = check, k_sum = check, clipped = check, g = check;
  Packet ref = check;
  core::Index t = 0;
  for (; t + kLanes <= on_until; t += kLanes) {
    if constexpr (Kind != KlKind::none) ref = ei::ploadu<Packet>(ref_row + t);
    token_packet<Kind, kSign, true, Scalar>(ei::ploadu<Packet>(lp_row + t), ei::ploadu<Packet>(old_row + t), ref, one,
                                            adv, lo, hi, wp, w_beta, check, pg_sum, k_sum, clipped, g);
    if (grad != nullptr) ei::pstoreu(grad + t, g);
  }
  for (; t + kLanes <= t_count; t += kLanes) {
    if (t >= off_from) {
      if (grad != nullptr) ei::pstoreu(grad + t, ei::pset1<Packet>(Scalar(0)));
      continue;
    }
    if constexpr (Kind != KlKind::none) ref = ei::ploadu<Packet>(ref_row + t);
    token_packet<Kind, kSign, false, Scalar>(ei::ploadu<Packet>(lp_row + t), ei::ploadu<Packet>(old_row + t), ref,
                                             ei::pcmp_eq(ei::ploadu<Packet>(m_row + t), one), adv, lo, hi, wp, w_beta,
                                             check, pg_sum, k_sum, clipped, g);
    if (grad != nullptr) ei::pstoreu(grad + t, g);
  }
  if (t < t_count) {  // the tail, padded with masked-out lanes
    alignas(64) Scalar lp_tail[kLanes] = {}, old_tail[kLanes] = {}, ref_tail[kLanes] = {}, m_tail[kLanes] = {},
                       g_tail[kLanes] = {};
    const core::Index n = t_count - t;
    for (core::Index k = 0; k < n; ++k) {
      lp_tail[k] = lp_row[t + k];
      old_tail[k] = old_row[t + k];
      if constexpr (Kind != KlKind::none) ref_tail[k] = ref_row[t + k];
      m_tail[k] = m_row[t + k];
    }
    token_packet<Kind, kSign, false, Scalar>(ei::pload<Packet>(lp_tail), ei::pload<Packet>(old_tail),
                                      ei::pload<Packet>(ref_tail), ei::pcmp_eq(ei::pload<Packet>(m_tail), one), adv,
                                      lo, hi, wp, w_beta, check, pg_sum, k_sum, clipped, g);
    ei::pstore(g_tail, g);
    if (grad != nullptr) {
      for (core::Index k = 0; k < n; ++k) grad[t + k] = g_tail[k];
    }
  }
  if (!std::isfinite(ei::predux(check))) {  // (huge finite values can overflow: locate decides)
    if (auto r = locate_non_finite(b, i, Kind != KlKind::none); !r) return r;
  }
  const Scalar pg = ei::predux(pg_sum);
  const Scalar k = ei::predux(k_sum);
  sums.policy += static_cast<double>(w * pg);
  sums.kl += static_cast<double>(k);
  sums.loss += static_cast<double>(w * pg) + static_cast<double>(w * static_cast<Scalar>(o.kl_coef) * k);
  sums.clipped += static_cast<double>(ei::predux(clipped));
  return core::ok();
}

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

/// One completion (row i) of the loss with one ratio per completion (importance "sequence" or
/// "sequence_mean"): adds to `sums`, writes the row of the gradient when `grad` is not null.
/// `w` is the weight of each of its tokens in the aggregation, `len` its token count.
template <KlKind Kind, typename Scalar>
core::Result<void> sequence_row(const GrpoBatch<Scalar>& b, core::Index i, Scalar w, Scalar len,
                                const GrpoOptions& o, bool mean_ratio, Scalar* grad, LossSums& sums) {
  const core::Index t_count = b.logp.cols();
  const Scalar adv = b.advantages[static_cast<std::size_t>(i)];
  const Scalar lo = Scalar(1) - static_cast<Scalar>(o.clip_low);
  const Scalar hi = Scalar(1) + static_cast<Scalar>(o.clip_high);
  const Scalar beta = static_cast<Scalar>(o.kl_coef);
  const Scalar* lp_row = b.logp.row(i).data();
  const Scalar* old_row = b.old_logp.row(i).data();
  const Scalar* ref_row = Kind == KlKind::none ? nullptr : b.ref_logp.row(i).data();
  const Scalar* m_row = b.mask.row(i).data();

  // Input check (x - x is 0 for every finite x, NaN otherwise) and the completion's log-ratio.
  Scalar check = 0;
  Scalar log_ratio = 0;
  for (core::Index t0 = 0; t0 < t_count; t0 += kLossTile) {
    const core::Index n = std::min(kLossTile, t_count - t0);
    const ConstSegment<Scalar> lp(lp_row + t0, n), old(old_row + t0, n), m(m_row + t0, n);
    if constexpr (Kind == KlKind::none) {
      check += (m != Scalar(0)).select(lp - lp + old - old, Scalar(0)).sum();
    } else {
      const ConstSegment<Scalar> ref(ref_row + t0, n);
      check += (m != Scalar(0)).select(lp - lp + old - old + ref - ref, Scalar(0)).sum();
    }
    log_ratio += (m != Scalar(0)).select(lp - old, Scalar(0)).sum();
  }
  if (!(check == Scalar(0))) {
    if (auto r = locate_non_finite(b, i, Kind != KlKind::none); !r) return r;
  }
  const Scalar per_token = mean_ratio ? Scalar(1) / std::max(Scalar(1), len) : Scalar(1);
  log_ratio *= per_token;
  const Scalar ratio = std::exp(log_ratio);
  Scalar pg = 0;
  Scalar dpg = 0;  // d(-min(ratio A, clipped A)) / d log-ratio
  bool clipped = false;
  if (adv > Scalar(0)) {
    pg = -adv * std::min(ratio, hi);
    clipped = ratio > hi;
    dpg = clipped ? Scalar(0) : -adv * ratio;
  } else if (adv < Scalar(0)) {
    pg = -adv * std::max(ratio, lo);
    clipped = ratio < lo;
    dpg = clipped ? Scalar(0) : -adv * ratio;
  }
  const Scalar seq_weight = w * len;  // the sequence term appears once per completion token
  sums.loss += static_cast<double>(seq_weight * pg);
  sums.policy += static_cast<double>(seq_weight * pg);
  sums.clipped += clipped ? 1.0 : 0.0;
  const Scalar seq_scale = seq_weight * dpg * per_token;

  LossTileArray<Scalar> diff, k, dk;
  for (core::Index t0 = 0; t0 < t_count; t0 += kLossTile) {
    const core::Index n = std::min(kLossTile, t_count - t0);
    const ConstSegment<Scalar> lp(lp_row + t0, n), m(m_row + t0, n);
    const auto on = (m != Scalar(0));
    if constexpr (Kind != KlKind::none) {
      const ConstSegment<Scalar> ref(ref_row + t0, n);
      diff = ref - lp;
      kl_tile<Kind>(diff, k, dk);
      const Scalar k_sum = on.select(k, Scalar(0)).sum();
      sums.kl += static_cast<double>(k_sum);
      sums.loss += static_cast<double>(w * beta * k_sum);
    }
    if (grad != nullptr) {
      Segment<Scalar> g(grad + t0, n);
      if constexpr (Kind == KlKind::none) {
        g = on.select(LossTileArray<Scalar>::Constant(n, seq_scale), Scalar(0));
      } else {
        g = on.select(seq_scale + (w * beta) * dk, Scalar(0));
      }
    }
  }
  return core::ok();
}

/// Throws core::InvalidArgument naming the first value of mask row i that is neither 0 nor 1.
template <typename Scalar>
void throw_bad_mask_value(const GrpoBatch<Scalar>& b, core::Index i) {
  for (core::Index t = 0; t < b.mask.cols(); ++t) {
    const Scalar v = b.mask(i, t);
    if (v != Scalar(0) && v != Scalar(1)) {
      throw core::InvalidArgument("grpo_loss: mask[" + std::to_string(i) + "][" + std::to_string(t) + "] = " +
                                  std::to_string(v) + " is neither 0 nor 1");
    }
  }
}

/// Mask row i in one vectorized pass: its token count, and whether it is a prefix of ones
/// (never rising from 0 to 1). Throws like the batch check on a value other than 0 or 1.
struct MaskRow {
  core::Index count = 0;  ///< Completion tokens.
  bool prefix = false;    ///< Ones first, then zeros only.
};
template <typename Scalar>
MaskRow analyze_mask_row(const GrpoBatch<Scalar>& b, core::Index i) {
  namespace ei = Eigen::internal;
  using Packet = typename ei::packet_traits<Scalar>::type;
  constexpr core::Index kLanes = ei::packet_traits<Scalar>::size;
  const core::Index t_count = b.mask.cols();
  const Scalar* m = b.mask.row(i).data();
  const Packet zero = ei::pset1<Packet>(Scalar(0));
  const Packet one = ei::pset1<Packet>(Scalar(1));
  // Sums of m, of |m (m - 1)| (0 exactly when every value is 0 or 1; NaN stays NaN) and of
  // max(m_{t+1} - m_t, 0) (0 exactly when the row never rises).
  Packet ones = zero, bad = zero, rises = zero;
  core::Index t = 0;
  for (; t + kLanes < t_count; t += kLanes) {
    const Packet v = ei::ploadu<Packet>(m + t);
    const Packet next = ei::ploadu<Packet>(m + t + 1);
    ones = ei::padd(ones, v);
    bad = ei::padd(bad, ei::pabs(ei::pmul(v, ei::psub(v, one))));
    rises = ei::padd(rises, ei::pmax(ei::psub(next, v), zero));
  }
  Scalar count = ei::predux(ones);
  Scalar bad_sum = ei::predux(bad);
  Scalar rise_sum = ei::predux(rises);
  for (; t < t_count; ++t) {
    count += m[t];
    bad_sum += std::abs(m[t] * (m[t] - Scalar(1)));
    if (t + 1 < t_count) rise_sum += std::max(m[t + 1] - m[t], Scalar(0));
  }
  if (!(bad_sum == Scalar(0))) throw_bad_mask_value(b, i);
  return MaskRow{static_cast<core::Index>(count), rise_sum == Scalar(0)};
}

/// The batch check of every mask row from `first` on (used before reporting a failure of an
/// earlier row, so that a bad mask is reported first, as when the mask is checked up front).
template <typename Scalar>
void check_mask_rows(const GrpoBatch<Scalar>& b, core::Index first) {
  for (core::Index i = first; i < b.mask.rows(); ++i) (void)analyze_mask_row(b, i);
}

/// The rows of the loss. `fused` (loss type grpo with token ratios): the mask was not checked
/// up front; each row's mask is checked and counted as the row is reached, and `total` is
/// their sum (the same sum of exact integers as the up-front pass).
template <KlKind Kind, bool kSequence, typename Scalar>
core::Result<GrpoLoss<Scalar>> loss_rows(const GrpoBatch<Scalar>& b, const GrpoOptions& o,
                                         Scalar* grad, core::Index grad_stride, Scalar total,
                                         core::Index max_len, bool fused) {
  const core::Index rows = b.logp.rows();
  const auto n_rows = static_cast<Scalar>(rows);
  Scalar constant_weight = 0;
  switch (o.loss_type) {
    case LossType::grpo: break;
    case LossType::bnpo: constant_weight = Scalar(1) / std::max(Scalar(1), total); break;
    case LossType::dr_grpo: constant_weight = Scalar(1) / (n_rows * static_cast<Scalar>(max_len)); break;
    case LossType::dapo:
      constant_weight = Scalar(1) / b.num_items_in_batch.value_or(std::max(Scalar(1), total));
      break;
  }
  LossSums sums;
  Scalar counted = 0;
  for (core::Index i = 0; i < rows; ++i) {
    MaskRow mask_row;
    if (fused) {
      mask_row = analyze_mask_row(b, i);
      counted += static_cast<Scalar>(mask_row.count);
    }
    const Scalar len = fused ? static_cast<Scalar>(mask_row.count) : b.mask.row(i).sum();
    const Scalar w = o.loss_type == LossType::grpo ? Scalar(1) / (n_rows * std::max(Scalar(1), len))
                                                   : constant_weight;
    Scalar* grad_row = grad == nullptr ? nullptr : grad + i * grad_stride;
    core::Result<void> done;
    if constexpr (kSequence) {
      done = sequence_row<Kind>(b, i, w, len, o, o.importance == ImportanceLevel::sequence_mean, grad_row, sums);
    } else {
      // A mask row that is a prefix of ones (mask values are 0 or 1, checked): its packets
      // below len are all on, those from len on all off.
      const auto count = static_cast<core::Index>(len);
      const bool prefix = fused ? mask_row.prefix : count == 0 || b.mask.row(i).head(count).sum() == len;
      const core::Index on_until = prefix ? count : 0;
      const core::Index off_from = prefix ? count : b.logp.cols();
      const Scalar adv = b.advantages[static_cast<std::size_t>(i)];
      if (adv > Scalar(0)) {
        done = token_row<Kind, 1>(b, i, w, o, grad_row, sums, on_until, off_from);
      } else if (adv < Scalar(0)) {
        done = token_row<Kind, -1>(b, i, w, o, grad_row, sums, on_until, off_from);
      } else {
        done = token_row<Kind, 0>(b, i, w, o, grad_row, sums, on_until, off_from);
      }
    }
    if (!done) {
      if (fused) check_mask_rows(b, i + 1);
      return core::fail(done.error().code, done.error().message);
    }
  }
  if (fused) total = counted;
  GrpoLoss<Scalar> out;
  out.loss = static_cast<Scalar>(sums.loss);
  out.policy_loss = static_cast<Scalar>(sums.policy);
  out.tokens = static_cast<core::Index>(total);
  out.kl = static_cast<Scalar>(sums.kl / std::max(1.0, static_cast<double>(total)));
  out.clip_fraction = static_cast<Scalar>(
      kSequence ? sums.clipped / static_cast<double>(rows)
                : sums.clipped / std::max(1.0, static_cast<double>(total)));
  return out;
}

template <KlKind Kind, typename Scalar>
core::Result<GrpoLoss<Scalar>> loss_dispatch_importance(const GrpoBatch<Scalar>& b, const GrpoOptions& o,
                                                        Scalar* grad, core::Index stride, Scalar total,
                                                        core::Index max_len, bool fused) {
  if (o.importance == ImportanceLevel::token) return loss_rows<Kind, false>(b, o, grad, stride, total, max_len, fused);
  return loss_rows<Kind, true>(b, o, grad, stride, total, max_len, false);
}

template <typename Scalar>
core::Result<GrpoLoss<Scalar>> grpo_loss_impl(const GrpoBatch<Scalar>& b, const GrpoOptions& o,
                                              Scalar* grad, core::Index grad_stride) {
  o.validate();
  const core::Index rows = b.logp.rows();
  const core::Index cols = b.logp.cols();
  auto shape = [](const char* name, const TokenMatrixRef<Scalar>& m) {
    return std::string(name) + " is " + std::to_string(m.rows()) + " x " + std::to_string(m.cols());
  };
  if (rows == 0 || cols == 0) {
    throw core::InvalidArgument("grpo_loss: empty batch (" + shape("logp", b.logp) + ")");
  }
  const auto same = [&](const TokenMatrixRef<Scalar>& m) { return m.rows() == rows && m.cols() == cols; };
  if (!same(b.old_logp)) throw core::InvalidArgument("grpo_loss: " + shape("old_logp", b.old_logp) + ", " + shape("logp", b.logp));
  if (!same(b.mask)) throw core::InvalidArgument("grpo_loss: " + shape("mask", b.mask) + ", " + shape("logp", b.logp));
  const bool has_ref = b.ref_logp.size() != 0;
  if (has_ref && !same(b.ref_logp)) {
    throw core::InvalidArgument("grpo_loss: " + shape("ref_logp", b.ref_logp) + ", " + shape("logp", b.logp));
  }
  if (!has_ref && o.kl_coef != 0.0) {
    throw core::InvalidArgument("grpo_loss: kl_coef is " + std::to_string(o.kl_coef) +
                                " but no ref_logp was given");
  }
  if (b.advantages.size() != static_cast<std::size_t>(rows)) {
    throw core::InvalidArgument("grpo_loss: " + std::to_string(b.advantages.size()) +
                                " advantages for " + std::to_string(rows) + " completions");
  }
  for (std::size_t i = 0; i < b.advantages.size(); ++i) {
    if (!std::isfinite(b.advantages[i])) {
      return core::fail(core::Errc::non_finite, "advantages[" + std::to_string(i) + "] = " +
                                                    std::to_string(b.advantages[i]) + " is not finite");
    }
  }
  // The mask: 0 or 1 everywhere; its total and longest row. The grpo loss with token ratios
  // needs neither before its rows, so it checks each row's mask in the pass over the row.
  const bool fused = o.loss_type == LossType::grpo && o.importance == ImportanceLevel::token;
  Scalar total = 0;
  Scalar longest = 0;
  for (core::Index i = 0; !fused && i < rows; ++i) {
    const auto row = b.mask.row(i).array();
    // m (m - 1) is 0 exactly for m in {0, 1} (NaN otherwise stays NaN); one vectorized sum.
    if (!((row * (row - Scalar(1))).abs().sum() == Scalar(0))) throw_bad_mask_value(b, i);
    const Scalar len = row.sum();
    total += len;
    longest = std::max(longest, len);
  }
  const core::Index max_len = o.max_len.value_or(cols);
  if (o.loss_type == LossType::dr_grpo && static_cast<Scalar>(max_len) < longest) {
    throw core::InvalidArgument("grpo_loss: max_len " + std::to_string(max_len) +
                                " is shorter than the longest completion (" +
                                std::to_string(static_cast<long long>(longest)) + " tokens)");
  }
  if (b.num_items_in_batch && !(*b.num_items_in_batch > Scalar(0) && std::isfinite(*b.num_items_in_batch))) {
    if (fused) check_mask_rows(b, 0);
    throw core::InvalidArgument("grpo_loss: num_items_in_batch must be positive and finite");
  }
  if (!has_ref) return loss_dispatch_importance<KlKind::none>(b, o, grad, grad_stride, total, max_len, fused);
  switch (o.kl) {
    case KlEstimator::k1: return loss_dispatch_importance<KlKind::k1>(b, o, grad, grad_stride, total, max_len, fused);
    case KlEstimator::k2: return loss_dispatch_importance<KlKind::k2>(b, o, grad, grad_stride, total, max_len, fused);
    case KlEstimator::k3: return loss_dispatch_importance<KlKind::k3>(b, o, grad, grad_stride, total, max_len, fused);
    case KlEstimator::low_var_kl:
      return loss_dispatch_importance<KlKind::low_var_kl>(b, o, grad, grad_stride, total, max_len, fused);
    case KlEstimator::abs: return loss_dispatch_importance<KlKind::abs>(b, o, grad, grad_stride, total, max_len, fused);
  }
  return loss_dispatch_importance<KlKind::k3>(b, o, grad, grad_stride, total, max_len, fused);
}

}  // namespace detail

/// The GRPO loss of `batch` under `options` (the formulas at the top of this header).
///
/// Throws core::InvalidArgument when shapes disagree (old_logp, ref_logp or mask not N x T,
/// not N advantages), on an empty batch, a mask value other than 0 or 1, kl_coef > 0 without
/// ref_logp, options out of range, or a max_len shorter than a completion; fails with
/// Errc::non_finite naming the array, row and token when a log-prob at a completion token or an
/// advantage is NaN or infinite. Allocates nothing; safe to call from many threads.
template <typename Scalar>
core::Result<GrpoLoss<Scalar>> grpo_loss(const GrpoBatch<Scalar>& batch, const GrpoOptions& options = {}) {
  return detail::grpo_loss_impl(batch, options, static_cast<Scalar*>(nullptr), 0);
}

/// The GRPO loss and, in `J_loss_logp` (N x T, same shape as batch.logp), d loss / d logp of
/// every token (0 at padding). Same errors as the overload without gradient, plus
/// core::InvalidArgument when J_loss_logp has another shape; on failure J_loss_logp holds
/// unspecified values.
template <typename Scalar>
core::Result<GrpoLoss<Scalar>> grpo_loss(const GrpoBatch<Scalar>& batch, const GrpoOptions& options,
                                         std::type_identity_t<Eigen::Ref<TokenMatrix<Scalar>>> J_loss_logp) {
  if (J_loss_logp.rows() != batch.logp.rows() || J_loss_logp.cols() != batch.logp.cols()) {
    throw core::InvalidArgument("grpo_loss: J_loss_logp is " + std::to_string(J_loss_logp.rows()) + " x " +
                                std::to_string(J_loss_logp.cols()) + ", logp is " +
                                std::to_string(batch.logp.rows()) + " x " + std::to_string(batch.logp.cols()));
  }
  return detail::grpo_loss_impl(batch, options, J_loss_logp.data(), J_loss_logp.outerStride());
}

}  // namespace lrft::rl
