#pragma once
/// \file
/// Forward kinematics of every link and of the tool frame, the geometric Jacobian, rotation
/// helpers (axis-angle exp / log) and a damped-least-squares inverse kinematics step.
///
/// FK follows URDF: frame(child) = frame(parent) * Trans(xyz) * Rot(rpy) * Motion(q), with
/// Motion a rotation by q about `axis` (revolute) or a translation q * axis (prismatic).
/// Templated on the scalar so that Ceres can differentiate through it (ceres::Jet).
#include "lrft/core/errors.hpp"
#include "lrft/sim/robot.hpp"

#include <Eigen/Core>
#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <span>
#include <string>

namespace lrft::sim {

/// The geometric Jacobian: rows 0..2 d(tool position)/dq, rows 3..5 angular velocity / dq,
/// both in base axes; one column per actuated joint.
using Jacobian = Eigen::Matrix<double, 6, Eigen::Dynamic, 0, 6, kMaxDof>;

/// A joint vector without heap allocation (up to kMaxDof entries).
using JointVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxDof, 1>;

namespace detail {
/// Rodrigues' formula R = I + sin(q) [a]x + (1 - cos(q)) [a]x^2 for a unit axis a.
template <typename Scalar>
Eigen::Matrix<Scalar, 3, 3> axis_rotation(const Eigen::Vector3d& axis, const Scalar& q) {
  using std::cos;
  using std::sin;
  const Scalar c = cos(q), s = sin(q), v = Scalar(1) - c;
  const Scalar x(axis.x()), y(axis.y()), z(axis.z());
  Eigen::Matrix<Scalar, 3, 3> m;
  m << c + x * x * v, x * y * v - z * s, x * z * v + y * s,  //
      y * x * v + z * s, c + y * y * v, y * z * v - x * s,   //
      z * x * v - y * s, z * y * v + x * s, c + z * z * v;
  return m;
}

/// frame = frame * Motion(q) for one chain joint, with a fast path for +x/+y/+z axes.
template <typename Scalar>
void apply_motion(const Robot::Origin& origin, const Scalar& q, Pose<Scalar>& frame) {
  using std::cos;
  using std::sin;
  if (origin.type == JointType::prismatic) {
    frame.translation += frame.rotation * (origin.axis.template cast<Scalar>() * q);
    return;
  }
  if (origin.coordinate_axis >= 0) {
    // Right-multiplying by a rotation about coordinate axis k mixes the two other columns.
    const int a = (origin.coordinate_axis + 1) % 3, b = (origin.coordinate_axis + 2) % 3;
    const Scalar c = cos(q), s = sin(q);
    const Eigen::Matrix<Scalar, 3, 1> col_a = frame.rotation.col(a), col_b = frame.rotation.col(b);
    frame.rotation.col(a) = c * col_a + s * col_b;
    frame.rotation.col(b) = c * col_b - s * col_a;
    return;
  }
  frame.rotation = frame.rotation * axis_rotation(origin.axis, q);
}

/// frame = frame * origin (the constant part of a chain joint).
template <typename Scalar>
void apply_origin(const Robot::Origin& origin, Pose<Scalar>& frame) {
  frame.translation += frame.rotation * origin.pose.translation.template cast<Scalar>();
  frame.rotation = frame.rotation * origin.pose.rotation.template cast<Scalar>();
}
}  // namespace detail

/// Poses of every link frame in the base frame: out[0] = identity (base), out[i + 1] = child of
/// chain()[i]; out.back() is the tool frame. Throws InvalidArgument on wrong sizes.
template <typename Scalar>
void link_poses(const Robot& robot, std::span<const Scalar> q, std::span<Pose<Scalar>> out) {
  robot.check_joint_count(q.size());
  if (out.size() != robot.frame_count()) {
    throw core::InvalidArgument("link_poses: output span needs " +
                                std::to_string(robot.frame_count()) + " poses");
  }
  Pose<Scalar> frame;
  out[0] = frame;
  std::size_t k = 0;
  const auto origins = robot.origins();
  for (std::size_t i = 0; i < origins.size(); ++i) {
    detail::apply_origin(origins[i], frame);
    if (origins[i].type != JointType::fixed) detail::apply_motion(origins[i], q[k++], frame);
    out[i + 1] = frame;
  }
}

/// The tool frame's pose in the base frame (base_from_tool). Throws InvalidArgument when q has
/// the wrong length.
template <typename Scalar>
[[nodiscard]] Pose<Scalar> tool_pose(const Robot& robot, std::span<const Scalar> q) {
  robot.check_joint_count(q.size());
  Pose<Scalar> frame;
  std::size_t k = 0;
  for (const auto& origin : robot.origins()) {
    detail::apply_origin(origin, frame);
    if (origin.type != JointType::fixed) detail::apply_motion(origin, q[k++], frame);
  }
  return frame;
}

/// The tool pose and, when J_tool_q is not null, the geometric Jacobian at q:
/// column j = [z_j x (p_tool - p_j); z_j] for a revolute joint with world axis z_j through p_j,
/// [z_j; 0] for a prismatic one (the standard geometric Jacobian, e.g. Siciliano et al. 3.30).
inline Pose<double> tool_pose_and_jacobian(const Robot& robot, std::span<const double> q,
                                           Jacobian* J_tool_q) {
  robot.check_joint_count(q.size());
  Pose<double> frame;
  std::array<Eigen::Vector3d, kMaxDof> axes, points;
  std::array<bool, kMaxDof> prismatic{};
  std::size_t k = 0;
  for (const auto& origin : robot.origins()) {
    detail::apply_origin(origin, frame);
    if (origin.type != JointType::fixed) {
      axes[k] = frame.rotation * origin.axis;
      points[k] = frame.translation;
      prismatic[k] = origin.type == JointType::prismatic;
      detail::apply_motion(origin, q[k], frame);
      ++k;
    }
  }
  if (J_tool_q != nullptr) {
    J_tool_q->resize(6, static_cast<Eigen::Index>(k));
    for (std::size_t j = 0; j < k; ++j) {
      const auto c = static_cast<Eigen::Index>(j);
      if (prismatic[j]) {
        J_tool_q->col(c) << axes[j], Eigen::Vector3d::Zero();
      } else {
        J_tool_q->col(c) << axes[j].cross(frame.translation - points[j]), axes[j];
      }
    }
  }
  return frame;
}

/// The rotation exp([w]x) of an axis-angle vector w (angle = |w|).
template <typename Scalar>
[[nodiscard]] Eigen::Matrix<Scalar, 3, 3> axis_angle_matrix(const Eigen::Matrix<Scalar, 3, 1>& w) {
  using std::sqrt;
  const Scalar angle = sqrt(w.squaredNorm());
  if (angle < Scalar(1e-12)) {
    Eigen::Matrix<Scalar, 3, 3> m = Eigen::Matrix<Scalar, 3, 3>::Identity();
    m(0, 1) = -w.z();
    m(0, 2) = w.y();
    m(1, 0) = w.z();
    m(1, 2) = -w.x();
    m(2, 0) = -w.y();
    m(2, 1) = w.x();
    return m;
  }
  const Eigen::Vector3d axis(w.x() / angle, w.y() / angle, w.z() / angle);
  return detail::axis_rotation(axis, angle);
}

/// The axis-angle vector w with exp([w]x) = R, |w| in [0, pi] (the rotation log).
[[nodiscard]] inline Eigen::Vector3d rotation_log(const Eigen::Matrix3d& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.axis() * aa.angle();
}

/// Roll, pitch, yaw with R = RotZ(yaw) RotY(pitch) RotX(roll).
[[nodiscard]] inline Eigen::Vector3d rotation_rpy(const Eigen::Matrix3d& R) {
  const double pitch = std::atan2(-R(2, 0), std::hypot(R(0, 0), R(1, 0)));
  return {std::atan2(R(2, 1), R(2, 2)), pitch, std::atan2(R(1, 0), R(0, 0))};
}

/// The 6-vector pose error [p_target - p; log(R_target R^T)] in base axes.
[[nodiscard]] inline Eigen::Matrix<double, 6, 1> pose_error(const Pose<double>& target,
                                                            const Pose<double>& current) {
  Eigen::Matrix<double, 6, 1> e;
  e << target.translation - current.translation,
      rotation_log(target.rotation * current.rotation.transpose());
  return e;
}

/// Options of the damped-least-squares solver.
struct DlsOptions {
  int max_iterations = 8;            ///< Newton-like iterations.
  double damping = 1e-3;             ///< lambda in dq = J^T (J J^T + lambda^2 I)^-1 e.
  double rotation_weight = 0.3;      ///< Weight of the rotation error (m per rad).
  double position_tolerance = 1e-5;  ///< Stop when |position error| is below this, m.
  double rotation_tolerance = 1e-4;  ///< And |rotation error| is below this, rad.
};

/// How far a damped-least-squares solution is from its target.
struct DlsResult {
  double position_error = 0;  ///< |target position - solution's tool position|, m.
  double rotation_error = 0;  ///< Angle of target rotation * solution's rotation^T, rad.
};

/// Damped least squares toward `target` from q (modified in place, clamped to the joint limits
/// after every iteration): dq = J^T (J J^T + lambda^2 I)^-1 e with the rotation rows of J and e
/// scaled by rotation_weight. Returns the remaining error of the final q. Allocation-free.
inline DlsResult solve_dls(const Robot& robot, const Pose<double>& target, JointVector& q,
                           const DlsOptions& options = {}) {
  robot.check_joint_count(static_cast<std::size_t>(q.size()));
  Jacobian J;
  const auto lower = robot.lower();
  const auto upper = robot.upper();
  DlsResult result;
  for (int it = 0; it <= options.max_iterations; ++it) {
    const Pose<double> pose =
        tool_pose_and_jacobian(robot, {q.data(), static_cast<std::size_t>(q.size())}, &J);
    Eigen::Matrix<double, 6, 1> e = pose_error(target, pose);
    result = {e.head<3>().norm(), e.tail<3>().norm()};
    const bool converged = result.position_error < options.position_tolerance &&
                           result.rotation_error < options.rotation_tolerance;
    if (converged || it == options.max_iterations) break;
    e.tail<3>() *= options.rotation_weight;
    J.bottomRows<3>() *= options.rotation_weight;
    Eigen::Matrix<double, 6, 6> A = J * J.transpose();
    A.diagonal().array() += options.damping * options.damping;
    const Eigen::Matrix<double, 6, 1> y = A.ldlt().solve(e);
    q += J.transpose() * y;
    for (Eigen::Index j = 0; j < q.size(); ++j) q[j] = std::clamp(q[j], lower[j], upper[j]);
  }
  return result;
}

}  // namespace lrft::sim
