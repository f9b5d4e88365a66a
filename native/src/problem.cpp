#include "pinvik/problem.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "pinvik/fk.hpp"
#include "validate.hpp"

namespace pinvik {

using detail::at;
using detail::require;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kSwingCap = M_PI - 1e-9;  // swings beyond pi would decompose to other angles
constexpr double kTwistCap = M_PI - 1e-9;  // a twist of exactly pi reads back as -pi, outside [a, pi]

void validate_options(const Options& o, int n) {
  require(o.max_iterations >= 0 && o.max_iterations <= 100000000, "options.max_iterations must be >= 0");
  require(std::isfinite(o.tolerance) && o.tolerance > 0, "options.tolerance must be finite and > 0");
  require(std::isfinite(o.rotation_tolerance) && o.rotation_tolerance > 0,
          "options.rotation_tolerance must be finite and > 0");
  require(std::isfinite(o.damping) && o.damping >= 0, "options.damping must be finite and >= 0");
  require(std::isfinite(o.step) && o.step > 0 && o.step <= 1, "options.step must lie in (0, 1]");
  require(o.max_halvings >= 0 && o.max_halvings <= 60, "options.max_halvings must lie in [0, 60]");
  require(std::isfinite(o.max_step) && o.max_step > 0, "options.max_step must be finite and > 0");
  require(std::isfinite(o.rest_weight) && o.rest_weight >= 0, "options.rest_weight must be finite and >= 0");
  require(o.restarts >= 0 && o.restarts <= 1000000, "options.restarts must lie in [0, 1000000]");
  require(o.iteration_budget >= 1 && o.iteration_budget <= 100000000,
          "options.iteration_budget must lie in [1, 100000000]");
  require(std::isfinite(o.restart_budget) && o.restart_budget >= 0, "options.restart_budget must be finite and >= 0");
  require(o.threads >= 0 && o.threads <= 4096, "options.threads must lie in [0, 4096]");
  require(o.preferred.empty() || static_cast<int>(o.preferred.size()) == n,
          "options.preferred must be empty or hold one basis per bone");
  for (size_t i = 0; i < o.preferred.size(); ++i)
    detail::require_affine(o.preferred[i], [&] { return at("options.preferred", static_cast<int>(i)); });
  require(o.beta.empty() || static_cast<int>(o.beta.size()) == 3 * n,
          "options.beta must be empty or hold 3 values per bone");
  for (size_t i = 0; i < o.beta.size(); ++i)
    require(std::isfinite(o.beta[i]) && o.beta[i] >= 0,
            [&] { return at("options.beta", static_cast<int>(i)) + " must be finite and >= 0"; });
}

void validate_target(const Target& t, int index, int n) {
  const auto name = [&](const char* field) { return at("targets", index) + field; };
  require(t.bone >= 0 && t.bone < n, [&] {
    return name(".bone") + " = " + std::to_string(t.bone) + " is out of range [0, " + std::to_string(n) + ")";
  });
  detail::require_magnitude(t.position, [&] { return name(".position"); });
  require(std::isfinite(t.weight) && t.weight >= 0, [&] { return name(".weight must be finite and >= 0"); });
  require(std::isfinite(t.rotation_weight) && t.rotation_weight >= 0,
          [&] { return name(".rotation_weight must be finite and >= 0"); });
  require(t.chain >= 0, [&] { return name(".chain must be >= 0"); });
  detail::require_magnitude(t.pole, [&] { return name(".pole"); });
  require(std::isfinite(t.pole_angle), [&] { return name(".pole_angle must be finite"); });
  if (t.use_rotation) detail::require_rotation(t.rotation, [&] { return name(".rotation"); });
}

}  // namespace

