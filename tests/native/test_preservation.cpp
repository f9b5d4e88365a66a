// What a solve must not touch: bones outside every chain keep their basis bit for bit; chain bones keep
// their location exactly and their scale (to 1e-12), including negative scale.
#include "rigs.hpp"

using namespace rigs;
using pinvik::Options;
using pinvik::Result;

namespace {

// Every bone gets a basis with location, rotation and non-uniform scale; every fourth (1, 5, 9, 13: forearm.L, hand.R, thigh.R) a negative one.
Mat4List messy_basis(Rng& g, const Skeleton& s) {
  Mat4List b;
  for (int i = 0; i < s.bone_count(); ++i) {
    Vec3 scale(uniform(g, 0.7, 1.4), uniform(g, 0.7, 1.4), uniform(g, 0.7, 1.4));
    if (i % 4 == 1) scale = -scale;
    b.push_back(trs(random_vec(g, 0.1), random_rotation(g), scale));
  }
  return b;
}

void expect_preserved(const Skeleton& s, const Mat4List& in, const Result& r, const std::vector<Target>& targets,
                      bool root_translation, const std::string& label) {
  ASSERT_EQ(r.basis.size(), in.size());
  for (int b = 0; b < s.bone_count(); ++b) {
    bool moved = false;
    for (const Target& t : targets) moved = moved || chain_members(s, t)[b];
    if (!moved) {
      EXPECT_TRUE(same_bits(r.basis[b], in[b])) << label << ": bone " << b << " is outside every chain";
      continue;
    }
    if (!(root_translation && s.parent(b) < 0)) {
      EXPECT_TRUE(r.basis[b].col(3) == in[b].col(3)) << label << ": bone " << b << " location changed";
    }
    EXPECT_TRUE(r.basis[b].row(3) == in[b].row(3)) << label;
    const pinvik::BasisParts pin = pinvik::split_basis(in[b]), pout = pinvik::split_basis(r.basis[b]);
    EXPECT_LE((pout.scale - pin.scale).cwiseAbs().maxCoeff(), 1e-12) << label << ": bone " << b << " scale changed";
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(r.basis[b].col(c).head<3>().norm(), in[b].col(c).head<3>().norm(), 1e-12) << label << " bone " << b;
    EXPECT_EQ((r.basis[b].topLeftCorner<3, 3>().determinant() < 0), (in[b].topLeftCorner<3, 3>().determinant() < 0));
  }
}

}  // namespace

TEST(Preservation, BonesOutsideChainsAndChainLocationScale) {
  Rng g(1001);
  const Tree tree = humanoid_tree();
  const Skeleton& s = tree.skel;
  for (Method m : {Method::Pinv, Method::Dls, Method::Lm, Method::Analytic}) {
    for (int i = 0; i < 5; ++i) {
      const Mat4List in = messy_basis(g, s);
      const Mat4List pose = reference_fk(s, in);
      std::vector<Target> targets;
      Target hand;  // left arm, two bones
      hand.bone = tree.effectors[0];
      hand.chain = 2;
      hand.position = tail_of(pose[hand.bone], s.length(hand.bone)) + random_vec(g, 0.2);
      Target foot;  // right leg: the shin's tail as foot head, i.e. thigh and shin move
      foot.bone = tree.effectors[3];
      foot.chain = 3;
      foot.use_tail = false;
      foot.position = head_of(pose[foot.bone]) + random_vec(g, 0.2);
      targets = {hand, foot};
      const Result r = pinvik::solve(s, in, targets, options_for(m));
      ASSERT_TRUE(all_finite(r));
      expect_preserved(s, in, r, targets, false, std::string(pinvik::method_name(m)) + " case " + std::to_string(i));
      // The head target's own bone (the foot) does not move.
      EXPECT_TRUE(same_bits(r.basis[foot.bone], in[foot.bone]));
    }
  }
}

// Chains to the root (root included), with root_translation off and on.
TEST(Preservation, RootChainsAndRootTranslation) {
  Rng g(1002);
  const Tree tree = humanoid_tree();
  const Skeleton& s = tree.skel;
  for (bool root_translation : {false, true}) {
    for (Method m : {Method::Pinv, Method::Dls, Method::Lm}) {
      const Mat4List in = messy_basis(g, s);
      const Mat4List pose = reference_fk(s, in);
      Target hand;
      hand.bone = tree.effectors[1];
      hand.position = tail_of(pose[hand.bone], s.length(hand.bone)) + random_vec(g, 0.3);
      Options opt = options_for(m);
      opt.root_translation = root_translation;
      const Result r = pinvik::solve(s, in, {hand}, opt);
      ASSERT_TRUE(all_finite(r));
      expect_preserved(s, in, r, {hand}, root_translation, std::string(pinvik::method_name(m)));
    }
  }
}

// Stretch scales stretchy bones uniformly, as Blender's IK does (its basis change times the stretch on
// all three axes); their location stays.
TEST(Preservation, StretchScalesUniformly) {
  Rng g(1003);
  Skeleton s = random_chain(g, 3, 0.3, 0.0);
  pinvik::JointSettings j;
  j.stretch = 1.0;
  for (int b = 0; b < 3; ++b) s.set_ik(b, j);
  const Mat4List in = messy_basis(g, s);
  double reach = 0;
  for (int b = 0; b < 3; ++b) reach += s.length(b);
  Target t;
  t.bone = 2;
  t.position = head_of(reference_fk(s, in)[0]) + random_unit(g) * 3 * reach;  // needs stretching
  const Result r = pinvik::solve(s, in, {t}, options_for(Method::Dls));
  ASSERT_TRUE(all_finite(r));
  double stretched = 0;
  for (int b = 0; b < 3; ++b) {
    EXPECT_TRUE(r.basis[b].col(3) == in[b].col(3));
    const double f = r.basis[b].col(1).head<3>().norm() / in[b].col(1).head<3>().norm();
    for (int c : {0, 2}) EXPECT_NEAR(r.basis[b].col(c).head<3>().norm() / in[b].col(c).head<3>().norm(), f, 1e-12);
    stretched = std::max(stretched, f);
  }
  EXPECT_GT(stretched, 1.1);
  Options rigid = options_for(Method::Dls);
  rigid.use_stretch = false;
  const Result rr = pinvik::solve(s, in, {t}, rigid);
  for (int b = 0; b < 3; ++b)
    for (int c = 0; c < 3; ++c)
      EXPECT_NEAR(rr.basis[b].col(c).head<3>().norm(), in[b].col(c).head<3>().norm(), 1e-12);
}
