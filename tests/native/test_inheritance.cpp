// Blender's parent transforms per inheritance mode: the pieces FK composes, and their inverse.
#include "rigs.hpp"

using namespace rigs;
using pinvik::InheritScale;

namespace {

const InheritScale kModes[] = {InheritScale::Full,    InheritScale::FixShear, InheritScale::Aligned,
                               InheritScale::Average, InheritScale::None,     InheritScale::NoneLegacy};

Mat4 sheared(Rng& g) {
  Mat4 m = trs(random_vec(g, 2), random_rotation(g), Vec3(uniform(g, 0.4, 2), uniform(g, 0.4, 2), uniform(g, 0.4, 2)));
  m.topLeftCorner<3, 3>() = m.topLeftCorner<3, 3>() * trs(Vec3::Zero(), random_rotation(g), Vec3(1.0, 1.6, 0.7))
                                                          .topLeftCorner<3, 3>();  // scale along other axes: shear
  return m;
}

}  // namespace

// The stable orthogonalisation keeps Y's direction, makes the axes square and (with normalize) unit,
// and commutes with rotations (what makes the Jacobian exact below such bones).
TEST(Inheritance, OrthogonalizeStableY) {
  Rng g(401);
  for (int i = 0; i < 200; ++i) {
    const Mat3 m = sheared(g).topLeftCorner<3, 3>();
    const Mat3 o = pinvik::orthogonalize_stable_y(m, true);
    EXPECT_LE((o.transpose() * o - Mat3::Identity()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_LE((o.col(1) - m.col(1).normalized()).norm(), 1e-12);
    const Mat3 Q = random_rotation(g);
    EXPECT_LE((pinvik::orthogonalize_stable_y(Q * m, true) - Q * o).cwiseAbs().maxCoeff(), 1e-12);
    const Mat3 k = pinvik::orthogonalize_stable_y(m, false);
    EXPECT_LE(std::abs(k.col(0).dot(k.col(2))), 1e-9 * k.col(0).norm() * k.col(2).norm());
    EXPECT_LE((pinvik::orthogonalize_stable_y(Q * m, false) - Q * k).cwiseAbs().maxCoeff(), 1e-12);
  }
}

// basis_in_frame undoes apply_frame for every mode, under sheared parents.
TEST(Inheritance, BasisInFrameInvertsApplyFrame) {
  Rng g(402);
  for (int i = 0; i < 240; ++i) {
    pinvik::Inheritance how;
    how.scale = kModes[i % 6];
    how.rotation = i % 12 < 6;
    how.local_location = i % 24 < 12;
    const Mat4 parent_rest = trs(random_vec(g, 1), random_rotation(g), Vec3::Ones());
    const Mat4 offset = trs(random_vec(g, 1), random_rotation(g), Vec3::Ones());
    const Mat4 parent_pose = sheared(g);
    const pinvik::ParentFrame f = pinvik::parent_frame(how, offset, &parent_rest, &parent_pose);
    const Mat4 basis = sheared(g);
    const Mat4 pose = pinvik::apply_frame(f, basis);
    EXPECT_LE((pinvik::basis_in_frame(f, pose) - basis).cwiseAbs().maxCoeff(), 1e-9) << i;
    if (how.full()) {
      EXPECT_LE((pose - parent_pose * offset * basis).cwiseAbs().maxCoeff(), 1e-12);
    }
  }
}

// Without rotation inheritance a bone keeps its rest orientation under a turned parent; its head still
// follows the parent.
TEST(Inheritance, NoRotationKeepsTheRestOrientation) {
  Rng g(403);
  Skeleton s = random_chain(g, 2);
  pinvik::Inheritance hinge;
  hinge.rotation = false;
  hinge.scale = InheritScale::None;
  s.set_inheritance(1, hinge);
  EXPECT_FALSE(s.all_full());
  Mat4List basis{trs(Vec3::Zero(), random_rotation(g), Vec3::Ones()), Mat4::Identity()};
  const Mat4List pose = pinvik::forward_kinematics(s, basis);
  EXPECT_LE((pose[1].topLeftCorner<3, 3>() - s.rest(1).topLeftCorner<3, 3>()).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_LE((pose[1].col(3) - (pose[0] * s.offset(1)).col(3)).norm(), 1e-12);
}
