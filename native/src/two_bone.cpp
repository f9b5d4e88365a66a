// The lecture's law-of-cosines two-bone IK, in 3D: bend the lower bone to the distance the goal needs,
// swing the limb onto the goal, then turn it about root->goal so the bend lies towards the pole.
#include <cmath>

#include "methods.hpp"
#include "validate.hpp"

namespace pinvik::detail {
namespace {

// Basis rotation of a bone at basis rotation R whose world-space linear part is turned by Q about its
// head: F^-1 Q F R, F the frame its basis applies in. A frame that is a rotation times a uniform scale
// (float32 data: near enough, the usual case) takes Q's axis into it as it is; any other frame has the
// matrix taken to its nearest rotation.
Quat turned(const Mat3& F, const Mat3& R, const Quat& Q) {
  double c2;
  if (off_similarity(F, c2) <= 1e-6 * c2 && F.determinant() > 0) {
    const Vec3 axis = F.transpose() * Q.vec() / std::sqrt(c2);
    return (Quat(Q.w(), axis.x(), axis.y(), axis.z()).normalized() * Quat(R)).normalized();
  }
  const Mat3 M = F.inverse() * Q.toRotationMatrix() * F * R;
  return Quat(orthonormalize(M)).normalized();
}

// The axis a straight (or folded) limb bends about, upper bone along `a`: the one it bends about at
// rest, carried with the upper bone; a limb straight at rest too bends about the lower bone's X axis.
// Blender's IK starts every frame from the rest pose's bend, so a limb stretched out of reach and
// brought back bends as it does there, not the way rounding leaves it (backwards for half the knees).
Vec3 rest_bend_axis(const Problem& P, int upper, int lower, const Vec3& a) {
  const Skeleton& skel = P.skeleton();
  const Mat3 R = skel.rest(upper).topLeftCorner<3, 3>();
  const Vec3 rest = R.col(1).normalized().cross(Vec3(skel.rest(lower).block<3, 1>(0, 1)).normalized());
  Vec3 n = rest.norm() > 1e-6 ? Vec3(orthonormalize(P.pose()[upper].topLeftCorner<3, 3>()) *
                                     (orthonormalize(R).transpose() * rest))
                              : Vec3(P.pose()[lower].block<3, 1>(0, 0));
  n -= a * (a.dot(n) / a.squaredNorm());
  return n.norm() > 1e-12 ? n : a.unitOrthogonal();
}

void write_angles(const Problem& P, int bone, const Quat& q, VecX& theta) {
  const Vec3 a = swing_twist_angles(q);
  const int first = P.first_dof(bone);
  if (first < 0) return;
  for (int j = first; j < P.dof_count() && P.dofs()[j].bone == bone; ++j) {
    const int k = static_cast<int>(P.dofs()[j].kind);
    if (k < 3) theta[j] = a[k];
  }
}

}  // namespace

void check_two_bone(const Problem& P) {
  for (int t = 0; t < static_cast<int>(P.targets().size()); ++t) {
    const std::vector<int>& c = P.chain(t);
    require(c.size() == 2 && P.skeleton().parent(c[0]) == c[1],
            "method 'analytic' solves two-bone chains: targets[" + std::to_string(t) + "] moves " +
                std::to_string(c.size()) + " bone(s); give it chain=2 (chain=3 with use_tail=False)");
    require(P.skeleton().inheritance(c[0]).rotation,
            "method 'analytic' bends a lower bone that turns with the upper one: targets[" + std::to_string(t) +
                "]'s bone " + std::to_string(c[0]) + " does not inherit rotation");
  }
}

bool closed_form_applies(const Problem& P, const Options& opt) {
  if ((opt.method != Method::Dls && opt.method != Method::Pinv) || opt.rest_weight > 0) return false;
  if (P.targets().size() != 1 || P.dof_count() != 6) return false;
  const Target& tg = P.targets()[0];
  if ((tg.use_rotation && tg.rotation_weight > 0) || tg.use_pole || !(tg.weight > 0)) return false;
  const std::vector<int>& c = P.chain(0);
  if (c.size() != 2 || P.skeleton().parent(c[0]) != c[1] || !P.skeleton().inheritance(c[0]).rotation) return false;
  for (const Dof& d : P.dofs())
    if (static_cast<int>(d.kind) >= 3 || std::isfinite(d.lower) || std::isfinite(d.upper) || d.weight != 1.0)
      return false;
  return true;
}

void run_two_bone(Problem& P, VecX& theta) {
  for (int t = 0; t < static_cast<int>(P.targets().size()); ++t) {
    P.evaluate(theta);
    const Target& tg = P.targets()[t];
    const int b2 = P.chain(t)[0], b1 = P.chain(t)[1];
    const Vec3 h1 = P.pose()[b1].block<3, 1>(0, 3);
    const Vec3 h2 = P.pose()[b2].block<3, 1>(0, 3);
    const Vec3 s = P.effector(t);
    const Vec3 a = h2 - h1, c = s - h2, v = tg.position - h1;
    const double l1 = a.norm(), l2 = c.norm(), dist = v.norm();
    if (!(l1 > 1e-12 && l2 > 1e-12 && dist > 1e-12)) continue;

    // Bend: the angle between upper and lower bone that puts the effector at the goal's distance.
    const double reach = std::clamp(dist, std::abs(l1 - l2), l1 + l2);
    const double cos_inner = std::clamp((l1 * l1 + l2 * l2 - reach * reach) / (2 * l1 * l2), -1.0, 1.0);
    const double bend_wanted = M_PI - std::acos(cos_inner);
    Vec3 n = a.cross(c);
    // Straight or folded (to rounding: the closed form leaves a limb out of reach straight to about
    // 1e-8, which no plane survives): as at rest. The bend now is then measured about that axis, with
    // its sign (a limb bent a hair the other way would otherwise miss by twice that).
    if (n.norm() < 1e-6 * l1 * l2) n = rest_bend_axis(P, b1, b2, a);
    n.normalize();
    const double bend_now = std::atan2(n.dot(a.cross(c)), a.dot(c));
    const Quat bend(Eigen::AngleAxisd(bend_wanted - bend_now, n));

    // Swing the bent limb onto the goal, then turn it about root->goal towards the pole.
    const Vec3 s_bent = h2 + bend * c;
    Quat swing = Quat::FromTwoVectors(s_bent - h1, v);
    if (tg.use_pole) {
      const Vec3 u = v / dist;
      Vec3 elbow = swing * a;
      Vec3 pole = tg.pole - h1;
      elbow -= u * u.dot(elbow);
      pole -= u * u.dot(pole);
      if (elbow.norm() > 1e-12 && pole.norm() > 1e-12) {
        const double turn = std::atan2(u.dot(elbow.cross(pole)), elbow.dot(pole)) + tg.pole_angle;
        swing = Quat(Eigen::AngleAxisd(turn, u)) * swing;
      }
    }
    write_angles(P, b1, turned(P.frame_linear(b1), P.rotation(b1), swing), theta);
    write_angles(P, b2, turned(P.frame_linear(b2), P.rotation(b2), bend), theta);
    P.project(theta);
  }
  P.evaluate(theta);
}

}  // namespace pinvik::detail