Problem::Problem(const Skeleton& skel, const Mat4List& basis, const std::vector<Target>& targets, const Options& opt,
                 bool check_scales)
    : skel_(skel), opt_(opt), targets_(targets), n_(skel.bone_count()) {
  check_basis(skel, basis, "basis");
  validate_options(opt, n_);
  require(!targets.empty(), "targets is empty: give at least one target");
  const int k = static_cast<int>(targets_.size());
  for (int t = 0; t < k; ++t) {
    validate_target(targets_[t], t, n_);
    if (targets_[t].use_rotation) targets_[t].rotation = orthonormalize(targets_[t].rotation);
  }

  // Chains: the bones whose rotation moves each effector point, limited by `chain`.
  chains_.resize(k);
  member_.assign(static_cast<size_t>(k) * n_, 0);
  std::vector<char> needed(n_, 0), moving(n_, 0);
  for (int t = 0; t < k; ++t) {
    const Target& tg = targets_[t];
    int b = tg.bone, count = 0;
    while (b >= 0 && (tg.chain == 0 || count < tg.chain)) {
      if (tg.use_tail || b != tg.bone) {  // a head does not move with its own bone
        chains_[t].push_back(b);
        member_[t * n_ + b] = 1;
        moving[b] = 1;
      }
      b = skel.parent(b);
      ++count;
    }
    for (int a = tg.bone; a >= 0; a = skel.parent(a)) needed[a] = 1;
  }
  // A weighted target is alone when no other weighted target's chain holds a bone of its own
  // (inset_goals moves only such goals).
  std::vector<int> holders(n_, 0);
  for (int t = 0; t < k; ++t)
    if (targets_[t].weight > 0)
      for (int b : chains_[t]) ++holders[b];
  alone_.resize(k);
  for (int t = 0; t < k; ++t)
    alone_[t] = std::all_of(chains_[t].begin(), chains_[t].end(), [&](int b) { return holders[b] <= 1; });
  moves_.assign(static_cast<size_t>(k) * n_, 0);
  for (int t = 0; t < k; ++t)
    for (int a = targets_[t].bone; a >= 0; a = skel.parent(a))
      if (targets_[t].use_tail || a != targets_[t].bone) moves_[t * n_ + a] = 1;
  for (int i = 0; i < n_; ++i)
    if (needed[i]) needed_.push_back(i);
  posed_bone_ = needed;
  if (!skel.all_full()) {
    anchor_.assign(static_cast<size_t>(k) * n_, -1);
    partial_below_.assign(static_cast<size_t>(k) * n_, 0);
    for (int t = 0; t < k; ++t) {
      int hinge = -1;
      bool partial = false;
      for (int a = targets_[t].bone; a >= 0; a = skel.parent(a)) {
        anchor_[t * n_ + a] = hinge;
        partial_below_[t * n_ + a] = partial;
        if (!skel.inheritance(a).rotation) hinge = a;
        if (!skel.inheritance(a).full()) partial = true;
      }
    }
  }

  // Length scale: makes damping and step limits independent of the armature's units.
  scale_ = 0.0;
  for (int i = 0; i < n_; ++i) {
    if (!moving[i]) continue;
    scale_ += skel.length(i);
    const int p = skel.parent(i);
    if (p >= 0 && moving[p])  // how far the head sits from the parent's tail (0 when connected)
      scale_ += (skel.offset(i).block<3, 1>(0, 3) - Vec3(0, skel.length(p), 0)).norm();
  }
  if (!(scale_ > 1e-9)) scale_ = 1.0;

  parts_.resize(n_);
  angles_.assign(n_, Vec3::Zero());
  stretch_.assign(n_, 1.0);
  location_.assign(n_, Vec3::Zero());
  first_dof_.assign(n_, -1);
  rotation_.assign(n_, Mat3::Identity());
  swing_.assign(n_, Swing{});
  for (int b = 0; b < n_; ++b) {
    if (!moving[b]) continue;
    const JointSettings& ik = skel.ik(b);
    Vec3 rest_angles = Vec3::Zero();
    Vec3 rest_location = Vec3::Zero();
    if (!opt.preferred.empty()) {
      const BasisParts pp = split_basis(opt.preferred[b]);
      rest_angles = swing_twist_angles(pp.rotation);
      rest_location = pp.location;
    }
    const int first = static_cast<int>(dofs_.size());
    for (int a = 0; a < 3; ++a) {
      if (ik.lock[a]) continue;
      Dof d{b, static_cast<DofKind>(a), -kInf, kInf, 1.0 - ik.stiffness[a], 0.0, rest_angles[a]};
      if (ik.use_limit[a]) d.lower = ik.min[a], d.upper = ik.max[a];
      if (ik.use_limit[a]) {  // swings stop short of pi (project() caps them there), and so do twists
        const double cap = a == 1 ? kTwistCap : kSwingCap;
        d.lower = std::clamp(d.lower, -cap, cap);
        d.upper = std::clamp(d.upper, -cap, cap);
      }
      d.beta = opt.beta.empty() ? 1.0 / (1.0 - ik.stiffness[a]) : opt.beta[3 * b + a];
      dofs_.push_back(d);
    }
    // Blender's stretch: a uniform scale of the bone (and so of all below it), weighted ik_stretch^2
    // (its solver's stiffness 1 - ik_stretch^2).
    if (opt.use_stretch && ik.stretch > 0)
      dofs_.push_back(Dof{b, DofKind::Stretch, 1e-3, 1e3, ik.stretch * ik.stretch, 1.0, 1.0});
    if (opt.root_translation && skel.parent(b) < 0)
      for (int a = 0; a < 3; ++a)
        dofs_.push_back(Dof{b, static_cast<DofKind>(4 + a), -kInf, kInf, 1.0, 1.0, rest_location[a]});
    if (static_cast<int>(dofs_.size()) > first) first_dof_[b] = first;
  }
  for (const Target& t : targets_) rows_ += t.use_rotation ? 6 : 3;
  // Whether any DOF moves a bone that inherits otherwise than fully: only then can reset()'s basis make
  // the derivative inexact (check_differentiable); Rigify's IK chains, full below the torso, never do.
  for (int t = 0; t < k && !partial_below_.empty(); ++t)
    for (int b = targets_[t].bone; b >= 0; b = skel.parent(b))
      if (first_dof_[b] >= 0 && moves_[t * n_ + b] && partial_below_[t * n_ + b]) check_basis_scales_ = true;
  for (int t = 0; t < k; ++t)
    for (int b = 0; b < n_; ++b)
      if (first_dof_[b] >= 0 && moves_[t * n_ + b] && !member_[t * n_ + b]) has_coupling_ = true;
  for (int b = 0; b < n_; ++b) {  // the bones whose swing project() keeps below pi
    if (first_dof_[b] < 0) continue;
    int jx = -1, jz = -1;
    for (int j = first_dof_[b]; j < dof_count() && dofs_[j].bone == b; ++j) {
      if (dofs_[j].kind == DofKind::RotX) jx = j;
      if (dofs_[j].kind == DofKind::RotZ) jz = j;
    }
    const auto limited = [&](int j) { return j >= 0 && (std::isfinite(dofs_[j].lower) || std::isfinite(dofs_[j].upper)); };
    if ((jx < 0) != (jz < 0) || limited(jx) || limited(jz)) boxed_swings_.push_back({b, jx, jz});
  }
  follows_dofs_.assign(n_, 0);
  for (int i : needed_) {  // parents come first
    const int p = skel.parent(i);
    follows_dofs_[i] = first_dof_[i] >= 0 || (p >= 0 && follows_dofs_[p]);
  }
  pose_.assign(n_, Mat4::Identity());
  effector_.assign(k, Vec3::Zero());
  position_error_.assign(k, Vec3::Zero());
  rotation_error_.assign(k, Vec3::Zero());
  scales_deferred_ = !check_scales;
  reset(basis);
  scales_deferred_ = false;
}

