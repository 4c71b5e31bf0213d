#pragma once
/// \file
/// The kernel of the GRPO loss (grpo_loss.hpp): the argument checks, then one fused pass per
/// completion. With token ratios, each token's ratio, clipped surrogate, KL estimator and
/// gradient are computed in SIMD packets and the sums kept in packets across rows; with
/// sequence ratios, one ratio per completion. A non-finite input shows in the sums, and is then
/// located (locate_non_finite) for the error message.

#include "lrft/core/detail/exp_kernels.hpp"
#include "lrft/core/errors.hpp"
#include "lrft/core/result.hpp"
#include "lrft/core/types.hpp"
#include "lrft/rl/grpo_loss_types.hpp"
#include "lrft/rl/grpo_options.hpp"

#include <Eigen/Core>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <type_traits>

namespace lrft::rl::detail {

enum class KlKind { none, k1, k2, k3, low_var_kl, abs };

inline constexpr core::Index kLossTile = 128;

template <typename Scalar>
using LossTileArray = Eigen::Array<Scalar, Eigen::Dynamic, 1, Eigen::ColMajor, kLossTile, 1>;
template <typename Scalar>
using ConstSegment = Eigen::Map<const Eigen::Array<Scalar, Eigen::Dynamic, 1>>;
template <typename Scalar>
using Segment = Eigen::Map<Eigen::Array<Scalar, Eigen::Dynamic, 1>>;

/// exp of every value of a tile: core::detail::exp_into in double (the kernel of the CPU's
/// instruction set, the same bits on every one), Eigen's exp of the build's flags in float.
template <typename Scalar>
LossTileArray<Scalar> tile_exp(const LossTileArray<Scalar>& x) {
  if constexpr (std::is_same_v<Scalar, double>) {
    LossTileArray<Scalar> out(x.size());
    core::detail::exp_into(x.data(), out.data(), static_cast<std::size_t>(x.size()));
    return out;
  } else {
    return x.exp();
  }
}

/// The KL estimator k and its derivative dk / dlogp on one tile; diff = ref - logp.
template <KlKind Kind, typename Scalar>
void kl_tile(const LossTileArray<Scalar>& diff, LossTileArray<Scalar>& k,
             LossTileArray<Scalar>& dk) {
  if constexpr (Kind == KlKind::k1) {
    k = -diff;
    dk.setOnes(diff.size());
  } else if constexpr (Kind == KlKind::k2) {
    k = Scalar(0.5) * diff.square();
    dk = -diff;
  } else if constexpr (Kind == KlKind::k3) {
    const LossTileArray<Scalar> e = tile_exp<Scalar>(diff);
    k = e - diff - Scalar(1);
    dk = Scalar(1) - e;
  } else if constexpr (Kind == KlKind::low_var_kl) {
    const LossTileArray<Scalar> c = diff.max(Scalar(-20)).min(Scalar(20));
    const LossTileArray<Scalar> e = tile_exp<Scalar>(c);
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

/// The per-row constants of the token kernel, as packets.
template <typename Packet>
struct TokenRowConsts {
  Packet sgn_bound;  ///< s * (1 + clip_high) for A > 0, s * (1 - clip_low) for A < 0; s = sign(A).
  Packet sgn;        ///< s = +1 or -1 (+1 for A = 0).
  Packet neg_abs_adv;  ///< -|A|.
  Packet w;            ///< The token weight of the row in the aggregation.
  Packet w_beta;       ///< w * kl_coef.
  Packet cap;    ///< The dual clip's bound of the surrogate, -A * c for A < 0; +inf otherwise.
  Packet clamp;  ///< log_ratio_clamp L; +inf when unset.
};

/// What the token kernel computes of the surrogate: nothing (A = 0), the clipped surrogate, or
/// the clipped surrogate with the log-ratio clamp and the dual clip (their bounds in the row's
/// constants, infinite when off), kept apart so that the plain kernel pays nothing for them.
enum class Surrogate { none, clipped, clipped_extras };

/// The sums of the token kernel: `pg` and `k` per row, the others over the whole batch.
template <typename Packet>
struct TokenSums {
  Packet pg;       ///< Row: sum of the clipped surrogate terms.
  Packet k;        ///< Row: sum of the KL estimator.
  Packet check;    ///< Batch: sum of logp - old_logp (and ref - logp where k cannot carry it).
  Packet clipped;  ///< Batch: count of clipped tokens.
  Packet policy;   ///< Batch: sum of w * pg over rows.
  Packet kl_w;     ///< Batch: sum of w * k over rows.
  Packet kl;       ///< Batch: sum of k over rows.
};

/// Whether the KL estimator's value is non-finite whenever ref - logp is (k1, k2, k3, abs: NaN
/// or infinite in, NaN or infinite out), so that the sum of k also checks ref and logp.
template <KlKind Kind>
inline constexpr bool kKlCarriesCheck =
    Kind == KlKind::k1 || Kind == KlKind::k2 || Kind == KlKind::k3 || Kind == KlKind::abs;

/// low_var_kl's clamp of ref - logp to [-20, 20] (NaN stays NaN).
template <typename Scalar, typename Packet>
EIGEN_STRONG_INLINE Packet low_var_clamp(const Packet& diff) {
  namespace ei = Eigen::internal;
  return ei::pmin(ei::pmax(diff, ei::pset1<Packet>(Scalar(-20))), ei::pset1<Packet>(Scalar(20)));
}

/// One packet of tokens of the fused token-ratio kernel: everything in registers, the gradient
/// returned in `grad`, the sums accumulated; its exponentials come computed (`ratio` and `e`,
/// TileExps: the ratio, and e of the k3 and low_var_kl estimators). kPolicy: the
/// surrogate computed (none where the row's advantage is 0: the surrogate and its gradient are
/// 0 and are skipped). With clipped_extras, the log-ratio is clamped to [-L, L] first (no
/// gradient where |log-ratio| > L) and the surrogate is capped at `cap` (no gradient above it).
/// kAllOn: every lane is a completion token (`on` is not read), so the selects by `on` are
/// dropped; the values are those of the general kernel with `on` all true.
///
/// With s = sign(A) and b the active clip bound (1 + clip_high for A > 0, 1 - clip_low for
/// A < 0), the sign-specialised formulas -A min(ratio, b) (A > 0) and -A max(ratio, b) (A < 0)
/// are both -|A| min(s ratio, s b), bit for bit (negation is exact), and the gradient flows
/// (the unclipped term is the minimum) exactly where s ratio <= s b; it is then -A ratio, which
/// is the surrogate's value itself. So one branch-free kernel serves both signs.
template <KlKind Kind, Surrogate kPolicy, bool kAllOn, typename Scalar, typename Packet>
EIGEN_STRONG_INLINE void token_packet(const Packet& lp, const Packet& old, const Packet& ref,
                                      const Packet& on, const Packet& ratio, const Packet& e,
                                      const TokenRowConsts<Packet>& c, TokenSums<Packet>& s,
                                      Packet& grad) {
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
  // A NaN or infinity in logp or old_logp at a completion token makes this running sum
  // non-finite (and one in ref_logp or logp makes k's sum non-finite, or the diff's).
  const Packet log_ratio = ei::psub(lp, old);
  s.check = ei::padd(s.check, keep(log_ratio));
  Packet total = zero;
  if constexpr (kPolicy == Surrogate::clipped) {
    const Packet signed_ratio = ei::pmul(c.sgn, ratio);
    const Packet pg = ei::pmul(c.neg_abs_adv, ei::pmin(signed_ratio, c.sgn_bound));
    const Packet flow = ei::pcmp_le(signed_ratio, c.sgn_bound);
    s.pg = ei::padd(s.pg, keep(pg));
    // flow is all bits set or all clear per lane: the ands are selects by it.
    s.clipped = ei::padd(s.clipped, keep(ei::pandnot(one, flow)));
    total = ei::pmul(c.w, ei::pand(flow, pg));
  } else if constexpr (kPolicy == Surrogate::clipped_extras) {
    const Packet signed_ratio = ei::pmul(c.sgn, ratio);
    const Packet unbounded = ei::pmul(c.neg_abs_adv, ei::pmin(signed_ratio, c.sgn_bound));
    const Packet pg = ei::pmin(unbounded, c.cap);
    // d pg / d log-ratio = pg (= -A ratio) where the unclipped term is the minimum, the
    // log-ratio is inside the clamp and the surrogate is below the dual clip's cap; else 0.
    const Packet flow =
        ei::pand(ei::pand(ei::pcmp_le(signed_ratio, c.sgn_bound), ei::pcmp_le(unbounded, c.cap)),
                 ei::pcmp_le(ei::pabs(log_ratio), c.clamp));
    s.pg = ei::padd(s.pg, keep(pg));
    // flow is all bits set or all clear per lane: the ands are selects by it.
    s.clipped = ei::padd(s.clipped, keep(ei::pandnot(one, flow)));
    total = ei::pmul(c.w, ei::pand(flow, pg));
  }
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
      k = ei::psub(ei::psub(e, diff), one);
      dk = ei::psub(one, e);
    } else if constexpr (Kind == KlKind::low_var_kl) {
      s.check = ei::padd(s.check, keep(diff));
      const Packet cl = low_var_clamp<Scalar>(diff);
      const Packet raw = ei::psub(ei::psub(e, cl), one);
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
    s.k = ei::padd(s.k, keep(k));
    total = ei::pmadd(c.w_beta, dk, total);
  }
  grad = keep(total);
}

/// The exponentials of a tile of a row's tokens (kLossTile of them at most, a whole number of
/// packets), for token_packet: `ratio`, exp of the log-ratio (clamped to [-L, L] with
/// clipped_extras) where the row has a surrogate, and `e`, exp of ref - logp (clamped to
/// [-20, 20] for low_var_kl) for the k3 and low_var_kl estimators. In double they come from
/// core::detail::exp_into, the kernel of the CPU's instruction set (the same bits on every one);
/// in float from Eigen's packet exp of the build's flags. Lanes past the row's end take the
/// arguments 0 (as the padded tail's logp, old and ref are 0).
template <KlKind Kind, Surrogate kPolicy, typename Scalar, typename Packet>
struct TileExps {
  static constexpr bool kRatio = kPolicy != Surrogate::none;
  static constexpr bool kE = Kind == KlKind::k3 || Kind == KlKind::low_var_kl;
  alignas(64) Scalar ratio[kRatio ? kLossTile : 1];
  alignas(64) Scalar e[kE ? kLossTile : 1];

  /// Fills lanes [0, lanes) for tokens t0 .. t0 + lanes - 1 of the row; `load(row, t)` gives
  /// the packet of a row's tokens from t on (zeros past its end).
  template <typename Load>
  EIGEN_STRONG_INLINE void fill(const Scalar* lp_row, const Scalar* old_row, const Scalar* ref_row,
                                core::Index t0, core::Index lanes, const Packet& clamp,
                                const Load& load) {
    namespace ei = Eigen::internal;
    constexpr core::Index kLanes = ei::unpacket_traits<Packet>::size;
    if constexpr (kRatio || kE) {
      for (core::Index k = 0; k < lanes; k += kLanes) {
        const Packet lp = load(lp_row, t0 + k);
        if constexpr (kRatio) {
          const Packet log_ratio = ei::psub(lp, load(old_row, t0 + k));
          if constexpr (kPolicy == Surrogate::clipped_extras) {
            ei::pstore(ratio + k, ei::pmin(ei::pmax(log_ratio, ei::pnegate(clamp)), clamp));
          } else {
            ei::pstore(ratio + k, log_ratio);
          }
        }
        if constexpr (kE) {
          const Packet diff = ei::psub(load(ref_row, t0 + k), lp);
          if constexpr (Kind == KlKind::low_var_kl) {
            ei::pstore(e + k, low_var_clamp<Scalar>(diff));
          } else {
            ei::pstore(e + k, diff);
          }
        }
      }
      exp_in_place(ratio, kRatio ? lanes : 0);
      exp_in_place(e, kE ? lanes : 0);
    }
  }

 private:
  static EIGEN_STRONG_INLINE void exp_in_place(Scalar* x, core::Index lanes) {
    if (lanes == 0) return;
    if constexpr (std::is_same_v<Scalar, double>) {
      core::detail::exp_into(x, x, static_cast<std::size_t>(lanes));
    } else {
      namespace ei = Eigen::internal;
      constexpr core::Index kLanes = ei::unpacket_traits<Packet>::size;
      for (core::Index k = 0; k < lanes; k += kLanes)
        ei::pstore(x + k, ei::pexp(ei::pload<Packet>(x + k)));
    }
  }
};

/// One completion (row i) of the loss with token ratios, fused into one pass over its tokens,
/// a tile of kLossTile tokens at a time (the tile's exponentials first, TileExps).
/// When its mask is a prefix of ones of length `count` (`prefix`), the packets below count are
/// all on (no selects), at most one packet is mixed, and the padding packets are skipped (their
/// gradient is zeroed up front); otherwise every packet takes the general kernel. Either way
/// every sum and gradient is exactly what the general kernel computes (adding +0 changes no
/// sum, as the sums start at +0 and so are never -0).
template <KlKind Kind, Surrogate kPolicy, typename Scalar, typename Packet>
EIGEN_STRONG_INLINE void token_row(const GrpoBatch<Scalar>& b, core::Index i,
                                   const TokenRowConsts<Packet>& c, Scalar* grad,
                                   TokenSums<Packet>& sums, core::Index count, bool prefix) {
  namespace ei = Eigen::internal;
  // static: the lambda below reads it without a capture (clang requires one for a local)
  static constexpr core::Index kLanes = ei::unpacket_traits<Packet>::size;
  static_assert(kLossTile % kLanes == 0);
  const core::Index t_count = b.logp.cols();
  const Scalar* lp_row = b.logp.row(i).data();
  const Scalar* old_row = b.old_logp.row(i).data();
  const Scalar* ref_row = Kind == KlKind::none ? nullptr : b.ref_logp.row(i).data();
  const Scalar* m_row = b.mask.row(i).data();
  const Packet one = ei::pset1<Packet>(Scalar(1));
  const Packet zero = ei::pzero(one);
  // The packet of a row's tokens from t on; past the row's end, zeros (the tail, whose lanes
  // are masked out).
  const auto load = [t_count](const Scalar* row, core::Index t) {
    if (t + kLanes <= t_count) return ei::ploadu<Packet>(row + t);
    alignas(64) Scalar tail[kLanes] = {};
    for (core::Index k = 0; t + k < t_count; ++k) tail[k] = row[t + k];
    return ei::pload<Packet>(tail);
  };
  // A local copy, so that the running sums stay in registers (`sums` is reached by reference).
  TokenSums<Packet> s = sums;
  s.pg = zero;
  s.k = zero;
  Packet g = zero;
  Packet ref = zero;
  const core::Index end = prefix ? count : t_count;  // the packets from `end` on are skipped
  if (prefix && grad != nullptr) {
    core::Index z = 0;
    for (; z + kLanes <= t_count; z += kLanes) ei::pstoreu(grad + z, zero);
    for (; z < t_count; ++z) grad[z] = Scalar(0);
  }
  TileExps<Kind, kPolicy, Scalar, Packet> exps;
  for (core::Index t0 = 0; t0 < end; t0 += kLossTile) {
    const core::Index tile_end = std::min(t0 + kLossTile, end);
    const core::Index lanes = (tile_end - t0 + kLanes - 1) / kLanes * kLanes;
    exps.fill(lp_row, old_row, ref_row, t0, lanes, c.clamp, load);
    for (core::Index t = t0; t < tile_end; t += kLanes) {
      const Packet ratio = exps.kRatio ? ei::pload<Packet>(exps.ratio + (t - t0)) : zero;
      const Packet e = exps.kE ? ei::pload<Packet>(exps.e + (t - t0)) : zero;
      if constexpr (Kind != KlKind::none) ref = load(ref_row, t);
      if (prefix && t + kLanes <= count) {
        token_packet<Kind, kPolicy, true, Scalar>(ei::ploadu<Packet>(lp_row + t),
                                                  ei::ploadu<Packet>(old_row + t), ref, one, ratio,
                                                  e, c, s, g);
        if (grad != nullptr) ei::pstoreu(grad + t, g);
      } else if (t + kLanes <= t_count) {
        token_packet<Kind, kPolicy, false, Scalar>(
            ei::ploadu<Packet>(lp_row + t), ei::ploadu<Packet>(old_row + t), ref,
            ei::pcmp_eq(ei::ploadu<Packet>(m_row + t), one), ratio, e, c, s, g);
        if (grad != nullptr) ei::pstoreu(grad + t, g);
      } else {  // the tail, padded with masked-out lanes
        token_packet<Kind, kPolicy, false, Scalar>(load(lp_row, t), load(old_row, t), ref,
                                                   ei::pcmp_eq(load(m_row, t), one), ratio, e, c, s,
                                                   g);
        if (grad != nullptr) {
          alignas(64) Scalar g_tail[kLanes];
          ei::pstore(g_tail, g);
          for (core::Index k = 0; t + k < t_count; ++k) grad[t + k] = g_tail[k];
        }
      }
    }
  }
  s.policy = ei::pmadd(c.w, s.pg, s.policy);
  s.kl_w = ei::pmadd(c.w, s.k, s.kl_w);
  s.kl = ei::padd(s.kl, s.k);
  sums = s;
}

/// One completion (row i) of the loss with one ratio per completion (importance "sequence_sum"
/// or "sequence_mean"): adds to `sums`, writes the row of the gradient when `grad` is not null.
/// `w` is the weight of each of its tokens in the aggregation, `len` its token count.
template <KlKind Kind, typename Scalar>
core::Result<void> sequence_row(const GrpoBatch<Scalar>& b, core::Index i, Scalar w, Scalar len,
                                const GrpoOptions& o, bool mean_ratio, Scalar* grad,
                                LossSums& sums) {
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
  const Scalar bound = o.log_ratio_clamp ? static_cast<Scalar>(*o.log_ratio_clamp)
                                         : std::numeric_limits<Scalar>::infinity();
  const bool inside = std::abs(log_ratio) <= bound;
  const Scalar ratio = std::exp(std::clamp(log_ratio, -bound, bound));
  Scalar pg = 0;
  Scalar dpg = 0;  // d pg / d log-ratio
  bool clipped = false;
  if (adv > Scalar(0)) {
    pg = -adv * std::min(ratio, hi);
    clipped = ratio > hi || !inside;
    dpg = clipped ? Scalar(0) : -adv * ratio;
  } else if (adv < Scalar(0)) {
    pg = -adv * std::max(ratio, lo);
    clipped = ratio < lo || !inside;
    if (o.clip_ratio_c && ratio > static_cast<Scalar>(*o.clip_ratio_c)) {  // the dual clip
      pg = -adv * static_cast<Scalar>(*o.clip_ratio_c);
      clipped = true;
    }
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
      throw core::InvalidArgument("grpo_loss: mask[" + std::to_string(i) + "][" +
                                  std::to_string(t) + "] = " + std::to_string(v) +
                                  " is neither 0 nor 1");
    }
  }
}

/// The weight every token shares for the loss types whose weight does not depend on the row:
/// bnpo 1 / max(1, tokens), dr_grpo 1 / (rows * max_len), dapo 1 / num_items_in_batch (default
/// the token count); 0 for grpo, whose weight is 1 / (rows * row length).
template <typename Scalar>
Scalar constant_token_weight(const GrpoBatch<Scalar>& b, const GrpoOptions& o, Scalar total,
                             Scalar n_rows, core::Index max_len) {
  switch (o.loss_type) {
    case LossType::grpo:
      return Scalar(0);
    case LossType::bnpo:
      return Scalar(1) / std::max(Scalar(1), total);
    case LossType::dr_grpo:
      return Scalar(1) / (n_rows * static_cast<Scalar>(max_len));
    case LossType::dapo:
      return Scalar(1) / b.num_items_in_batch.value_or(std::max(Scalar(1), total));
  }
  return Scalar(0);
}

/// The rows of the loss with one ratio per completion (sequence_row), in order.
template <KlKind Kind, typename Scalar>
core::Result<GrpoLoss<Scalar>> sequence_rows(const GrpoBatch<Scalar>& b, const GrpoOptions& o,
                                             Scalar* grad, core::Index grad_stride, Scalar total,
                                             core::Index max_len) {
  const core::Index rows = b.logp.rows();
  const auto n_rows = static_cast<Scalar>(rows);
  const Scalar constant_weight = constant_token_weight(b, o, total, n_rows, max_len);
  LossSums sums;
  for (core::Index i = 0; i < rows; ++i) {
    const Scalar len = b.mask.row(i).sum();
    const Scalar w = o.loss_type == LossType::grpo ? Scalar(1) / (n_rows * std::max(Scalar(1), len))
                                                   : constant_weight;
    Scalar* grad_row = grad == nullptr ? nullptr : grad + i * grad_stride;
    const core::Result<void> done = sequence_row<Kind>(
        b, i, w, len, o, o.importance == ImportanceLevel::sequence_mean, grad_row, sums);
    if (!done) return core::fail(done.error().code, done.error().message);
  }
  GrpoLoss<Scalar> out;
  out.loss = static_cast<Scalar>(sums.loss);
  out.policy_loss = static_cast<Scalar>(sums.policy);
  out.tokens = static_cast<core::Index>(total);
  out.kl = static_cast<Scalar>(sums.kl / std::max(1.0, static_cast<double>(total)));
  out.clip_fraction = static_cast<Scalar>(sums.clipped / static_cast<double>(rows));
  return out;
}

/// Mask row i in one vectorized pass: its token count, and whether it is a prefix of ones.
/// Throws like the batch check on a value other than 0 or 1.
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
  // t m_t: with values 0 or 1 and c ones, the index sum is c (c - 1) / 2 exactly when the ones
  // are tokens 0 .. c - 1 (the smallest sum of c distinct indices). All are sums of integers,
  // exact while T^2 / 2 stays below 2^digits (checked; beyond it no row is taken as a prefix).
  Packet ones = zero, bad = zero, index_sum = zero;
  Packet index = ei::plset<Packet>(Scalar(0));
  const Packet step = ei::pset1<Packet>(static_cast<Scalar>(kLanes));
  core::Index t = 0;
  for (; t + kLanes <= t_count; t += kLanes) {
    const Packet v = ei::ploadu<Packet>(m + t);
    ones = ei::padd(ones, v);
    bad = ei::padd(bad, ei::pabs(ei::pmul(v, ei::psub(v, one))));
    index_sum = ei::pmadd(v, index, index_sum);
    index = ei::padd(index, step);
  }
  Scalar count = ei::predux(ones);
  Scalar bad_sum = ei::predux(bad);
  Scalar indices = ei::predux(index_sum);
  for (; t < t_count; ++t) {
    count += m[t];
    bad_sum += std::abs(m[t] * (m[t] - Scalar(1)));
    indices += m[t] * static_cast<Scalar>(t);
  }
  if (!(bad_sum == Scalar(0))) throw_bad_mask_value(b, i);
  constexpr auto kExact = static_cast<double>(1ULL << std::numeric_limits<Scalar>::digits);
  const bool exact = static_cast<double>(t_count) * static_cast<double>(t_count) < kExact;
  return MaskRow{static_cast<core::Index>(count),
                 exact && indices == count * (count - Scalar(1)) / Scalar(2)};
}

