#pragma once
/// \file
/// The three robots of the simulator as serial chains: WidowX 250 6-DoF (BridgeData V2 /
/// SimplerEnv), Google Robot (Fractal / SimplerEnv) and Franka Panda (LIBERO / robosuite v1.4.0).
///
/// Every constant below is read from the robot's public description (the URDF SimplerEnv loads
/// for the WidowX and the Google Robot, robosuite v1.4.0's MJCF for the Panda; docs/sim.md names
/// repository and commit); the tests compare the chains and their forward kinematics with
/// reference figures computed from those files (data/robots).
#include "lrft/core/errors.hpp"
#include "lrft/core/result.hpp"

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cmath>
#include <cstddef>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::sim {

/// The most actuated joints of any robot here (the Panda and the Google Robot have 7).
inline constexpr int kMaxDof = 7;

/// The kind of a chain joint, as in URDF.
enum class JointType { revolute, prismatic, fixed };

/// One joint of a serial chain, in URDF terms: child = parent * Trans(xyz) * RotZ(y)RotY(p)RotX(r),
/// then the joint's motion about / along `axis` in the child frame.
struct ChainJoint {
  std::string_view name;              ///< The joint's name in the description file.
  std::string_view parent;            ///< The parent link.
  std::string_view child;             ///< The child link (the frame this joint produces).
  JointType type = JointType::fixed;  ///< Revolute, prismatic or fixed.
  std::array<double, 3> xyz{};        ///< Origin translation in the parent frame, m.
  std::array<double, 3> rpy{};        ///< Origin rotation (roll, pitch, yaw), rad.
  std::array<double, 3> axis{};       ///< Motion axis in the child frame (zero for fixed joints).
  double lower = 0;                   ///< Lower position limit (rad or m).
  double upper = 0;                   ///< Upper position limit (rad or m).
  double velocity = 0;                ///< Velocity limit (rad/s or m/s).
};

/// The gripper of a robot, reduced to one opening width between the finger pads.
struct GripperSpec {
  double min_width = 0;  ///< Width when fully closed, m.
  double max_width = 0;  ///< Width when fully open, m.
  double speed = 0;      ///< Largest change of width per second, m/s.
};

/// A rigid transform with a rotation matrix: x_parent = rotation * x_child + translation.
template <typename Scalar>
struct Pose {
  Eigen::Matrix<Scalar, 3, 3> rotation = Eigen::Matrix<Scalar, 3, 3>::Identity();  ///< Rotation.
  Eigen::Matrix<Scalar, 3, 1> translation = Eigen::Matrix<Scalar, 3, 1>::Zero();   ///< Translation.

  /// Composition: (a * b) maps b's child frame into a's parent frame.
  friend Pose operator*(const Pose& a, const Pose& b) {
    return {a.rotation * b.rotation, a.rotation * b.translation + a.translation};
  }
  /// The inverse transform.
  [[nodiscard]] Pose inverse() const {
    return {rotation.transpose(), -(rotation.transpose() * translation)};
  }
};

/// The rotation RotZ(yaw) * RotY(pitch) * RotX(roll) (URDF's rpy convention).
template <typename Scalar>
[[nodiscard]] Eigen::Matrix<Scalar, 3, 3> rpy_matrix(Scalar roll, Scalar pitch, Scalar yaw) {
  using std::cos;
  using std::sin;
  const Scalar cr = cos(roll), sr = sin(roll), cp = cos(pitch), sp = sin(pitch), cy = cos(yaw),
               sy = sin(yaw);
  Eigen::Matrix<Scalar, 3, 3> m;
  m << cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr,  //
      sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr,   //
      -sp, cp * sr, cp * cr;
  return m;
}