namespace {

// Whether swing-twist angles lie where the decomposition puts them: a swing of at most pi, a twist in
// [-pi, pi]. Free swings may leave that range while solving (project() wraps only limited ones); kept
// past it, a frame would start nearer the swing's singularity at 2 pi and pull its rest objective
// towards another representative than solve() would.
bool in_chart(const Vec3& a) { return a.x() * a.x() + a.z() * a.z() <= M_PI * M_PI && std::abs(a.y()) <= M_PI; }

}  // namespace

void Problem::reset(const Mat4List& basis) {
  fresh_ = false;
  bool unchanged = posed_ && follows_frames_;  // every needed bone as the last evaluate left it
  posed_ = false;  // until the end: a throw below leaves no stale pose
  if (basis_in_.size() != basis.size()) {  // built on it: every bone
    basis_in_ = work_basis_ = basis;
    above_fresh_ = false;
  }
  kept_.assign(n_, 0);
  for (int b : needed_) {  // no other bone is read
    // The poses above every DOF stay valid while those bones keep their basis (in a sequence without
    // poses, on every frame).
    if (above_fresh_ && !follows_dofs_[b] && !same_bits(basis[b], basis_in_[b])) above_fresh_ = false;
    // A basis this Problem made (without a stretch, which the split would take into the scale) keeps
    // the angles and parts it was made of.
    const bool same = same_bits(basis[b], work_basis_[b]);
    kept_[b] = follows_frames_ && first_dof_[b] >= 0 && stretch_[b] == 1.0 && in_chart(angles_[b]) && same;
    if (unchanged) unchanged = first_dof_[b] >= 0 ? static_cast<bool>(kept_[b]) : same;
    basis_in_[b] = work_basis_[b] = basis[b];
  }
  theta0_.resize(dof_count());
  decomposed_.resize(n_);
  for (int b = 0; b < n_; ++b) {
    if (first_dof_[b] < 0 || kept_[b]) continue;
    Decomposed& d = decomposed_[b];
    if (!d.valid || !same_bits(basis[b], d.basis)) {  // the same bits decompose to the same bits
      d.basis = basis[b];
      d.parts = split_basis(basis[b]);
      d.angles = swing_twist_angles(d.parts.rotation);
      d.valid = true;
    }
    parts_[b] = d.parts;
    angles_[b] = d.angles;
    stretch_[b] = 1.0;
    location_[b] = parts_[b].location;
  }
  if (check_basis_scales_ && !scales_deferred_) check_differentiable(basis_in_);
  for (int j = 0; j < dof_count(); ++j) {
    const Dof& dof = dofs_[j];
    const int k = static_cast<int>(dof.kind);
    theta0_[j] = k < 3 ? angles_[dof.bone][k] : dof.kind == DofKind::Stretch ? 1.0 : location_[dof.bone][k - 4];
    // One swing axis locked, the other limited: together they must allow a swing below pi, or no pose
    // reads back with the locked value kept (Blender's limits include 0, so this is the core API's case).
    if ((dof.kind == DofKind::RotX || dof.kind == DofKind::RotZ) && std::isfinite(dof.lower)) {
      const int other = dof.kind == DofKind::RotX ? 2 : 0;
      if (skel_.ik(dof.bone).lock[other]) {
        const double fixed = angles_[dof.bone][other], free = std::clamp(0.0, dof.lower, dof.upper);
        require(std::hypot(fixed, free) < kSwingCap, [&] {
          return "basis[" + std::to_string(dof.bone) + "]: its locked " + std::string(1, "xyz"[other]) +
                 " angle and the " + std::string(1, "xyz"[k]) +
                 " limits of the bone allow no swing below pi; widen the limits towards 0";
        });
      }
    }
  }
  project(theta0_);
  // A sequence's frame that starts where the last one ended: its first evaluate needs no FK.
  posed_ = unchanged && theta0_.size() == evaluated_.size() && theta0_ == evaluated_;
}

