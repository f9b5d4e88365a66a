// One IK problem laid out for the iterative methods: which DOFs move, their values theta, bounds and
// weights, the residual e(theta) and its Jacobian. The methods (pinv, dls, lm, analytic) all work on it.
#pragma once
#include <tuple>
#include <utility>
#include <vector>

#include "pinvik/skeleton.hpp"
#include "pinvik/rotation.hpp"
#include "pinvik/solver.hpp"
#include "pinvik/target.hpp"

namespace pinvik {

enum class DofKind : int { RotX = 0, RotY = 1, RotZ = 2, Stretch = 3, LocX = 4, LocY = 5, LocZ = 6 };

struct Dof {
  int bone;
  DofKind kind;
  double lower, upper;  // bounds on theta (+-inf when free)
  double weight;        // column weight: 1 - stiffness, ik_stretch^2, or 1
  double beta;          // secondary-objective weight
  double rest;          // theta0 of the secondary objective
};

class Problem {
 public:
  // Validates targets and options against the skeleton; throws std::invalid_argument naming them.
  // With check_scales false, the basis's scales are left to check_scales (a Problem of all targets that
  // solves in units checks with the units' Problems: each needs only its own chains differentiable).
  Problem(const Skeleton& skel, const Mat4List& basis, const std::vector<Target>& targets, const Options& opt,
          bool check_scales = true);

  int dof_count() const { return static_cast<int>(dofs_.size()); }
  int row_count() const { return rows_; }
  const std::vector<Dof>& dofs() const { return dofs_; }
  const std::vector<Target>& targets() const { return targets_; }
  double length_scale() const { return scale_; }
  const Skeleton& skeleton() const { return skel_; }
  const Vec3& angles(int bone) const { return angles_[bone]; }  // swing-twist angles at the last evaluate
  const Mat3& rotation(int bone) const { return rotation_[bone]; }  // what they turn by, S(x, z) T(y)
  int first_dof(int bone) const { return first_dof_[bone]; }     // -1 when the bone has no DOF
  // Bones of target t's chain (effector first), and whether `bone` is in it.
  const std::vector<int>& chain(int t) const { return chains_[t]; }
  bool in_chain(int t, int bone) const { return member_[t * n_ + bone] != 0; }

  // Starts over from another basis (same layout): for the bones the targets need (their chains and
  // everything above), what a new Problem on that basis would hold; basis_for keeps every other bone
  // as the Problem was built (solve_sequence merges only the bones with DOFs).
  void reset(const Mat4List& basis);
  // Throws what reset(basis) would for scales that leave a chain without an exact Jacobian; changes
  // nothing. A sequence checks every pose so before its first frame.
  void check_scales(const Mat4List& basis) const {
    if (check_basis_scales_) check_differentiable(basis);
  }
  // The caller's index of each target, for messages: a Problem of some of the caller's targets (a unit,
  // a group) names them as the caller does.
  void name_targets(std::vector<int> caller) { caller_targets_ = std::move(caller); }
  int caller_target(int t) const { return caller_targets_.empty() ? t : caller_targets_[t]; }
  // For a Problem that solves frame after frame (solve_sequence): reset() keeps the angles of a bone
  // whose new basis is bit for bit the one this Problem made of them, as long as they lie where the
  // decomposition would put them (decomposing again gives them back only to rounding, at a fifth of a
  // frame's cost). solve() decomposes its input.
  void follow_frames() { follows_frames_ = true; }
  void set_goal(int t, const Vec3& position, const Mat3* rotation);
  void set_weight(int t, double weight) { targets_[t].weight = weight; }  // 0 sets a target aside
  const VecX& initial_theta() const { return theta0_; }
  const Mat4List& start_basis() const { return basis_in_; }  // the basis of the last reset (its needed bones)
  void project(VecX& theta) const;  // clamp to bounds, wrap swings past pi