/// A robot: its serial chain from the base link to the tool frame, limits and home pose.
///
/// Link frames are numbered 0 (the base link) to chain().size() (the tool frame); link i + 1 is
/// the child of chain()[i]. Actuated joints are numbered in chain order (joint_names()).
class Robot {
 public:
  /// Builds a robot from its chain; `home` has one entry per actuated joint.
  Robot(std::string name, std::string_view base_link, std::vector<ChainJoint> chain,
        std::vector<double> home, GripperSpec gripper, double control_rate_hz, std::string source)
      : name_(std::move(name)),
        base_link_(base_link),
        chain_(std::move(chain)),
        gripper_(gripper),
        control_rate_hz_(control_rate_hz),
        source_(std::move(source)) {
    for (const auto& joint : chain_) {
      Origin origin;
      origin.pose.rotation = rpy_matrix(joint.rpy[0], joint.rpy[1], joint.rpy[2]);
      origin.pose.translation = Eigen::Vector3d(joint.xyz[0], joint.xyz[1], joint.xyz[2]);
      origin.axis = Eigen::Vector3d(joint.axis[0], joint.axis[1], joint.axis[2]);
      origin.type = joint.type;
      origin.coordinate_axis = -1;
      for (int k = 0; k < 3; ++k) {
        if (joint.type != JointType::fixed && origin.axis[k] == 1.0 &&
            origin.axis.squaredNorm() == 1.0) {
          origin.coordinate_axis = k;
        }
      }
      origins_.push_back(origin);
      if (joint.type != JointType::fixed) {
        joint_names_.emplace_back(joint.name);
        lower_.push_back(joint.lower);
        upper_.push_back(joint.upper);
        velocity_.push_back(joint.velocity);
      }
    }
    if (joint_names_.size() > static_cast<std::size_t>(kMaxDof) ||
        home.size() != joint_names_.size()) {
      throw core::InvalidArgument("Robot " + name_ +
                                  ": home pose or joint count does not fit the chain");
    }
    home_ = Eigen::VectorXd::Map(home.data(), static_cast<Eigen::Index>(home.size()));
  }

  /// The robot's name: "widowx250", "google_robot" or "franka_panda".
  [[nodiscard]] const std::string& name() const noexcept { return name_; }
  /// The base link (frame 0), whose axes the actions use.
  [[nodiscard]] std::string_view base_link() const noexcept { return base_link_; }
  /// The tool link (last frame).
  [[nodiscard]] std::string_view tool_link() const noexcept { return chain_.back().child; }
  /// Where the constants came from.
  [[nodiscard]] const std::string& source() const noexcept { return source_; }
  /// The chain joints, fixed ones included, from the base outwards.
  [[nodiscard]] std::span<const ChainJoint> chain() const noexcept { return chain_; }
  /// Number of actuated joints.
  [[nodiscard]] int dof() const noexcept { return static_cast<int>(joint_names_.size()); }
  /// Number of link frames (base, every chain child); the last is the tool frame.
  [[nodiscard]] std::size_t frame_count() const noexcept { return chain_.size() + 1; }
  /// Names of the actuated joints, in order.
  [[nodiscard]] const std::vector<std::string>& joint_names() const noexcept {
    return joint_names_;
  }
  /// Lower position limits of the actuated joints.
  [[nodiscard]] Eigen::Map<const Eigen::VectorXd> lower() const { return map(lower_); }
  /// Upper position limits of the actuated joints.
  [[nodiscard]] Eigen::Map<const Eigen::VectorXd> upper() const { return map(upper_); }
  /// Velocity limits of the actuated joints (rad/s or m/s).
  [[nodiscard]] Eigen::Map<const Eigen::VectorXd> velocity_limit() const { return map(velocity_); }
  /// The home configuration of the benchmark the robot comes from.
  [[nodiscard]] const Eigen::VectorXd& home() const noexcept { return home_; }
  /// The gripper's opening range and speed.
  [[nodiscard]] const GripperSpec& gripper() const noexcept { return gripper_; }
  /// Control rate of the benchmark's action interface, Hz.
  [[nodiscard]] double control_rate_hz() const noexcept { return control_rate_hz_; }