// The Jacobian below is exact for a DOF whose frame is a rotation times a uniform scale: turning it is
// then a rigid motion, and every inheritance mode below follows a rigid motion rigidly (Blender's
// orthogonalising, normalising and volume scale commute with rotations). A frame with non-uniform
// scale or shear turns the bones below it non-rigidly, which only full inheritance follows linearly;
// stretch scales what is below, which the scale-removing modes undo. Those cases are refused here.
void Problem::check_differentiable(const Mat4List& basis) const {
  // Whether each needed bone's pose (u_pose) and frame (u_frame) are rotations times a uniform scale,
  // for any rotations the solver may set (they keep basis scales; stretch is uniform).
  std::vector<char> u_pose(n_, 1), u_frame(n_, 1);
  auto uniform = [](const Vec3& s) {
    const Vec3 a = s.cwiseAbs();
    return a.maxCoeff() - a.minCoeff() <= 1e-5 * a.maxCoeff();  // float32 data: near enough to differentiate
  };
  auto rigid_times_scale = [](const Mat3& m) {
    double c2;
    return off_similarity(m, c2) <= 1e-5 * c2;
  };
  for (int b : needed_) {
    const int p = skel_.parent(b);
    const Inheritance& how = skel_.inheritance(b);
    const bool up = p < 0 ? true : static_cast<bool>(u_pose[p]);
    bool frame = up;
    if (p < 0) frame = rigid_times_scale(skel_.offset(b).topLeftCorner<3, 3>());
    else if (how.rotation && (how.scale == InheritScale::None || how.scale == InheritScale::Average ||
                              how.scale == InheritScale::Aligned)) frame = true;
    else if (!how.rotation && how.scale != InheritScale::Full && how.scale != InheritScale::FixShear) frame = true;
    u_frame[b] = frame;
    const bool post = how.scale != InheritScale::Aligned || up;
    u_pose[b] = frame && post && uniform(basis[b].topLeftCorner<3, 3>().colwise().norm().transpose());
  }
  for (int t = 0; t < static_cast<int>(targets_.size()); ++t) {
    for (int b = targets_[t].bone; b >= 0; b = skel_.parent(b)) {
      if (first_dof_[b] < 0 || !moves_[t * n_ + b] || !partial_below_[t * n_ + b]) continue;
      bool stretch = false;
      for (int j = first_dof_[b]; j < dof_count() && dofs_[j].bone == b; ++j) stretch |= dofs_[j].kind == DofKind::Stretch;
      require(u_frame[b] && !stretch, [&] {
        return "bone " + std::to_string(b) + (stretch ? " may stretch" : " turns in a non-uniformly scaled frame") +
               " above bones of targets[" + std::to_string(caller_target(t)) +
               "] that inherit scale or rotation otherwise than fully, which PinvIK cannot differentiate exactly; " +
               (stretch ? "set its ik_stretch to 0" : "give the bones above it uniform scale") +
               " or those below full inheritance";
      });
    }
  }
}

void Problem::set_goal(int t, const Vec3& position, const Mat3* rotation) {
  fresh_ = false;
  targets_[t].position = position;
  if (rotation && targets_[t].use_rotation) targets_[t].rotation = orthonormalize(*rotation);
}

void Problem::project(VecX& theta) const {
  const int d = dof_count();
  for (int j = 0; j < d; ++j) theta[j] = std::clamp(theta[j], dofs_[j].lower, dofs_[j].upper);
  // A limited swing must stay below pi, or the returned rotation would read back as other angles.
  // With one swing axis locked the swing must stay below pi too, or the locked angle reads back as
  // another value (and the next frame of a sequence starts from that). Free swings are left alone.
  for (const auto& [b, jx, jz] : boxed_swings_) {
    // The swing's box: a DOF's bounds, or a locked axis's fixed value.
    const double x0 = jx >= 0 ? theta[jx] : angles_[b].x(), z0 = jz >= 0 ? theta[jz] : angles_[b].z();
    const double xlo = jx >= 0 ? dofs_[jx].lower : x0, xhi = jx >= 0 ? dofs_[jx].upper : x0;
    const double zlo = jz >= 0 ? dofs_[jz].lower : z0, zhi = jz >= 0 ? dofs_[jz].upper : z0;
    const Eigen::Vector2d p(x0, z0);  // already inside the box (clamped above)
    if (p.norm() <= kSwingCap) continue;
    // Shrinking both angles and clamping again would push the swing past pi once more. Instead move
    // along the segment from p to the box's shortest swing c (the box is convex, so the segment stays
    // in it) to where the swing is pi: |p + t (c - p)| = cap, the smaller root, t in (0, 1].
    const Eigen::Vector2d c(std::clamp(0.0, xlo, xhi), std::clamp(0.0, zlo, zhi));
    Eigen::Vector2d q = c;  // when no swing in the box is below pi (limits far from zero): the shortest
    const Eigen::Vector2d dir = c - p;
    const double a = dir.squaredNorm(), half_b = p.dot(dir), cc = p.squaredNorm() - kSwingCap * kSwingCap;
    if (c.norm() <= kSwingCap && a > 0) {
      const double t = std::min(1.0, (-half_b - std::sqrt(std::max(0.0, half_b * half_b - a * cc))) / a);
      q = p + std::max(0.0, t) * dir;
    }
    if (jx >= 0) theta[jx] = std::clamp(q.x(), xlo, xhi);
    if (jz >= 0) theta[jz] = std::clamp(q.y(), zlo, zhi);
  }
}

// R = S(x, z) T(y) from half-angle sines and cosines, plus what the Jacobian needs of the swing
// (its Y column and the left-Jacobian coefficients), so no trigonometry is repeated there.
namespace {

// The swing S = exp([x, 0, z]) of swing-twist angles, as a quaternion; t its angle, (hs, hc) the sine
// and cosine of t / 2.
Quat swing_of(const Vec3& a, double& t, double& hs, double& hc) {
  t = std::sqrt(a.x() * a.x() + a.z() * a.z());  // swings stay below pi (project)
  hs = std::sin(0.5 * t), hc = std::cos(0.5 * t);
  const double k = t > 1e-300 ? hs / t : 0.5;
  return Quat(hc, k * a.x(), 0.0, k * a.z());
}

}  // namespace