  // FK of the bones the targets need at theta; then the quantities below refer to it.
  void evaluate(const VecX& theta);
  const Mat4List& pose() const { return pose_; }  // of the bones the targets need (poses_bone), else stale
  bool poses_bone(int b) const { return posed_bone_[b] != 0; }
  const Vec3& effector(int t) const { return effector_[t]; }
  const Vec3& position_error(int t) const { return position_error_[t]; }  // goal - effector
  const Vec3& rotation_error(int t) const { return rotation_error_[t]; }  // log(goal * effector^T), or 0
  // Rows: per target 3 position rows scaled by weight / length_scale, then 3 rotation rows scaled by
  // weight * rotation_weight when it has a rotation goal.
  void residual(VecX& e) const;
  double weighted_error() const;  // |residual|^2
  bool within_tolerance() const;
  bool target_within_tolerance(int t) const;  // a target of weight 0 always is
  // At the last evaluate: the goal lies farther from the first head above the effector that nothing
  // in this problem moves than the segments up to it reach, or nearer than the longest of them less
  // the others (they keep their lengths as bones turn; false when a bone may stretch or translate).
  // No restart can reach it.
  bool beyond_own_reach(int t) const;
  // Moves the goal of each target that is out of its own reach at the last evaluate and alone on its
  // chain (no other weighted target's chain holds one of its bones: targets that share bones keep
  // their real goals, so their compromise) to `inset` inside the nearest point its effector can take
  // (towards the goal at the segments' sum from that head, or at their inner bound), until
  // restore_goals(); beyond_own_reach stays true for them meanwhile. Reaching for that point itself
  // would drive the chain straight, a singular pose where rounding (or an overshoot) decides which
  // way it bends when the goal comes back; a point just inside it is reached exactly, the chain still
  // bent the way it was (so a knee stretched out of reach bends forward again, as Blender's IK,
  // starting from the rest pose's bend, bends it). The hinges of their chains (a bone turning about
  // its X or Z axis alone, as Rigify's knees and elbows) are bounded meanwhile on the side of straight
  // they bend to, at most a milliradian short of it (less on long limbs, so the inset point stays
  // within reach): the inset goal lies on both sides, and the other joints' sideways error would
  // otherwise swing a near-straight knee across. With keep_near_sides, the hinges of lone targets
  // within reach are bounded too where they are within 0.1 rad of straight; true when any such bound
  // was set (should it keep a goal from reach, solve_unit solves again without).
  bool inset_goals(double inset, bool keep_near_sides = false);
  void restore_goals();
  // Targets in groups that cannot affect each other (see solver.hpp), each in target order.
  std::vector<std::vector<int>> independent_groups() const;
  // The order to solve them in, as Blender solves its IK trees: targets whose chains share a movable
  // bone form one unit; a unit whose chains move another unit's effector (a face under an eye chain,
  // with an ear chain below it) comes first, and the other is then solved on its result. Within a
  // group the units are `downstream` after the first. Should units move each other both ways, the
  // group is one unit (solved jointly, with the coupled step).
  struct Unit {
    std::vector<int> targets;
    bool downstream = false;  // solved on what units before it in its group made of the basis
  };
  std::vector<Unit> solve_order() const;
  // d(effector position, rotation) / d theta in the residual's row scaling, so that J dtheta ~ e;
  // column weights are not applied.
  // `coupling`, when given, gets the columns the chain rule leaves out: DOFs outside a target's chain
  // that still move its effector (a shared ancestor such as a chest under head and arm chains).
  void jacobian(MatX& J, MatX* coupling = nullptr) const;
  bool has_coupling() const { return has_coupling_; }
  // The linear part of the frame bone b's basis is applied in, at the last evaluate: pose(parent) *
  // offset with full inheritance, else what Blender's mode makes of the parent (inheritance.hpp).
  Mat3 frame_linear(int b) const;

  // The basis the solver returns for theta: rotation (and stretch, root location) replaced,
  // bones without DOFs copied bit for bit.
  const Mat4List& basis_for(const VecX& theta);
  void residuals(std::vector<double>& pos, std::vector<double>& rot) const;

  double secondary(const VecX& theta) const;  // H(theta), unscaled by rest_weight

 private:
  void apply(const VecX& theta);
  void cache_rotation(int bone);
  void swing_terms(int bone, Vec3& swing_y, Eigen::Vector2d& jl) const;
  void check_differentiable(const Mat4List& basis) const;

