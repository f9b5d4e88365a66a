// Problem::jacobian against central finite differences of the effectors (positions and orthonormalised
// rotations), scaled like the residual rows; columns outside a target's chain must be exactly zero.
#include "rigs.hpp"

using namespace rigs;
using pinvik::DofKind;
using pinvik::Options;
using pinvik::Problem;

namespace {

// A random theta for the problem's DOFs: swings in [-1, 1], twists in [-2, 2], stretch in [0.7, 1.4],
// root locations in [-0.5, 0.5].
VecX random_theta(Rng& g, const Problem& P) {
  VecX th(P.dof_count());
  for (int j = 0; j < P.dof_count(); ++j) {
    switch (P.dofs()[j].kind) {
      case DofKind::RotX:
      case DofKind::RotZ: th[j] = uniform(g, -1, 1); break;
      case DofKind::RotY: th[j] = uniform(g, -2, 2); break;
      case DofKind::Stretch: th[j] = uniform(g, 0.7, 1.4); break;
      default: th[j] = uniform(g, -0.5, 0.5); break;
    }
  }
  return th;
}

struct Snapshot {
  std::vector<Vec3> eff;
  std::vector<Mat3> rot;
};
Snapshot snapshot(Problem& P, const Skeleton& s, const VecX& theta) {
  P.evaluate(theta);
  Snapshot out;
  for (const Target& t : P.targets()) {
    out.eff.push_back(effector_point(s, P.pose(), t));
    // The residual's effector rotation: the core's orthonormalisation of the pose (equal to the polar
    // factor whenever the frame has no shear).
    out.rot.push_back(pinvik::orthonormalize(P.pose()[t.bone].topLeftCorner<3, 3>()));
  }
  return out;
}

// Central difference of the effectors in DOF j, in the residual's row layout and scaling: what column j
// of J (plus the coupling C) must equal.
VecX fd_column(Problem& P, const Skeleton& s, const VecX& theta, int j, double h = 1e-6) {
  VecX tp = theta, tm = theta;
  tp[j] += h;
  tm[j] -= h;
  const Snapshot sp = snapshot(P, s, tp), sm = snapshot(P, s, tm);
  VecX col(P.row_count());
  int r = 0;
  for (size_t t = 0; t < P.targets().size(); ++t) {
    const Target& tg = P.targets()[t];
    col.segment<3>(r) = (sp.eff[t] - sm.eff[t]) / (2 * h) * (tg.weight / P.length_scale());
    r += 3;
    if (tg.use_rotation) {
      col.segment<3>(r) = pinvik::so3_log(sp.rot[t] * sm.rot[t].transpose()) / (2 * h) * (tg.weight * tg.rotation_weight);
      r += 3;
    }
  }
  return col;
}

// Checks J at theta column by column; returns the number of compared columns.
int check_jacobian(const Skeleton& s, const Mat4List& basis, const std::vector<Target>& targets, const Options& opt,
                   Rng& g, double tol = 1e-6) {
  Problem P(s, basis, targets, opt);
  const VecX theta = random_theta(g, P);
  P.evaluate(theta);
  MatX J;
  P.jacobian(J);
  EXPECT_EQ(J.rows(), P.row_count());
  EXPECT_EQ(J.cols(), P.dof_count());
  int rows = 0;
  for (const Target& t : targets) rows += t.use_rotation ? 6 : 3;
  EXPECT_EQ(P.row_count(), rows);

  // The residual rows, from independent FK of the basis the problem would return.
  {
    Mat4List b = P.basis_for(theta);
    const Mat4List pose = reference_fk(s, b);
    P.evaluate(theta);
    VecX e;
    P.residual(e);
    for (size_t t = 0, r = 0; t < targets.size(); ++t) {
      const Target& tg = targets[t];
      const Vec3 pe = (tg.position - effector_point(s, pose, tg)) * (tg.weight / P.length_scale());
      EXPECT_LE((e.segment<3>(r) - pe).norm(), 1e-10 * (1 + pe.norm())) << "residual rows of target " << t;
      r += 3;
      if (tg.use_rotation) {
        const Mat3 M = pose[tg.bone].topLeftCorner<3, 3>();
        const Mat3 Mn = M * M.colwise().norm().cwiseInverse().asDiagonal();
        const bool sheared = (Mn.transpose() * Mn - Mat3::Identity()).cwiseAbs().maxCoeff() > 1e-9;
        const Mat3 R = sheared ? pinvik::orthonormalize(M) : polar_rotation(M);
        const Vec3 re = pinvik::so3_log(tg.rotation * R.transpose()) * (tg.weight * tg.rotation_weight);
        EXPECT_LE((e.segment<3>(r) - re).norm(), 1e-9 * (1 + re.norm())) << "rotation rows of target " << t;
        r += 3;
      }
    }
  }

  int compared = 0;
  for (int j = 0; j < P.dof_count(); ++j) {
    const VecX fd = fd_column(P, s, theta, j);
    const int bone = P.dofs()[j].bone;
    for (size_t t = 0, r = 0; t < targets.size(); ++t) {
      const Target& tg = targets[t];
      const int nrows = tg.use_rotation ? 6 : 3;
      if (!chain_members(s, tg)[bone]) {
        EXPECT_TRUE((J.block(r, j, nrows, 1).array() == 0.0).all())
            << "target " << t << " column " << j << " (bone " << bone << ") is outside the chain but "
            << J.block(r, j, nrows, 1).transpose();
        r += nrows;
        continue;
      }
      ++compared;
      const Vec3 fd_pos = fd.segment<3>(r);
      const Vec3 jp = J.block<3, 1>(r, j);
      EXPECT_LE((jp - fd_pos).norm(), tol * std::max(1.0, fd_pos.norm()))
          << "position rows, target " << t << " column " << j << " (bone " << bone << ", kind "
          << static_cast<int>(P.dofs()[j].kind) << "): J " << jp.transpose() << " fd " << fd_pos.transpose();
      if (tg.use_rotation) {
        const Vec3 fd_rot = fd.segment<3>(r + 3);
        const Vec3 jr = J.block<3, 1>(r + 3, j);
        EXPECT_LE((jr - fd_rot).norm(), tol * std::max(1.0, fd_rot.norm()))
            << "rotation rows, target " << t << " column " << j << " (bone " << bone << ", kind "
            << static_cast<int>(P.dofs()[j].kind) << "): J " << jr.transpose() << " fd " << fd_rot.transpose();
      }
      r += nrows;
    }
  }
  return compared;
}

// Random rotations with location and per-bone uniform scale (no shear anywhere in the tree).
Mat4List random_basis(Rng& g, const Skeleton& s, bool nonuniform = false) {
  Mat4List b;
  for (int i = 0; i < s.bone_count(); ++i) {
    const double u = uniform(g, 0.7, 1.3);
    const Vec3 scale = nonuniform ? Vec3(uniform(g, 0.6, 1.5), uniform(g, 0.6, 1.5), uniform(g, 0.6, 1.5))
                                  : Vec3(u, u, u);
    b.push_back(trs(random_vec(g, 0.2), random_rotation(g), scale));
  }
  return b;
}

Target target(int bone, const Vec3& goal, int chain = 0, bool use_tail = true) {
  Target t;
  t.bone = bone;
  t.position = goal;
  t.chain = chain;
  t.use_tail = use_tail;
  return t;
}
Target rot_target(Rng& g, int bone, int chain = 0) {
  Target t = target(bone, random_vec(g, 1), chain);
  t.use_rotation = true;
  t.rotation = random_rotation(g);
  t.rotation_weight = uniform(g, 0.3, 2.0);
  return t;
}

}  // namespace