  /// Throws InvalidArgument unless `size` is the number of actuated joints.
  void check_joint_count(std::size_t size, std::string_view what = "joint vector") const {
    if (size != joint_names_.size()) {
      throw core::InvalidArgument(std::string(what) + " for " + name_ + " has " +
                                  std::to_string(size) + " entries, expected " +
                                  std::to_string(joint_names_.size()));
    }
  }

  /// Internal: one chain joint's origin, precomputed.
  struct Origin {
    Pose<double> pose;                  ///< Trans(xyz) * Rot(rpy).
    Eigen::Vector3d axis;               ///< Motion axis in the child frame.
    JointType type = JointType::fixed;  ///< Joint kind.
    int coordinate_axis = -1;           ///< 0, 1, 2 when the axis is +x, +y, +z; -1 otherwise.
  };
  /// Internal: precomputed origins, one per chain joint.
  [[nodiscard]] std::span<const Origin> origins() const noexcept { return origins_; }

 private:
  static Eigen::Map<const Eigen::VectorXd> map(const std::vector<double>& v) {
    return {v.data(), static_cast<Eigen::Index>(v.size())};
  }
  std::string name_;
  std::string_view base_link_;
  std::vector<ChainJoint> chain_;
  std::vector<Origin> origins_;
  std::vector<std::string> joint_names_;
  std::vector<double> lower_, upper_, velocity_;
  Eigen::VectorXd home_;
  GripperSpec gripper_;
  double control_rate_hz_ = 1;
  std::string source_;
};

/// The names of the built-in robots.
inline constexpr std::array<std::string_view, 3> kRobotNames = {"widowx250", "google_robot",
                                                                "franka_panda"};

