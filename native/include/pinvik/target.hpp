// One IK goal: where an effector bone's tail (or head) should be, and optionally how it should turn.
#pragma once
#include "pinvik/types.hpp"

namespace pinvik {

struct Target {
  int bone = 0;
  Vec3 position = Vec3::Zero();        // goal in armature space
  bool use_rotation = false;
  Mat3 rotation = Mat3::Identity();    // goal rotation of the effector bone, armature space
  double weight = 1.0;
  double rotation_weight = 1.0;        // relative to `weight`
  int chain = 0;                       // 0 = up to the root; k = the effector and k-1 ancestors
  bool use_tail = true;                // effector point: tail (default) or head of `bone`
  bool use_pole = false;               // analytic method: bend plane through the chain root,
  Vec3 pole = Vec3::Zero();            //   the goal and this point (armature space),
  double pole_angle = 0.0;             //   turned by pole_angle radians about root->goal
  // Targets of a higher priority are met first; those of the lowest then get as near as they can in
  // the null space of all the others (a drag's pins hold while the dragged bone follows the mouse).
  int priority = 0;
};

}  // namespace pinvik