TEST(Jacobian, RandomChainPositionAndRotationTargets) {
  Rng g(301);
  for (int trial = 0; trial < 8; ++trial) {
    const Skeleton s = random_chain(g, 7);
    std::vector<Target> targets{rot_target(g, 6), target(3, random_vec(g, 1), 2), target(5, random_vec(g, 1), 3, false)};
    targets[0].weight = 0.7;
    targets[2].weight = 1.8;
    EXPECT_GT(check_jacobian(s, random_basis(g, s), targets, Options{}, g), 0);
  }
}

TEST(Jacobian, TreeWithSeveralTargets) {
  Rng g(302);
  const Tree tree = humanoid_tree();
  for (int trial = 0; trial < 6; ++trial) {
    std::vector<Target> targets{rot_target(g, tree.effectors[0]), target(tree.effectors[1], random_vec(g, 1)),
                                target(tree.effectors[2], random_vec(g, 1), 0, false),
                                rot_target(g, tree.effectors[3], 2), target(tree.neck, random_vec(g, 1), 2)};
    EXPECT_GT(check_jacobian(tree.skel, random_basis(g, tree.skel), targets, Options{}, g), 0);
  }
}

// chain = k: columns of bones above the chain are exactly zero even though they move the effector.
TEST(Jacobian, ChainLengthLimitsColumns) {
  Rng g(303);
  const Skeleton s = random_chain(g, 6);
  for (int k = 1; k <= 6; ++k) {
    std::vector<Target> targets{target(5, random_vec(g, 1), k), target(2, random_vec(g, 1), 0)};
    Problem P(s, random_basis(g, s), targets, Options{});
    EXPECT_EQ(static_cast<int>(P.chain(0).size()), k);
    for (int b = 0; b < 6; ++b) EXPECT_EQ(P.in_chain(0, b), b >= 6 - k) << "k " << k << " bone " << b;
    check_jacobian(s, random_basis(g, s), targets, Options{}, g);
  }
  // A head target does not move with its own bone.
  std::vector<Target> head{target(4, random_vec(g, 1), 2, false)};
  Problem P(s, identity_basis(6), head, Options{});
  ASSERT_EQ(P.chain(0).size(), 1u);
  EXPECT_EQ(P.chain(0)[0], 3);
  check_jacobian(s, random_basis(g, s), head, Options{}, g);
}