/// The batch check of every mask row from `first` on (used before reporting a failure of an
/// earlier row, so that a bad mask is reported first, as when the mask is checked up front).
template <typename Scalar>
void check_mask_rows(const GrpoBatch<Scalar>& b, core::Index first) {
  for (core::Index i = first; i < b.mask.rows(); ++i) (void)analyze_mask_row(b, i);
}

/// The rows of the loss with token ratios, one fused pass per row (token_row), the sums kept in
/// packets across rows and reduced once. Every row's mask is analyzed (counted, checked, found
/// a prefix or not) as the row is reached; with `fused` (loss type grpo) nothing was checked up
/// front and `total` is the sum of the rows' counts (the same sum of exact integers). A
/// non-finite input is located once all rows are done, so a bad mask anywhere is reported first.
template <KlKind Kind, typename Scalar>
core::Result<GrpoLoss<Scalar>> token_rows(const GrpoBatch<Scalar>& b, const GrpoOptions& o,
                                          Scalar* grad, core::Index grad_stride, Scalar total,
                                          core::Index max_len, bool fused) {
  namespace ei = Eigen::internal;
  using Packet = typename ei::packet_traits<Scalar>::type;
  const core::Index rows = b.logp.rows();
  const auto n_rows = static_cast<Scalar>(rows);
  const Scalar constant_weight = constant_token_weight(b, o, total, n_rows, max_len);
  const auto beta = static_cast<Scalar>(o.kl_coef);
  const Scalar hi = Scalar(1) + static_cast<Scalar>(o.clip_high);
  const Scalar lo = Scalar(1) - static_cast<Scalar>(o.clip_low);
  const Packet zero = ei::pset1<Packet>(Scalar(0));
  const bool extras = o.clip_ratio_c.has_value() || o.log_ratio_clamp.has_value();
  constexpr Scalar kInf = std::numeric_limits<Scalar>::infinity();
  const Packet clamp =
      ei::pset1<Packet>(o.log_ratio_clamp ? static_cast<Scalar>(*o.log_ratio_clamp) : kInf);
  TokenSums<Packet> s{zero, zero, zero, zero, zero, zero, zero};
  Scalar counted = 0;
  for (core::Index i = 0; i < rows; ++i) {
    const MaskRow mask_row = analyze_mask_row(b, i);
    counted += static_cast<Scalar>(mask_row.count);
    const auto len = static_cast<Scalar>(mask_row.count);
    const Scalar w = o.loss_type == LossType::grpo ? Scalar(1) / (n_rows * std::max(Scalar(1), len))
                                                   : constant_weight;
    const Scalar adv = b.advantages[static_cast<std::size_t>(i)];
    const Scalar sgn = adv < Scalar(0) ? Scalar(-1) : Scalar(1);
    const Scalar cap =
        adv < Scalar(0) && o.clip_ratio_c ? -adv * static_cast<Scalar>(*o.clip_ratio_c) : kInf;
    const TokenRowConsts<Packet> c{ei::pset1<Packet>(sgn * (adv < Scalar(0) ? lo : hi)),
                                   ei::pset1<Packet>(sgn),
                                   ei::pset1<Packet>(-std::abs(adv)),
                                   ei::pset1<Packet>(w),
                                   ei::pset1<Packet>(w * beta),
                                   ei::pset1<Packet>(cap),
                                   clamp};
    Scalar* grad_row = grad == nullptr ? nullptr : grad + i * grad_stride;
    if (adv == Scalar(0)) {
      token_row<Kind, Surrogate::none>(b, i, c, grad_row, s, mask_row.count, mask_row.prefix);
    } else if (extras) {
      token_row<Kind, Surrogate::clipped_extras>(b, i, c, grad_row, s, mask_row.count,
                                                 mask_row.prefix);
    } else {
      token_row<Kind, Surrogate::clipped>(b, i, c, grad_row, s, mask_row.count, mask_row.prefix);
    }
  }
  Scalar check = ei::predux(s.check);
  const Scalar kl_sum = ei::predux(s.kl);
  if constexpr (kKlCarriesCheck<Kind>) check += kl_sum;
  if (!std::isfinite(check)) {  // (huge finite values can overflow: locate decides)
    for (core::Index i = 0; i < rows; ++i) {
      if (auto r = locate_non_finite(b, i, Kind != KlKind::none); !r)
        return core::fail(r.error().code, r.error().message);
    }
  }
  if (fused) total = counted;
  const Scalar policy = ei::predux(s.policy);
  GrpoLoss<Scalar> out;
  out.loss = policy + beta * ei::predux(s.kl_w);
  out.policy_loss = policy;
  out.tokens = static_cast<core::Index>(total);
  out.kl = kl_sum / std::max(Scalar(1), total);
  out.clip_fraction = ei::predux(s.clipped) / std::max(Scalar(1), total);
  return out;
}

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