  const Skeleton& skel_;
  Mat4List basis_in_;
  Options opt_;
  std::vector<Target> targets_;
  std::vector<std::pair<int, Vec3>> real_goals_;  // the goals inset_goals moved, as they were
  std::vector<char> inset_;                       // per target: moved by inset_goals
  std::vector<char> alone_;                       // per target: no other weighted chain shares its bones
  std::vector<std::tuple<int, double, double>> real_bounds_;  // the DOF bounds it moved (dof, lower, upper)
  bool bound_hinge_sides(int t, double inset, double within);  // within: of straight, rad
  int n_;
  int rows_ = 0;
  double scale_ = 1.0;
  std::vector<Dof> dofs_;
  std::vector<std::vector<int>> chains_;
  // beyond_own_reach's bound for target t: the first head above the effector nothing here moves, the
  // segments' sum up to it and the longest of them (invalid when a bone may stretch or translate).
  struct ReachBound {
    Vec3 at = Vec3::Zero();
    double reach = 0.0, longest = 0.0;
    bool valid = false;
  };
  ReachBound reach_bound(int t) const;
  std::vector<char> member_;
  std::vector<char> moves_;   // per target and bone: the bone's DOFs move the effector point
  bool has_coupling_ = false;
  // With other inheritance than full (empty otherwise), per target and bone on its path: the topmost
  // bone below it that does not inherit rotation (its subtree only translates as the bone turns), or
  // -1; and whether any bone below it inherits otherwise than fully.
  std::vector<int> anchor_;
  std::vector<char> partial_below_;
  bool check_basis_scales_ = false;
  bool scales_deferred_ = false;   // the constructor's reset leaves them to check_scales
  std::vector<int> caller_targets_;
  std::vector<int> needed_;        // bones whose pose FK must compute, parents first
  std::vector<char> posed_bone_;   // per bone: in needed_
  std::vector<int> first_dof_;     // per bone: index of its first DOF or -1
  std::vector<BasisParts> parts_;  // split of the input basis per bone
  std::vector<Vec3> angles_;       // working swing-twist angles per bone
  std::vector<char> kept_;         // per bone: reset() kept its angles (scratch)
  // The last basis each bone was decomposed from, and what it gave: without warm starts every frame of
  // a sequence starts from the same basis0 (or the same pose), decomposed once (3 us of a frame's 60 on
  // the benchmark's body).
  struct Decomposed {
    Mat4 basis = Mat4::Zero();
    BasisParts parts;
    Vec3 angles = Vec3::Zero();
    bool valid = false;
  };
  std::vector<Decomposed> decomposed_;
  std::vector<double> stretch_;
  std::vector<Vec3> location_;
  std::vector<Mat3> rotation_;            // per bone: S(x, z) T(y) at the last apply
  struct Swing {  // per bone, at the last apply: the swing and its angle's trigonometry (for the Jacobian)
    Quat q = Quat::Identity();
    double t = 0.0, hs = 0.0, hc = 1.0;
  };
  std::vector<Swing> swing_;
  struct BoxedSwing {
    int bone, jx, jz;  // its RotX and RotZ DOFs (-1: locked)
  };
  std::vector<BoxedSwing> boxed_swings_;  // swings with a limit or one axis locked (see project)
  bool follows_frames_ = false;
  Mat4List work_basis_;  // since the last apply, per DOF bone: what angles_, parts_ and stretch_ make of basis_in_
  Mat4List pose_;
  std::vector<Vec3> effector_, position_error_, rotation_error_;  // of the last evaluate
  VecX theta0_;
  // theta of the last evaluate while the state still holds it (reset, set_goal and another theta's
  // apply clear fresh_): evaluating it again is then free.
  VecX evaluated_;
  bool fresh_ = false;
  // Whether pose_ and work_basis_ still belong to evaluated_ (a new goal keeps them: only the errors
  // must be computed again; so does a reset to the basis they hold, in a sequence).
  bool posed_ = false;
  // Bones above every DOF keep their pose from one evaluate to the next until a reset.
  std::vector<char> follows_dofs_;  // per bone: it has a DOF, or an ancestor has
  bool above_fresh_ = false;
  // Scratch of jacobian(), kept to spare allocations per iteration.
  mutable std::vector<int> jac_rows_;
  mutable std::vector<Mat3> jac_m_, jac_r_, jac_g_;
  mutable std::vector<char> jac_uniform_;
};

}  // namespace pinvik