// Non-uniform basis scale: the position rows stay exact (any affine parent frame).
TEST(Jacobian, NonUniformScalePositionTargets) {
  Rng g(304);
  for (int trial = 0; trial < 5; ++trial) {
    const Skeleton s = random_chain(g, 6);
    std::vector<Target> targets{target(5, random_vec(g, 1)), target(2, random_vec(g, 1), 0, false)};
    check_jacobian(s, random_basis(g, s, true), targets, Options{}, g);
  }
}

// Locked axes remove columns; stiffness changes only the column weights, not J.
TEST(Jacobian, LocksAndStiffness) {
  Rng g(305);
  Skeleton s = random_chain(g, 6);
  for (int b = 0; b < 6; ++b) {
    pinvik::JointSettings j;
    j.lock[b % 3] = true;
    j.stiffness = Vec3(0.2, 0.5, 0.9);
    s.set_ik(b, j);
  }
  std::vector<Target> targets{rot_target(g, 5), target(3, random_vec(g, 1))};
  Problem P(s, identity_basis(6), targets, Options{});
  EXPECT_EQ(P.dof_count(), 12);
  for (const pinvik::Dof& d : P.dofs()) {
    EXPECT_NE(static_cast<int>(d.kind), d.bone % 3);
    EXPECT_DOUBLE_EQ(d.weight, 1.0 - s.ik(d.bone).stiffness[static_cast<int>(d.kind)]);
  }
  for (int trial = 0; trial < 4; ++trial) check_jacobian(s, random_basis(g, s), targets, Options{}, g);
}

// Stretch DOF (ik_stretch > 0): d effector / d stretch for position targets; a rotation goal on a
// stretched bone whose ancestors do not stretch (its own Y scale does not turn it).
TEST(Jacobian, StretchDof) {
  Rng g(306);
  for (int trial = 0; trial < 5; ++trial) {
    Skeleton s = random_chain(g, 5);
    for (int b : {1, 3, 4}) {
      pinvik::JointSettings j;
      j.stretch = uniform(g, 0.1, 1.0);
      s.set_ik(b, j);
    }
    std::vector<Target> targets{target(4, random_vec(g, 1)), rot_target(g, 1), target(2, random_vec(g, 1)),
                                target(3, random_vec(g, 1), 0, false)};
    Problem P(s, identity_basis(5), targets, Options{});
    int stretch = 0;
    for (const pinvik::Dof& d : P.dofs()) stretch += d.kind == DofKind::Stretch;
    EXPECT_EQ(stretch, 3);
    check_jacobian(s, random_basis(g, s), targets, Options{}, g);
    Options off;
    off.use_stretch = false;
    Problem Q(s, identity_basis(5), targets, off);
    EXPECT_EQ(Q.dof_count(), 15);
  }
}

// A stretched ancestor shears its children; the rotation rows of a rotation target below it must
// still be the derivative of the residual's rotation (the orthonormalised effector rotation), also in
// the stretch column. CORE BUG (reported): the rotation rows assume a shear-free parent frame
// (A v / cbrt|det A|) and are zero for stretch columns, so they are off by 5-30% here.
TEST(Jacobian, StretchDofRotationTargetBelow) {
  Rng g(307);
  for (int trial = 0; trial < 4; ++trial) {
    Skeleton s = random_chain(g, 4);
    pinvik::JointSettings j;
    j.stretch = 0.5;
    s.set_ik(1, j);
    std::vector<Target> targets{rot_target(g, 3)};
    check_jacobian(s, random_basis(g, s), targets, Options{}, g);
  }
}

