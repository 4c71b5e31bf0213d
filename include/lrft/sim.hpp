#pragma once
/// \file
/// The sim layer: the built-in kinematic arm simulator (robots, kinematics, action conventions,
/// scenes, tasks, the episode API, the scripted expert, pictures). Inverse kinematics with
/// Ceres is in lrft/sim/ik.hpp (target lrft::ceres, gathered by lrft/ceres.hpp).

#include "lrft/sim/control.hpp"
#include "lrft/sim/env.hpp"
#include "lrft/sim/expert.hpp"
#include "lrft/sim/kinematics.hpp"
#include "lrft/sim/render.hpp"
#include "lrft/sim/robot.hpp"
#include "lrft/sim/scene.hpp"
#include "lrft/sim/task_spec.hpp"
#include "lrft/sim/tasks.hpp"