void Problem::cache_rotation(int b) {
  const Vec3& a = angles_[b];
  Swing& sw = swing_[b];
  sw.q = swing_of(a, sw.t, sw.hs, sw.hc);
  const Quat twist(std::cos(0.5 * a.y()), 0.0, std::sin(0.5 * a.y()), 0.0);
  rotation_[b] = (sw.q * twist).toRotationMatrix();
}

// What the Jacobian needs of a bone's swing at its angles: S e_y, the twist axis in the parent frame, and
// the coefficients of the swing's left Jacobian (I + c0 W + c1 W^2), from the swing apply() made of the
// same angles. Computed when a Jacobian is, not on every evaluate.
void Problem::swing_terms(int b, Vec3& swing_y, Eigen::Vector2d& jl) const {
  const Swing& sw = swing_[b];  // the pose evaluated is the last apply's
  const double t = sw.t, hs = sw.hs, hc = sw.hc;
  swing_y = sw.q.toRotationMatrix().col(1);
  if (t < 1e-4) {
    jl = Eigen::Vector2d(0.5 - t * t / 24.0, 1.0 / 6.0 - t * t / 120.0);
  } else {
    const double sin_t = 2 * hs * hc, cos_t = hc * hc - hs * hs;
    jl = Eigen::Vector2d((1.0 - cos_t) / (t * t), (t - sin_t) / (t * t * t));
  }
}

void Problem::apply(const VecX& theta) {
  const int d = dof_count();
  for (int j = 0; j < d; ++j) {
    const Dof& dof = dofs_[j];
    const int k = static_cast<int>(dof.kind);
    if (k < 3) angles_[dof.bone][k] = theta[j];
    else if (dof.kind == DofKind::Stretch) stretch_[dof.bone] = theta[j];
    else location_[dof.bone][k - 4] = theta[j];
  }
  for (int b = 0; b < n_; ++b) {
    if (first_dof_[b] < 0) continue;
    cache_rotation(b);
    work_basis_[b] = replace_rotation(basis_in_[b], parts_[b], rotation_[b], stretch_[b]);
    if (opt_.root_translation && skel_.parent(b) < 0) work_basis_[b].block<3, 1>(0, 3) = location_[b];
  }
}

void Problem::evaluate(const VecX& theta) {
  const bool same = theta.size() == evaluated_.size() && theta == evaluated_;  // bit for bit
  if (fresh_ && same) return;
  if (!(posed_ && same)) {
    apply(theta);
    for (int i : needed_) {
      if (above_fresh_ && !follows_dofs_[i]) continue;  // above every DOF: as at the last evaluate
      const int p = skel_.parent(i);
      if (skel_.all_full()) pose_[i].noalias() = (p < 0 ? skel_.offset(i) : Mat4(pose_[p] * skel_.offset(i))) * work_basis_[i];
      else pose_[i] = skel_.compose(i, p < 0 ? nullptr : &pose_[p], work_basis_[i]);
    }
  }
  for (size_t t = 0; t < targets_.size(); ++t) {
    const Target& tg = targets_[t];
    const Mat4& M = pose_[tg.bone];
    effector_[t] = M.block<3, 1>(0, 3);
    if (tg.use_tail) effector_[t] += M.block<3, 1>(0, 1) * skel_.length(tg.bone);
    position_error_[t] = tg.position - effector_[t];
    rotation_error_[t].setZero();
    if (tg.use_rotation)
      rotation_error_[t] = so3_log(tg.rotation * orthonormalize(M.topLeftCorner<3, 3>()).transpose());
  }
  evaluated_ = theta;
  fresh_ = posed_ = true;
  above_fresh_ = true;
}

void Problem::residual(VecX& e) const {
  e.resize(rows_);
  int r = 0;
  for (int t = 0; t < static_cast<int>(targets_.size()); ++t) {
    const Target& tg = targets_[t];
    e.segment<3>(r) = position_error(t) * (tg.weight / scale_);
    r += 3;
    if (tg.use_rotation) {
      e.segment<3>(r) = rotation_error(t) * (tg.weight * tg.rotation_weight);
      r += 3;
    }
  }
}

double Problem::weighted_error() const {
  VecX e;
  residual(e);
  return e.squaredNorm();
}

bool Problem::target_within_tolerance(int t) const {
  const Target& tg = targets_[t];
  if (tg.weight == 0) return true;
  if (!(position_error(t).norm() <= opt_.tolerance)) return false;
  return !(tg.use_rotation && tg.rotation_weight > 0 && !(rotation_error(t).norm() <= opt_.rotation_tolerance));
}

Problem::ReachBound Problem::reach_bound(int t) const {
  const Target& tg = targets_[t];
  ReachBound r;
  if (chains_[t].empty()) return r;
  const auto rigid = [&](int b) {  // its DOFs only turn it
    for (int j = first_dof_[b]; j >= 0 && j < dof_count() && dofs_[j].bone == b; ++j)
      if (static_cast<int>(dofs_[j].kind) >= 3) return false;  // stretch or translation
    return true;
  };
  // From the effector point up the heads of its ancestors, as long as anything in this problem can
  // still move them (the chain's own bones, or another target's chain above it): the segments keep
  // their lengths, so the point stays within their sum of the first head nothing moves.
  r.at = effector_[t];
  int b = tg.bone;
  if (!tg.use_tail) {  // the head itself is the point
    r.at = pose_[b].block<3, 1>(0, 3);
    b = skel_.parent(b);
  }
  for (; b >= 0; b = skel_.parent(b)) {
    if (!rigid(b)) return r;
    bool moves = first_dof_[b] >= 0;
    for (int a = skel_.parent(b); a >= 0 && !moves; a = skel_.parent(a)) moves = first_dof_[a] >= 0;
    if (!moves) break;  // neither b nor anything above it turns: b's head stays
    const Vec3 head = pose_[b].block<3, 1>(0, 3);
    const double segment = (r.at - head).norm();
    r.reach += segment;
    r.longest = std::max(r.longest, segment);
    r.at = head;
  }
  r.valid = true;
  return r;
}

