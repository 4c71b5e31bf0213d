#pragma once
/// \file
/// CTAR, the continuous trajectory alignment reward: how close the decoded chunk is to the
/// target chunk, step by step (the LifeLong-RFT paper's CTAR; docs/rewards.md):
///
///     CTAR = (1/H) sum_t [ beta * exp(-alpha * d_t) + (1 - beta) * g_t ]
///     d_t  = sum_{j in pose} |pred_tj - target_tj| / |pose|          (0 when pose is empty)
///     g_t  = 1 if every gripper dimension has the target's state, else 0 (1 when there is none)
///     state(x) = x > gripper_threshold
///
/// on normalized chunks; H is the target's horizon. With several gripper dimensions all must
/// agree (the indicator of the paper applied to the gripper vector).

#include "lrft/core/detail/exp_kernels.hpp"
#include "lrft/core/errors.hpp"
#include "lrft/core/types.hpp"

#include <algorithm>
#include <cmath>
#include <span>
#include <string>
#include <type_traits>

namespace lrft::reward {

/// The dimensions CTAR reads, resolved for one action dimension D.
struct CtarDims {
  std::span<const core::Index> pose;  ///< Pose dimensions (empty with default_pose: use 0 .. D-2).
  std::span<const core::Index>
      gripper;                  ///< Gripper dimensions (empty with default_gripper: use D-1).
  bool default_pose = true;     ///< Every dimension but the last.
  bool default_gripper = true;  ///< The last dimension.
};

/// The parameters of CTAR.
struct CtarParams {
  double alpha = 5.0;              ///< Decay of the pose term with the mean L1 distance.
  double beta = 0.8;               ///< Weight of the pose term; 1 - beta weighs the gripper term.
  double gripper_threshold = 0.0;  ///< Gripper state = value > threshold (normalized units).
};

/// CTAR of `pred` against `target` (both H x D, normalized); `dims` must lie in [0, D) (the
/// caller validates them, see ProcessReward). Throws core::InvalidArgument when the shapes differ.
template <typename Scalar = double, typename PredDerived, typename TargetDerived>
[[nodiscard]] Scalar ctar(const Eigen::MatrixBase<PredDerived>& pred,
                          const Eigen::MatrixBase<TargetDerived>& target, const CtarDims& dims,
                          const CtarParams& params) {
  const core::Index h = target.rows();
  const core::Index d = target.cols();
  if (pred.rows() != h || pred.cols() != d || h == 0 || d == 0) {
    throw core::InvalidArgument("ctar: prediction is " + std::to_string(pred.rows()) + " x " +
                                std::to_string(pred.cols()) + ", target " + std::to_string(h) +
                                " x " + std::to_string(d));
  }
  const Scalar alpha = static_cast<Scalar>(params.alpha);
  const Scalar beta = static_cast<Scalar>(params.beta);
  const Scalar threshold = static_cast<Scalar>(params.gripper_threshold);
  const core::Index pose_count =
      dims.default_pose ? d - 1 : static_cast<core::Index>(dims.pose.size());
  // A tile of steps at a time: their distances first, a dimension at a time (contiguous in a
  // column-major chunk), then their
  // exponentials in one call (in double the kernel of the CPU's instruction set,
  // core/detail/exp_kernels.hpp, within 1 ulp of std::exp), then the sum, step by step.
  constexpr core::Index kTile = 64;
  Scalar arg[kTile];
  Scalar decay[kTile];
  bool same[kTile];
  Scalar sum = 0;
  for (core::Index t0 = 0; t0 < h; t0 += kTile) {
    const core::Index n = std::min(kTile, h - t0);
    // Each step's sum adds its dimensions in order, and then arg = -alpha * (l1 / |pose|):
    // the same operations as step by step, a column segment at a time (Eigen's packets).
    Eigen::Map<Eigen::Array<Scalar, Eigen::Dynamic, 1>> l1(arg, n);
    l1.setZero();
    for (core::Index i = 0; i < pose_count; ++i) {
      const core::Index j = dims.default_pose ? i : dims.pose[static_cast<std::size_t>(i)];
      l1 += (pred.col(j).segment(t0, n).template cast<Scalar>() -
             target.col(j).segment(t0, n).template cast<Scalar>())
                .array()
                .abs();
    }
    if (pose_count > 0) {
      l1 = -alpha * (l1 / static_cast<Scalar>(pose_count));
    } else {
      l1 = -alpha * Scalar(0);
    }
    const auto agree = [&](core::Index j) {
      for (core::Index k = 0; k < n; ++k) {
        same[k] = same[k] && ((static_cast<Scalar>(pred(t0 + k, j)) > threshold) ==
                              (static_cast<Scalar>(target(t0 + k, j)) > threshold));
      }
    };
    std::fill(same, same + n, true);
    if (dims.default_gripper) {
      agree(d - 1);
    } else {
      for (const core::Index j : dims.gripper) agree(j);
    }
    if constexpr (std::is_same_v<Scalar, double>) {
      core::detail::exp_into(arg, decay, static_cast<std::size_t>(n));
    } else {
      for (core::Index k = 0; k < n; ++k) decay[k] = std::exp(arg[k]);
    }
    for (core::Index k = 0; k < n; ++k) {
      sum += beta * decay[k] + (Scalar(1) - beta) * (same[k] ? Scalar(1) : Scalar(0));
    }
  }
  return sum / static_cast<Scalar>(h);
}

}  // namespace lrft::reward