// One joint per line, in the order of the description files.
// clang-format off
/// WidowX 250 6-DoF (wx250s) as SimplerEnv loads it; tool frame ee_gripper_link.
///
/// Source: wx250s.urdf of ManiSkill2_real2sim (SimplerEnv). Home: SimplerEnv's initial qpos
/// (envs/custom_scenes/base_env.py). Gripper: fingers 0.015 .. 0.037 m each (the URDF's
/// left_finger / right_finger, 1 m/s); the width is measured between the finger joints' travel,
/// 2 * (q - 0.015).
inline const Robot& widowx250() {
  static const Robot robot(
      "widowx250", "base_link",
      {
          {"waist", "base_link", "shoulder_link", JointType::revolute, {0.0, 0.0, 0.072}, {0.0, 0.0, 0.0}, {0.0, 0.0, 1.0}, -3.141592653589793, 3.141592653589793, 3.141592653589793},
          {"shoulder", "shoulder_link", "upper_arm_link", JointType::revolute, {0.0, 0.0, 0.03865}, {0.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, -1.8849555921538759, 1.9896753472735358, 3.141592653589793},
          {"elbow", "upper_arm_link", "upper_forearm_link", JointType::revolute, {0.04975, 0.0, 0.25}, {0.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, -2.1467549799530254, 1.6057029118347832, 3.141592653589793},
          {"forearm_roll", "upper_forearm_link", "lower_forearm_link", JointType::revolute, {0.175, 0.0, 0.0}, {0.0, 0.0, 0.0}, {1.0, 0.0, 0.0}, -3.141582653589793, 3.141582653589793, 3.141592653589793},
          {"wrist_angle", "lower_forearm_link", "wrist_link", JointType::revolute, {0.075, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, -1.7453292519943295, 2.1467549799530254, 3.141592653589793},
          {"wrist_rotate", "wrist_link", "gripper_link", JointType::revolute, {0.065, 0.0, 0.0}, {0.0, 0.0, 0.0}, {1.0, 0.0, 0.0}, -3.141582653589793, 3.141582653589793, 3.141592653589793},
          {"ee_arm", "gripper_link", "ee_arm_link", JointType::fixed, {0.043, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, 0.0, 0.0, 0.0},
          {"gripper_bar", "ee_arm_link", "gripper_bar_link", JointType::fixed, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, 0.0, 0.0, 0.0},
          {"ee_bar", "gripper_bar_link", "fingers_link", JointType::fixed, {0.023, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, 0.0, 0.0, 0.0},
          {"ee_gripper", "fingers_link", "ee_gripper_link", JointType::fixed, {0.027575, 0.0, 0.0}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, 0.0, 0.0, 0.0},
      },
      {-0.01840777, 0.0398835, 0.22242722, -0.00460194, 1.36524296, 0.00153398},
      GripperSpec{0.0, 0.044, 2.0}, 5.0, "ManiSkill2_real2sim wx250s.urdf");
  return robot;
}

/// Google Robot (SimplerEnv google_robot_static); tool frame link_gripper_tcp.
///
/// Source: google_robot_meta_sim_fix_wheel_fix_fingertip.urdf of ManiSkill2_real2sim (SimplerEnv).
/// Home: SimplerEnv's initial qpos (envs/custom_scenes/base_env.py). The fingers are revolute (0 = open, 1.3 rad = closed); the
/// opening width is modelled as linear in the closedness, 0.10 m open (a simulator constant,
/// not from the URDF), at the fingers' 1.3 rad/s, i.e. a full close in one second.
inline const Robot& google_robot() {
  static const Robot robot(
      "google_robot", "link_base",
      {
          {"joint_torso", "link_base", "link_torso", JointType::revolute, {9.30157781734657e-16, -7.86343700838104e-17, 0.5945}, {0.0, 0.0, 0.0}, {0.0, 0.0, 1.0}, -4.49, 1.35, 2.0},
          {"joint_shoulder", "link_torso", "link_shoulder", JointType::revolute, {-8.70514704970795e-16, -0.16728852885, 0.113}, {0.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, -2.66, 3.18, 2.0},
          {"joint_bicep", "link_shoulder", "link_bicep", JointType::revolute, {2.06492558283399e-16, 0.00228900000000007, 0.21502852885}, {0.0, 0.0, 0.0}, {0.0, 0.0, 1.0}, -2.13, 3.71, 2.0},
          {"joint_elbow", "link_bicep", "link_elbow", JointType::revolute, {-2.21098558137003e-16, -0.064, 0.1849715}, {0.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, -2.05, 3.79, 2.5},
          {"joint_forearm", "link_elbow", "link_forearm", JointType::revolute, {-2.91747336683945e-16, -0.101, 0.0915000000000024}, {0.0, 0.0, 0.0}, {0.0, 0.0, 1.0}, -2.92, 2.92, 3.0},
          {"joint_wrist", "link_forearm", "link_wrist", JointType::revolute, {3.44300437270003e-16, -0.00604000000000005, 0.2735}, {0.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, -1.79, 1.79, 3.0},
          {"joint_gripper", "link_wrist", "link_gripper", JointType::revolute, {1.38181343846767e-16, 0.00603839999999994, 0.10911}, {0.0, 0.0, 0.0}, {0.0, 0.0, 1.0}, -4.49, 1.35, 3.0},
          {"gripper_tcp_joint", "link_gripper", "link_gripper_tcp", JointType::fixed, {0.0043374896, 0.0018852949, 0.16353297}, {-0.001328879239766479, -0.00443973089771006, -0.0008686511567993004}, {0.0, 0.0, 0.0}, 0.0, 0.0, 0.0},
      },
      {-0.2639457174606611, 0.0831913360274175, 0.5017611504652179, 1.156859026208673, 0.028583671314766423, 1.592598203487462, -1.080652960128774},
      GripperSpec{0.0, 0.10, 0.10}, 3.0,
      "ManiSkill2_real2sim google_robot_meta_sim_fix_wheel_fix_fingertip.urdf");
  return robot;
}

/// Franka Panda as robosuite v1.4.0 models it for LIBERO; tool frame grip_site.
///
/// Source: robosuite v1.4.0's robot.xml and panda_gripper.xml (velocity limits from franka_ros
/// joint_limits.yaml). Home: LIBERO's MountedPanda.init_qpos. Gripper: two slides of 0.04 m each, so 0 .. 0.08 m,
/// at franka_ros' 0.2 m/s per finger.
inline const Robot& franka_panda() {
  static const Robot robot(
      "franka_panda", "link0",
      {
          {"joint1", "link0", "link1", JointType::revolute, {0.0, 0.0, 0.333}, {0.0, 0.0, 0.0}, {0.0, 0.0, 1.0}, -2.8973, 2.8973, 2.175},
          {"joint2", "link1", "link2", JointType::revolute, {0.0, 0.0, 0.0}, {-1.5707963267948963, 0.0, 0.0}, {0.0, 0.0, 1.0}, -1.7628, 1.7628, 2.175},
          {"joint3", "link2", "link3", JointType::revolute, {0.0, -0.316, 0.0}, {1.5707963267948963, 0.0, 0.0}, {0.0, 0.0, 1.0}, -2.8973, 2.8973, 2.175},
          {"joint4", "link3", "link4", JointType::revolute, {0.0825, 0.0, 0.0}, {1.5707963267948963, 0.0, 0.0}, {0.0, 0.0, 1.0}, -3.0718, -0.0698, 2.175},
          {"joint5", "link4", "link5", JointType::revolute, {-0.0825, 0.384, 0.0}, {-1.5707963267948963, 0.0, 0.0}, {0.0, 0.0, 1.0}, -2.8973, 2.8973, 2.61},
          {"joint6", "link5", "link6", JointType::revolute, {0.0, 0.0, 0.0}, {1.5707963267948963, 0.0, 0.0}, {0.0, 0.0, 1.0}, -0.0175, 3.7525, 2.61},
          {"joint7", "link6", "link7", JointType::revolute, {0.088, 0.0, 0.0}, {1.5707963267948963, 0.0, 0.0}, {0.0, 0.0, 1.0}, -2.8973, 2.8973, 2.61},
          {"right_hand_fixed", "link7", "right_hand", JointType::fixed, {0.0, 0.0, 0.1065}, {0.0, 0.0, -0.7858907877735346}, {0.0, 0.0, 0.0}, 0.0, 0.0, 0.0},
          {"right_gripper_fixed", "right_hand", "right_gripper", JointType::fixed, {0.0, 0.0, 0.0}, {0.0, 0.0, -1.5707963267948963}, {0.0, 0.0, 0.0}, 0.0, 0.0, 0.0},
          {"eef_fixed", "right_gripper", "eef", JointType::fixed, {0.0, 0.0, 0.097}, {0.0, 0.0, 0.0}, {0.0, 0.0, 0.0}, 0.0, 0.0, 0.0},
      },
      {0.0, -0.161037389, 0.0, -2.44459747, 0.0, 2.2267522, 0.7853981633974483},
      GripperSpec{0.0, 0.08, 0.4}, 20.0,
      "robosuite v1.4.0 robot.xml, panda_gripper.xml");
  return robot;
}

// clang-format on

/// The robot named `name` ("widowx250", "google_robot", "franka_panda"), or an invalid_argument
/// error listing the names.
[[nodiscard]] inline core::Result<const Robot*> find_robot(std::string_view name) {
  if (name == "widowx250") return &widowx250();
  if (name == "google_robot") return &google_robot();
  if (name == "franka_panda") return &franka_panda();
  return core::fail(
      core::Errc::invalid_argument,
      "unknown robot '" + std::string(name) + "' (known: widowx250, google_robot, franka_panda)");
}

}  // namespace lrft::sim