template <KlKind Kind, typename Scalar>
core::Result<GrpoLoss<Scalar>> loss_dispatch_importance(const GrpoBatch<Scalar>& b,
                                                        const GrpoOptions& o, Scalar* grad,
                                                        core::Index stride, Scalar total,
                                                        core::Index max_len, bool fused) {
  if (o.importance == ImportanceLevel::token)
    return token_rows<Kind>(b, o, grad, stride, total, max_len, fused);
  return sequence_rows<Kind>(b, o, grad, stride, total, max_len);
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
  const auto same = [&](const TokenMatrixRef<Scalar>& m) {
    return m.rows() == rows && m.cols() == cols;
  };
  if (!same(b.old_logp))
    throw core::InvalidArgument("grpo_loss: " + shape("old_logp", b.old_logp) + ", " +
                                shape("logp", b.logp));
  if (!same(b.mask))
    throw core::InvalidArgument("grpo_loss: " + shape("mask", b.mask) + ", " +
                                shape("logp", b.logp));
  const bool has_ref = b.ref_logp.size() != 0;
  if (has_ref && !same(b.ref_logp)) {
    throw core::InvalidArgument("grpo_loss: " + shape("ref_logp", b.ref_logp) + ", " +
                                shape("logp", b.logp));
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
      return core::fail(core::Errc::non_finite, "advantages[" + std::to_string(i) +
                                                    "] = " + std::to_string(b.advantages[i]) +
                                                    " is not finite");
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
  if (b.num_items_in_batch &&
      !(*b.num_items_in_batch > Scalar(0) && std::isfinite(*b.num_items_in_batch))) {
    if (fused) check_mask_rows(b, 0);
    throw core::InvalidArgument("grpo_loss: num_items_in_batch must be positive and finite");
  }
  if (!has_ref)
    return loss_dispatch_importance<KlKind::none>(b, o, grad, grad_stride, total, max_len, fused);
  switch (o.kl) {
    case KlEstimator::k1:
      return loss_dispatch_importance<KlKind::k1>(b, o, grad, grad_stride, total, max_len, fused);
    case KlEstimator::k2:
      return loss_dispatch_importance<KlKind::k2>(b, o, grad, grad_stride, total, max_len, fused);
    case KlEstimator::k3:
      return loss_dispatch_importance<KlKind::k3>(b, o, grad, grad_stride, total, max_len, fused);
    case KlEstimator::low_var_kl:
      return loss_dispatch_importance<KlKind::low_var_kl>(b, o, grad, grad_stride, total, max_len,
                                                          fused);
    case KlEstimator::abs:
      return loss_dispatch_importance<KlKind::abs>(b, o, grad, grad_stride, total, max_len, fused);
  }
  return loss_dispatch_importance<KlKind::k3>(b, o, grad, grad_stride, total, max_len, fused);
}

}  // namespace lrft::rl::detail
