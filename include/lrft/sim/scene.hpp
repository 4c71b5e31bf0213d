#pragma once
/// \file
/// A kinematic tabletop scene: a table plane, rigid objects (boxes, cylinders, spheres), support
/// regions (plates, towels, baskets, a toaster slot, a hook), drawers on prismatic joints with a
/// handle, and the grasping rules that replace contact physics:
///  - a gripper that closes with the tool point within tolerance of an object's grasp point,
///    on an object no wider than the opening, attaches it (the fingers stop at its width);
///  - an attached object follows the tool rigidly (position and yaw);
///  - opening wider than the object releases it and it settles straight down onto the highest
///    support under its centre (another object's top, a support region, the table);
///  - a grasped drawer handle moves along the drawer's axis with the tool, within its range.
/// All positions are in the robot's base frame, metres.
#include <Eigen/Core>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace lrft::sim {

/// The shape of an object; `half_extents` of Object reads by shape.
enum class Shape {
  box,       ///< half_extents = (x, y, z) half sizes (z up).
  cylinder,  ///< half_extents = (radius, radius, half height), axis up.
  sphere,    ///< half_extents = (radius, radius, radius).
};

/// A rigid object or support region on the table.
struct Object {
  std::string name;                                ///< Unique name used by instructions and goals.
  Shape shape = Shape::box;                        ///< Geometry.
  Eigen::Vector3d half_extents{0.02, 0.02, 0.02};  ///< Half sizes (see Shape).
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  ///< Centre, base frame.
  double yaw = 0;                                      ///< Rotation about the vertical, rad.
  bool graspable = true;                               ///< Whether the gripper can pick it up.
  bool support = false;      ///< Whether other objects can be placed on / in it.
  double support_depth = 0;  ///< How far below its top placed objects rest (basket, slot).
  double grip = 0;           ///< Width the fingers close to (0: the footprint's smaller side).
  std::array<std::uint8_t, 3> color{128, 128, 128};  ///< For pictures.

  /// Height of the object's top surface.
  [[nodiscard]] double top() const { return position.z() + half_extents.z(); }
  /// Height at which objects placed on / in it rest (their bottom).
  [[nodiscard]] double rest_height() const { return top() - support_depth; }
  /// The width the fingers close to around it.
  [[nodiscard]] double grasp_width() const {
    return grip > 0 ? grip : 2 * std::min(half_extents.x(), half_extents.y());
  }
  /// Half of the footprint's diagonal (the bounding-box half-diagonal of SimplerEnv's rules).
  [[nodiscard]] double half_diagonal() const {
    return std::hypot(half_extents.x(), half_extents.y());
  }
  /// Whether a point's xy lies on the footprint, grown by `margin`.
  [[nodiscard]] bool footprint_contains(const Eigen::Vector3d& p, double margin = 0) const {
    const Eigen::Vector2d d = p.head<2>() - position.head<2>();
    if (shape != Shape::box) return d.norm() <= half_extents.x() + margin;
    const double c = std::cos(yaw), s = std::sin(yaw);
    const double lx = c * d.x() + s * d.y(), ly = -s * d.x() + c * d.y();
    return std::abs(lx) <= half_extents.x() + margin && std::abs(ly) <= half_extents.y() + margin;
  }
};

/// A drawer: a prismatic joint along `axis` (unit, the opening direction) with a handle.
struct Drawer {
  std::string name;                                         ///< "top", "middle", ...
  Eigen::Vector3d closed_handle = Eigen::Vector3d::Zero();  ///< Handle position when closed.
  Eigen::Vector3d axis = -Eigen::Vector3d::UnitX();         ///< Opening direction.
  double opening = 0;                                       ///< Joint position, m.
  double max_opening = 0.3;                                 ///< Joint range upper end, m.
  Eigen::Vector3d half_extents{0.2, 0.2, 0.06};             ///< For pictures: the drawer box.
  std::string interior;        ///< Name of the support object inside it (empty: none).
  bool interior_moves = true;  ///< Whether the interior slides with the joint (false: a door).

  /// Where the handle is now.
  [[nodiscard]] Eigen::Vector3d handle() const { return closed_handle + opening * axis; }
};

/// Tolerances of the grasping rules.
struct GraspRules {
  double position_tolerance = 0.02;  ///< Largest horizontal distance tool point - grasp point, m.
  double height_tolerance = 0.02;    ///< Largest distance of the tool point below the centre, m.
  double release_margin = 0.004;     ///< Opening beyond the object's width that releases it, m.
};

/// What the gripper holds.
struct Held {
  enum class Kind { nothing, object, drawer };
  Kind kind = Kind::nothing;  ///< Nothing, an object or a drawer handle.
  int index = -1;             ///< Index into Scene::objects or Scene::drawers.
  Eigen::Vector3d offset =
      Eigen::Vector3d::Zero();  ///< Object position minus tool position at grasp.
  double yaw_offset = 0;        ///< Object yaw minus tool yaw at grasp.
  double grasp_opening = 0;     ///< Drawer opening at grasp.
  Eigen::Vector3d grasp_tool = Eigen::Vector3d::Zero();  ///< Tool position at grasp.
};