bool Problem::beyond_own_reach(int t) const {
  if (!inset_.empty() && inset_[t]) return true;
  const ReachBound r = reach_bound(t);
  if (!r.valid) return false;
  // `at`: that head (or the root's, fixed). The point stays within the segments' sum of it, and no
  // nearer than the longest segment less all the others (a forearm longer than its upper arm).
  const double distance = (targets_[t].position - r.at).norm();
  return distance > r.reach + opt_.tolerance || distance < 2.0 * r.longest - r.reach - opt_.tolerance;
}

namespace {
constexpr double kNearStraight = 0.1;  // rad: a hinge this near straight keeps its side within reach
}  // namespace

bool Problem::inset_goals(double inset, bool keep_near_sides) {
  restore_goals();
  bool kept = false;
  // A target alone on its chain: its nearest reach lies towards the goal, where the inset point is.
  // Targets that share bones settle on a compromise, which moving their goals would move (by how far
  // each lies out).
  for (int t = 0; t < static_cast<int>(targets_.size()); ++t) {
    if (!(targets_[t].weight > 0) || !alone_[t]) continue;
    if (!beyond_own_reach(t)) {
      // Within reach, a hinge still about straight (as a stretch out of reach leaves it) keeps its
      // side too: the first step from straight bends it whichever way the sideways error points.
      if (keep_near_sides) kept = bound_hinge_sides(t, inset, kNearStraight) || kept;
      continue;
    }
    const ReachBound r = reach_bound(t);
    const Vec3 to_goal = targets_[t].position - r.at;
    const double distance = to_goal.norm();
    if (!(distance > 1e-12)) continue;  // at the head itself: no way to it singled out
    const double radius = distance > r.reach ? r.reach - inset : 2.0 * r.longest - r.reach + inset;
    if (!(radius > 0)) continue;  // a chain shorter than the inset
    if (inset_.empty()) inset_.assign(targets_.size(), 0);
    real_goals_.emplace_back(t, targets_[t].position);
    set_goal(t, r.at + to_goal * (radius / distance), nullptr);
    inset_[t] = 1;
    bound_hinge_sides(t, inset, std::numeric_limits<double>::infinity());
  }
  return kept;
}

bool Problem::bound_hinge_sides(int t, double inset, double within) {
  constexpr double kMargin = 1e-3;  // rad short of straight, at most
  bool bounded = false;
  for (int b : chains_[t]) {
    const int p = skel_.parent(b);
    // A joint between two chain bones, turning with its parent (else its straight angle moves).
    if (p < 0 || first_dof_[b] < 0 || !member_[t * n_ + p] || !skel_.inheritance(b).rotation) continue;
    int turn = -1, turns = 0;
    for (int j = first_dof_[b]; j < dof_count() && dofs_[j].bone == b; ++j)
      if (static_cast<int>(dofs_[j].kind) < 3) ++turns, turn = j;
    const int k = turn >= 0 ? static_cast<int>(dofs_[turn].kind) : 1;
    if (turns != 1 || k == 1 || !(std::abs(angles_[b][2 - k]) <= 1e-6)) continue;  // a twist turns no bend
    // The parent's Y in the frame the basis turns in: R_x(x) e_y = (0, cos x, sin x) and
    // R_z(z) e_y = (-sin z, cos z, 0) lie along it at the straight angle.
    const Vec3 v = frame_linear(b).inverse() * Vec3(pose_[p].block<3, 1>(0, 1));
    if (!(v.norm() > 0 && std::abs(k == 0 ? v.x() : v.z()) <= 0.1 * v.norm())) continue;  // never straight
    const double straight = k == 0 ? std::atan2(v.z(), v.y()) : std::atan2(-v.x(), v.y());
    const double now = angles_[b][k], side = std::remainder(now - straight, 2.0 * M_PI);
    // Short of straight by at most half the bend that leaves its two bones `inset` short of their
    // full length (l1 l2 x^2 / (2 (l1 + l2)) = inset), so the bound never keeps the inset goal from
    // being reached: 1 mrad on limbs up to about 80 units long at the default tolerance.
    const double l1 = skel_.length(p), l2 = skel_.length(b);
    const double limit = l1 > 0 && l2 > 0 ? std::min(kMargin, 0.5 * std::sqrt(2.0 * inset * (l1 + l2) / (l1 * l2)))
                                          : kMargin;
    // Straight already: rounding decides its side. One left on such a bound by the frame before keeps it.
    if (!(std::abs(side) > 0.5 * limit) || !(std::abs(side) <= within)) continue;
    const double margin = std::min(limit, std::abs(side));
    Dof& d = dofs_[turn];
    real_bounds_.emplace_back(turn, d.lower, d.upper);
    if (side > 0) d.lower = std::max(d.lower, now - side + margin);
    else d.upper = std::min(d.upper, now - side - margin);
    bounded = true;
  }
  return bounded;
}