// Every way a bone can inherit from its parent (Blender's inherit_scale modes, no rotation, no local
// location), down chains and a tree with uniform scales: the rotation columns stay exact, including
// below a bone that does not inherit rotation (only its head follows) and for coupled DOFs.
void random_inheritance(Rng& g, Skeleton& s) {
  for (int b = 0; b < s.bone_count(); ++b) {
    pinvik::Inheritance how;
    how.scale = static_cast<pinvik::InheritScale>(static_cast<int>(uniform(g, 0, 5.999)));
    how.rotation = uniform(g, 0, 1) > 0.3;
    how.local_location = uniform(g, 0, 1) > 0.3;
    s.set_inheritance(b, how);
  }
}

TEST(Jacobian, EveryInheritanceMode) {
  Rng g(309);
  for (int trial = 0; trial < 12; ++trial) {
    Skeleton s = random_chain(g, 7);
    random_inheritance(g, s);
    std::vector<Target> targets{rot_target(g, 6), target(3, random_vec(g, 1), 2), target(5, random_vec(g, 1), 3, false)};
    Options opt;
    opt.root_translation = trial % 2 == 1;  // also with the root's location free, in or out of its rest axes
    check_jacobian(s, random_basis(g, s), targets, opt, g);
  }
  Tree tree = humanoid_tree();
  for (int trial = 0; trial < 6; ++trial) {
    random_inheritance(g, tree.skel);
    std::vector<Target> targets{rot_target(g, tree.effectors[0]), target(tree.effectors[1], random_vec(g, 1)),
                                target(tree.effectors[2], random_vec(g, 1), 3)};
    check_jacobian(tree.skel, random_basis(g, tree.skel), targets, Options{}, g);
  }
}

// Where the derivative would not be exact, the problem is refused, naming the bone: a bone turning in
// a non-uniformly scaled frame above one that drops or evens out scale, or a stretchy bone above it.
TEST(Jacobian, InexactInheritanceIsRefusedByBone) {
  Rng g(310);
  Skeleton s = chain_with_aligned_tip(g);
  Mat4List basis = random_basis(g, s);
  basis[0] = trs(Vec3::Zero(), random_rotation(g), Vec3(1.0, 2.0, 0.5));
  const std::vector<Target> targets{target(2, random_vec(g, 1), 2)};
  try {
    Problem P(s, basis, targets, Options{});
    FAIL() << "accepted a non-uniform frame above an ALIGNED bone";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("bone 1 turns in a non-uniformly scaled frame"), std::string::npos) << e.what();
  }
  basis[0] = trs(Vec3::Zero(), random_rotation(g), Vec3(1.5, 1.5, 1.5));  // uniform: exact, accepted
  EXPECT_NO_THROW(Problem(s, basis, targets, Options{}));
  pinvik::JointSettings stretchy;
  stretchy.stretch = 0.5;
  s.set_ik(1, stretchy);
  EXPECT_THROW(Problem(s, basis, targets, Options{}), std::invalid_argument);
  Options rigid;
  rigid.use_stretch = false;
  EXPECT_NO_THROW(Problem(s, basis, targets, rigid));
}

// Root translation DOFs: columns are the root's rest axes.
TEST(Jacobian, RootTranslation) {
  Rng g(308);
  Options opt;
  opt.root_translation = true;
  for (int trial = 0; trial < 4; ++trial) {
    const Skeleton s = random_chain(g, 5);
    std::vector<Target> targets{rot_target(g, 4), target(2, random_vec(g, 1))};
    Problem P(s, identity_basis(5), targets, opt);
    EXPECT_EQ(P.dof_count(), 18);
    check_jacobian(s, random_basis(g, s), targets, opt, g);
  }
  const Tree tree = humanoid_tree();
  std::vector<Target> targets{rot_target(g, tree.effectors[0]), target(tree.effectors[2], random_vec(g, 1)),
                              target(tree.effectors[3], random_vec(g, 1), 3)};
  for (int trial = 0; trial < 3; ++trial) check_jacobian(tree.skel, random_basis(g, tree.skel), targets, opt, g);
}