/// Objects, drawers, the table and what the gripper holds.
struct Scene {
  double table_height = 0;      ///< Table top, base frame z.
  std::vector<Object> objects;  ///< Objects and support regions.
  std::vector<Drawer> drawers;  ///< Drawers.
  Held held;                    ///< What the gripper holds.
  GraspRules rules;             ///< Grasp tolerances.

  /// Index of the object named `name`, -1 if none.
  [[nodiscard]] int find(std::string_view name) const {
    for (std::size_t i = 0; i < objects.size(); ++i) {
      if (objects[i].name == name) return static_cast<int>(i);
    }
    return -1;
  }

  /// The height an object released at `position` comes to rest at (its bottom), from the
  /// supports under it: the table, support regions, and the tops of other objects.
  [[nodiscard]] double support_height_under(int index, const Eigen::Vector3d& position) const {
    double height = table_height;
    const double bottom = position.z() - objects[static_cast<std::size_t>(index)].half_extents.z();
    for (std::size_t i = 0; i < objects.size(); ++i) {
      if (static_cast<int>(i) == index) continue;
      const Object& other = objects[i];
      if (!other.footprint_contains(position)) continue;
      const double h = other.support ? other.rest_height() : other.top();
      if (h <= bottom + 0.03) height = std::max(height, h);
    }
    return height;
  }

  /// Drops object `index` straight down onto what is under it.
  void settle(int index) {
    Object& object = objects[static_cast<std::size_t>(index)];
    object.position.z() = support_height_under(index, object.position) + object.half_extents.z();
  }

  /// Applies the grasping rules after the arm moved: `tool` is the tool point, `tool_yaw` the
  /// tool's heading, `width_before` / `width_now` the opening before and after this step and
  /// `target_width` the opening the gripper is commanded to. An object in the grasp zone is
  /// attached once the closing fingers reach its width. Returns the narrowest the fingers can
  /// now close (a held object's width; 0 when nothing is held).
  double update_grasp(const Eigen::Vector3d& tool, double tool_yaw, double width_before,
                      double width_now, double target_width) {
    if (held.kind == Held::Kind::object) {
      Object& object = objects[static_cast<std::size_t>(held.index)];
      if (target_width > object.grasp_width() + rules.release_margin) {
        const int index = held.index;
        held = Held{};
        settle(index);
        return 0;
      }
      object.position = tool + held.offset;
      object.yaw = tool_yaw + held.yaw_offset;
      return object.grasp_width();
    }
    if (held.kind == Held::Kind::drawer) {
      Drawer& drawer = drawers[static_cast<std::size_t>(held.index)];
      if (target_width > kHandleWidth + rules.release_margin) {
        held = Held{};
        return 0;
      }
      const double before = drawer.opening;
      drawer.opening = std::clamp(held.grasp_opening + (tool - held.grasp_tool).dot(drawer.axis),
                                  0.0, drawer.max_opening);
      move_interior(drawer, drawer.opening - before);
      return kHandleWidth;
    }
    if (target_width >= width_before) return 0;  // not closing
    for (std::size_t i = 0; i < objects.size(); ++i) {
      const Object& object = objects[i];
      if (!object.graspable || object.grasp_width() > width_before + 1e-9 ||
          width_now > object.grasp_width() + 1e-3) {
        continue;
      }
      const Eigen::Vector3d d = object.position - tool;
      // The tool point must be within the tolerance of the centre's height or above it, at most
      // to the top: fingers close around the upper part of a tall object too.
      const bool height_ok = -d.z() <= object.half_extents.z() && d.z() <= rules.height_tolerance;
      if (d.head<2>().norm() <= rules.position_tolerance && height_ok) {
        held.kind = Held::Kind::object;
        held.index = static_cast<int>(i);
        held.offset = d;
        held.yaw_offset = object.yaw - tool_yaw;
        return object.grasp_width();
      }
    }
    for (std::size_t i = 0; i < drawers.size(); ++i) {
      if ((drawers[i].handle() - tool).norm() <= rules.position_tolerance &&
          width_before >= kHandleWidth && width_now <= kHandleWidth + 1e-3) {
        held.kind = Held::Kind::drawer;
        held.index = static_cast<int>(i);
        held.grasp_opening = drawers[i].opening;
        held.grasp_tool = tool;
        return kHandleWidth;
      }
    }
    return 0;
  }

  /// Slides a drawer's interior, and what rests in it, by `delta` along the drawer's axis.
  void move_interior(const Drawer& drawer, double delta) {
    if (drawer.interior.empty() || !drawer.interior_moves || delta == 0) return;
    const int inside = find(drawer.interior);
    if (inside < 0) return;
    Object& region = objects[static_cast<std::size_t>(inside)];
    for (std::size_t i = 0; i < objects.size(); ++i) {
      if (static_cast<int>(i) == inside ||
          (held.kind == Held::Kind::object && held.index == static_cast<int>(i)))
        continue;
      Object& o = objects[i];
      const double bottom = o.position.z() - o.half_extents.z();
      if (region.footprint_contains(o.position) && std::abs(bottom - region.rest_height()) < 0.01) {
        o.position += delta * drawer.axis;
      }
    }
    region.position += delta * drawer.axis;
  }

  /// The width of a drawer handle bar, m.
  static constexpr double kHandleWidth = 0.01;
};

}  // namespace lrft::sim