void Problem::restore_goals() {
  for (const auto& [t, goal] : real_goals_) set_goal(t, goal, nullptr), inset_[t] = 0;
  real_goals_.clear();
  for (auto it = real_bounds_.rbegin(); it != real_bounds_.rend(); ++it)
    dofs_[std::get<0>(*it)].lower = std::get<1>(*it), dofs_[std::get<0>(*it)].upper = std::get<2>(*it);
  real_bounds_.clear();
}

bool Problem::within_tolerance() const {
  for (int t = 0; t < static_cast<int>(targets_.size()); ++t)
    if (!target_within_tolerance(t)) return false;
  return true;
}

namespace {

// Union-find over target indices: the sets targets fall into once some pairs are joined.
class TargetSets {
 public:
  explicit TargetSets(int k) : root_(k) {
    for (int t = 0; t < k; ++t) root_[t] = t;
  }
  void join(int a, int b) { root_[find(a)] = find(b); }
  // The sets, each in target order, ordered by their first target; `of` (when given) gets each
  // target's set.
  std::vector<std::vector<int>> sets(std::vector<int>* of = nullptr) {
    const int k = static_cast<int>(root_.size());
    std::vector<std::vector<int>> out;
    std::vector<int> slot(k, -1);
    if (of) of->resize(k);
    for (int t = 0; t < k; ++t) {
      const int r = find(t);
      if (slot[r] < 0) slot[r] = static_cast<int>(out.size()), out.emplace_back();
      out[slot[r]].push_back(t);
      if (of) (*of)[t] = slot[r];
    }
    return out;
  }

 private:
  int find(int t) {
    while (root_[t] != t) t = root_[t] = root_[root_[t]];
    return t;
  }
  std::vector<int> root_;
};

}  // namespace

std::vector<std::vector<int>> Problem::independent_groups() const {
  const int k = static_cast<int>(targets_.size());
  TargetSets sets(k);
  // A bone that can move joins every target whose chain holds it with every target it moves.
  for (int b = 0; b < n_; ++b) {
    if (first_dof_[b] < 0) continue;
    int first = -1;
    for (int t = 0; t < k && first < 0; ++t)
      if (member_[t * n_ + b]) first = t;
    if (first < 0) continue;
    for (int t = 0; t < k; ++t)
      if (moves_[t * n_ + b]) sets.join(t, first);  // members move their effector too
  }
  return sets.sets();
}

std::vector<Problem::Unit> Problem::solve_order() const {
  const int k = static_cast<int>(targets_.size());
  TargetSets sharing(k);
  std::vector<int> owner(n_, -1);  // per movable bone: a target whose chain holds it
  for (int b = 0; b < n_; ++b) {
    if (first_dof_[b] < 0) continue;
    for (int t = 0; t < k; ++t) {
      if (!member_[t * n_ + b]) continue;
      if (owner[b] < 0) owner[b] = t;
      else sharing.join(t, owner[b]);
    }
  }
  std::vector<int> block_of;
  const std::vector<std::vector<int>> blocks = sharing.sets(&block_of);
  const int m = static_cast<int>(blocks.size());
  std::vector<char> edge(static_cast<size_t>(m) * m, 0);  // edge[x * m + y]: x's chains move y's effector
  std::vector<int> incoming(m, 0);
  for (int b = 0; b < n_; ++b) {
    if (owner[b] < 0) continue;
    const int x = block_of[owner[b]];
    for (int t = 0; t < k; ++t) {
      const int y = block_of[t];
      if (y == x || !moves_[t * n_ + b] || edge[x * m + y]) continue;
      edge[x * m + y] = 1;
      ++incoming[y];
    }
  }
  // Kahn's order, lowest block first among the ready ones: deterministic.
  std::vector<Unit> order;
  std::vector<char> done(m, 0), has_upstream(m, 0);
  for (int y = 0; y < m; ++y) has_upstream[y] = incoming[y] > 0;
  for (int step = 0; step < m; ++step) {
    int next = -1;
    for (int y = 0; y < m && next < 0; ++y)
      if (!done[y] && incoming[y] == 0) next = y;
    if (next < 0) {  // units that move each other both ways: keep the groups whole
      order.clear();
      for (std::vector<int>& g : independent_groups()) order.push_back({std::move(g), false});
      return order;
    }
    done[next] = 1;
    for (int y = 0; y < m; ++y)
      if (edge[next * m + y]) --incoming[y];
    order.push_back({blocks[next], static_cast<bool>(has_upstream[next])});
  }
  return order;
}