// length_scale is the "chain length" unit of Options.damping and Options.max_step: the lengths of the
// moving bones plus the gaps between a moving parent's tail and its child's head. For a connected
// straight chain that is the plain sum of the lengths, the chain's reach.
TEST(Jacobian, LengthScaleIsTheChainLength) {
  const Skeleton s = straight_chain({1.0, 2.0, 3.0, 0.5});
  Target t;
  t.bone = 3;
  t.chain = 3;  // bones 1, 2, 3 move: 2 + 3 + 0.5
  Problem P(s, identity_basis(4), {t}, Options{});
  EXPECT_NEAR(P.length_scale(), 5.5, 1e-12);

  // Child head 0.25 away from its parent's tail (not connected): the gap adds to the length.
  const Skeleton gap({-1, 0}, Mat4List{Mat4::Identity(), translation(Vec3(0.25, 1.0, 0))}, {1.0, 2.0});
  t.bone = 1;
  t.chain = 0;
  Problem Q(gap, identity_basis(2), {t}, Options{});
  EXPECT_NEAR(Q.length_scale(), 3.25, 1e-12);
}

// Coupling: DOFs outside a target's chain that still move its effector (here the spine and hips under
// a neck target with chain = 2, moving because an arm target's chain reaches the root). J leaves them
// out (exactly zero); the coupling matrix C holds exactly them, so J + C is the full derivative.
TEST(Jacobian, CouplingColumnsCompleteTheDerivative) {
  Rng g(309);
  const Tree tree = humanoid_tree();
  const Skeleton& s = tree.skel;
  for (int trial = 0; trial < 4; ++trial) {
    std::vector<Target> targets{target(tree.neck, random_vec(g, 1), 2), rot_target(g, tree.effectors[0]),
                                target(tree.effectors[2], random_vec(g, 1), 2)};
    Problem P(s, random_basis(g, s), targets, Options{});
    EXPECT_TRUE(P.has_coupling());
    const VecX theta = random_theta(g, P);
    P.evaluate(theta);
    MatX J, C, J_only;
    P.jacobian(J, &C);
    P.jacobian(J_only);
    EXPECT_TRUE(J == J_only);
    ASSERT_EQ(C.rows(), J.rows());
    ASSERT_EQ(C.cols(), J.cols());
    for (int j = 0; j < P.dof_count(); ++j) {
      const VecX fd = fd_column(P, s, theta, j);
      const int bone = P.dofs()[j].bone;
      for (size_t t = 0, r = 0; t < targets.size(); ++t) {
        const Target& tg = targets[t];
        const int nrows = tg.use_rotation ? 6 : 3;
        const bool in = chain_members(s, tg)[bone] != 0;
        bool ancestor = false;
        for (int a = tg.bone; a >= 0; a = s.parent(a)) ancestor = ancestor || (a == bone && (tg.use_tail || a != tg.bone));
        const MatX c_col = C.block(r, j, nrows, 1), j_col = J.block(r, j, nrows, 1);
        if (in) {
          EXPECT_TRUE((c_col.array() == 0.0).all()) << "C inside the chain, target " << t;
        } else {
          EXPECT_TRUE((j_col.array() == 0.0).all()) << "J outside the chain, target " << t;
        }
        if (!ancestor) {
          EXPECT_TRUE((c_col.array() == 0.0).all()) << "C off the effector's path, target " << t;
        }
        const Vec3 fd_pos = fd.segment<3>(r);
        const Vec3 full = J.block<3, 1>(r, j) + C.block<3, 1>(r, j);
        EXPECT_LE((full - fd_pos).norm(), 1e-6 * std::max(1.0, fd_pos.norm())) << "target " << t << " column " << j;
        if (tg.use_rotation) {
          const Vec3 fd_rot = fd.segment<3>(r + 3);
          const Vec3 fr = J.block<3, 1>(r + 3, j) + C.block<3, 1>(r + 3, j);
          EXPECT_LE((fr - fd_rot).norm(), 1e-6 * std::max(1.0, fd_rot.norm())) << "target " << t << " column " << j;
        }
        r += nrows;
      }
    }
  }
  // A single chain has nothing outside it.
  std::vector<Target> one{target(tree.effectors[0], Vec3::Zero(), 3)};
  Problem Q(s, identity_basis(s.bone_count()), one, Options{});
  EXPECT_FALSE(Q.has_coupling());
}
