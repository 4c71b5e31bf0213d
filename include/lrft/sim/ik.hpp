// lrft: requires ceres
#pragma once
/// \file
/// Inverse kinematics of a tool pose with Ceres: least squares over the actuated joints with
/// the joint limits as parameter bounds, warm-started at the current configuration, and a
/// damped-least-squares fallback when Ceres does not reach the tolerance.
#include "lrft/core/result.hpp"
#include "lrft/sim/kinematics.hpp"
#include "lrft/sim/robot.hpp"

#include <ceres/ceres.h>

#include <span>
#include <string>

namespace lrft::sim {

/// Options of solve_ik.
struct IkOptions {
  double rotation_weight = 0.3;      ///< Weight of the rotation residual (m per rad).
  double position_tolerance = 1e-6;  ///< A solution's largest position error, m.
  double rotation_tolerance = 1e-5;  ///< A solution's largest rotation error, rad.
  int max_iterations = 100;          ///< Ceres iterations.
  bool orientation = true;           ///< Whether the rotation is part of the target.
};

namespace detail {
/// Residual [p(q) - p*; w * vee(R*^T R(q) - R(q)^T R*) / 2] (zero exactly at the target; the
/// rotation part is sin(angle) * axis, smooth everywhere).
template <int Dof>
struct IkResidual {
  const Robot* robot;
  Pose<double> target;
  double rotation_weight;
  bool orientation;

  template <typename T>
  bool operator()(const T* q, T* residual) const {
    const Pose<T> pose = tool_pose<T>(*robot, std::span<const T>(q, Dof));
    for (int i = 0; i < 3; ++i) residual[i] = pose.translation[i] - T(target.translation[i]);
    if (!orientation) {
      for (int i = 3; i < 6; ++i) residual[i] = T(0);
      return true;
    }
    const Eigen::Matrix<T, 3, 3> E = target.rotation.transpose().template cast<T>() * pose.rotation;
    const T w(rotation_weight * 0.5);
    residual[3] = w * (E(2, 1) - E(1, 2));
    residual[4] = w * (E(0, 2) - E(2, 0));
    residual[5] = w * (E(1, 0) - E(0, 1));
    return true;
  }
};

template <int Dof>
void ceres_solve(const Robot& robot, const Pose<double>& target, const IkOptions& options,
                 double* q) {
  ceres::Problem problem;
  auto* cost = new ceres::AutoDiffCostFunction<IkResidual<Dof>, 6, Dof>(
      new IkResidual<Dof>{&robot, target, options.rotation_weight, options.orientation});
  problem.AddResidualBlock(cost, nullptr, q);
  for (int j = 0; j < Dof; ++j) {
    problem.SetParameterLowerBound(q, j, robot.lower()[j]);
    problem.SetParameterUpperBound(q, j, robot.upper()[j]);
  }
  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.function_tolerance = 1e-16;
  solver_options.parameter_tolerance = 1e-14;
  solver_options.gradient_tolerance = 1e-16;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
}

inline bool ik_converged(const Robot& robot, const Pose<double>& target, const JointVector& q,
                         const IkOptions& options) {
  const auto pose = tool_pose<double>(robot, {q.data(), static_cast<std::size_t>(q.size())});
  const auto e = pose_error(target, pose);
  return e.head<3>().norm() <= options.position_tolerance &&
         (!options.orientation || e.tail<3>().norm() <= options.rotation_tolerance);
}
}  // namespace detail

/// Joint positions within the limits that put the tool frame at `target` (base_from_tool),
/// starting from `seed` (the current configuration). Tries Ceres (bounds = joint limits), then
/// damped least squares from the seed; fails with Errc::unreachable when neither reaches the
/// tolerance, and with Errc::invalid_argument / non_finite for a bad seed or target. The seed
/// is never modified: a caller that keeps its configuration on failure "stays put".
[[nodiscard]] inline core::Result<JointVector> solve_ik(const Robot& robot,
                                                        const Pose<double>& target,
                                                        std::span<const double> seed,
                                                        const IkOptions& options = {}) {
  if (seed.size() != static_cast<std::size_t>(robot.dof())) {
    return core::fail(core::Errc::shape_mismatch,
                      "solve_ik: seed has " + std::to_string(seed.size()) + " joints, " +
                          robot.name() + " has " + std::to_string(robot.dof()));
  }
  if (!target.translation.allFinite() || !target.rotation.allFinite()) {
    return core::fail(core::Errc::non_finite, "solve_ik: target pose is not finite");
  }
  if ((target.rotation.transpose() * target.rotation - Eigen::Matrix3d::Identity()).norm() > 1e-6) {
    return core::fail(core::Errc::invalid_argument, "solve_ik: target rotation is not orthonormal");
  }
  JointVector q(robot.dof());
  for (int j = 0; j < robot.dof(); ++j) {
    const double v = seed[static_cast<std::size_t>(j)];
    if (!std::isfinite(v))
      return core::fail(core::Errc::non_finite, "solve_ik: seed is not finite");
    q[j] = std::clamp(v, robot.lower()[j], robot.upper()[j]);
  }
  const JointVector start = q;
  switch (robot.dof()) {
    case 6:
      detail::ceres_solve<6>(robot, target, options, q.data());
      break;
    case 7:
      detail::ceres_solve<7>(robot, target, options, q.data());
      break;
    default:
      return core::fail(core::Errc::invalid_argument, "solve_ik: unsupported joint count");
  }
  if (detail::ik_converged(robot, target, q, options)) return q;
  q = start;
  DlsOptions dls;
  dls.max_iterations = 200;
  dls.damping = 1e-2;
  dls.rotation_weight = options.orientation ? options.rotation_weight : 0.0;
  dls.position_tolerance = options.position_tolerance * 0.5;
  dls.rotation_tolerance = options.rotation_tolerance * 0.5;
  solve_dls(robot, target, q, dls);
  if (detail::ik_converged(robot, target, q, options)) return q;
  const auto reached = tool_pose<double>(robot, {q.data(), static_cast<std::size_t>(q.size())});
  return core::fail(core::Errc::unreachable,
                    "solve_ik: " + robot.name() + " cannot reach the target (closest: " +
                        std::to_string((reached.translation - target.translation).norm()) +
                        " m away)");
}

}  // namespace lrft::sim