void Problem::jacobian(MatX& J, MatX* coupling) const {
  const int d = dof_count();
  const int k = static_cast<int>(targets_.size());
  J.setZero(rows_, d);
  if (coupling) coupling->setZero(rows_, d);
  std::vector<int>& row_of = jac_rows_;
  row_of.resize(k);
  // Rotation rows: the residual's rotation is the polar factor R of the effector's linear part
  // M = R P. For dM = K M, R^T dR = [w]x with w = (tr(P) I - P)^-1 vee(R^T dM - dM^T R), and the
  // world angular velocity is R w; exact also when scale or stretch above the effector shears M.
  std::vector<Mat3>&M_eff = jac_m_, &R_eff = jac_r_, &G_eff = jac_g_;
  std::vector<char>& M_uniform = jac_uniform_;
  M_eff.resize(k), R_eff.resize(k), G_eff.resize(k);
  M_uniform.assign(k, 0);
  bool any_rotation = false;
  for (int t = 0, r = 0; t < k; ++t) {
    row_of[t] = r;
    r += targets_[t].use_rotation ? 6 : 3;
    if (!targets_[t].use_rotation) continue;
    any_rotation = true;
    M_eff[t] = pose_[targets_[t].bone].topLeftCorner<3, 3>();
    R_eff[t] = orthonormalize(M_eff[t]);
    Mat3 P = R_eff[t].transpose() * M_eff[t];
    P = 0.5 * (P + P.transpose());
    M_uniform[t] = (P - (P.trace() / 3.0) * Mat3::Identity()).cwiseAbs().maxCoeff() <= 1e-12 * P.trace();
    const Mat3 T = P.trace() * Mat3::Identity() - P;
    const double det = T.determinant();
    G_eff[t] = std::isfinite(det) && std::abs(det) > 1e-300 ? Mat3(T.inverse()) : Mat3::Zero();
  }
  int j = 0;
  while (j < d) {
    const int b = dofs_[j].bone;
    const Mat3 A = frame_linear(b);
    const double det = A.determinant();
    const bool invertible = std::isfinite(det) && std::abs(det) > 1e-300;
    const Mat3 A_inv = invertible ? Mat3(A.inverse()) : Mat3::Zero();
    const Vec3 head = pose_[b].block<3, 1>(0, 3);
    const Mat3 W = hat(Vec3(angles_[b].x(), 0.0, angles_[b].z()));
    Vec3 swing_y;
    Eigen::Vector2d jl;
    swing_terms(b, swing_y, jl);
    const Mat3 Jl = Mat3::Identity() + jl[0] * W + jl[1] * W * W;  // so3_left_jacobian(swing)
    // A rotation times a uniform scale turns angular velocities into angular velocities unchanged
    // (only rotation rows ask).
    double c2 = 0.0;
    const bool A_uniform = any_rotation && invertible && off_similarity(A, c2) <= 1e-12 * c2;
    for (; j < d && dofs_[j].bone == b; ++j) {
      const DofKind kind = dofs_[j].kind;
      Vec3 v_local = Vec3::Zero();
      if (kind == DofKind::RotX) v_local = Jl.col(0);
      if (kind == DofKind::RotZ) v_local = Jl.col(2);
      if (kind == DofKind::RotY) v_local = swing_y;
      const bool rot = static_cast<int>(kind) < 3;
      for (int t = 0; t < k; ++t) {
        MatX* out = in_chain(t, b) ? &J : (coupling && moves_[t * n_ + b]) ? coupling : nullptr;
        if (!out) continue;
        const Target& tg = targets_[t];
        // Below a bone that does not inherit rotation the effector only moves with that bone's head.
        const int anchor = anchor_.empty() ? -1 : anchor_[t * n_ + b];
        const Vec3 point = anchor < 0 ? effector_[t] : Vec3(pose_[anchor].block<3, 1>(0, 3));
        const Vec3 u = A_inv * (point - head);
        Vec3 dp;
        if (rot) dp = A * v_local.cross(u);
        else if (kind == DofKind::Stretch) dp = (point - head) / stretch_[b];  // all below scale with it
        else if (skel_.inheritance(b).local_location) dp = A.col(static_cast<int>(kind) - 4);
        else dp = Vec3::Unit(static_cast<int>(kind) - 4);  // a root's location in armature axes
        out->block<3, 1>(row_of[t], j) = dp * (tg.weight / scale_);
        if (anchor >= 0) continue;  // the effector's axes do not turn with it
        if (tg.use_rotation && rot && A_uniform && M_uniform[t]) {
          out->block<3, 1>(row_of[t] + 3, j) = (A * v_local) * (tg.weight * tg.rotation_weight / std::sqrt(c2));
        } else if (tg.use_rotation && rot) {
          // dM = K M with K = A [v]x A^-1. A stretch scales M by a number: its rotation rows stay zero.
          const Mat3 K = A * hat(v_local) * A_inv;
          const Mat3 dM = K * M_eff[t];
          const Mat3 S = R_eff[t].transpose() * dM - dM.transpose() * R_eff[t];
          const Vec3 w = G_eff[t] * Vec3(S(2, 1), S(0, 2), S(1, 0));
          out->block<3, 1>(row_of[t] + 3, j) = (R_eff[t] * w) * (tg.weight * tg.rotation_weight);
        }
      }
    }
  }
}

Mat3 Problem::frame_linear(int b) const {
  const int p = skel_.parent(b);
  if (skel_.inheritance(b).full() || p < 0) {
    const Mat3 off = skel_.offset(b).topLeftCorner<3, 3>();
    return p < 0 ? off : Mat3(pose_[p].topLeftCorner<3, 3>() * off);
  }
  return skel_.frame(b, &pose_[p]).rotscale.topLeftCorner<3, 3>();
}

const Mat4List& Problem::basis_for(const VecX& theta) {
  if (posed_ && theta.size() == evaluated_.size() && theta == evaluated_) return work_basis_;
  fresh_ = posed_ = false;  // the working rotations now belong to theta, the pose still to the last evaluate
  apply(theta);
  return work_basis_;
}

void Problem::residuals(std::vector<double>& pos, std::vector<double>& rot) const {
  const int k = static_cast<int>(targets_.size());
  pos.resize(k);
  rot.resize(k);
  for (int t = 0; t < k; ++t) {
    pos[t] = position_error(t).norm();
    rot[t] = rotation_error(t).norm();
  }
}

double Problem::secondary(const VecX& theta) const {
  double h = 0.0;
  for (int j = 0; j < dof_count(); ++j) h += dofs_[j].beta * (theta[j] - dofs_[j].rest) * (theta[j] - dofs_[j].rest);
  return h;
}

}  // namespace pinvik
