// solve_sequence solves each frame as solve() would from the previous frame's result (the same
// targets converge, the poses agree to well within the tolerance's order), a bone held still keeps its
// bits, and pieces of a sequence give one call's bits (bases returned or written into the caller's
// rows); identical solves are bit-identical, restarts included.
#include <algorithm>
#include <cmath>
#include <type_traits>

#include "rigs.hpp"

using namespace rigs;
using pinvik::Options;
using pinvik::Result;
using pinvik::SequenceResult;

namespace {

struct Scene {
  Skeleton skel;
  Mat4List basis0;
  std::vector<Target> targets;
  std::vector<Vec3> positions;  // frames x targets
  std::vector<Mat3> rotations;  // frames x targets, or empty
};

// Moving goals: FK of an animated pose (each chain joint swinging sinusoidally), so most frames are
// reachable; on frames 12-15 the first target's goal jumps out of reach.
void moving_goals(Rng& g, Scene& sc, int frames) {
  const Skeleton& s = sc.skel;
  std::vector<Vec3> amp, phase;
  for (int b = 0; b < s.bone_count(); ++b) amp.push_back(random_vec(g, 0.6)), phase.push_back(random_vec(g, 3));
  sc.positions.clear();
  sc.rotations.clear();
  bool any_rotation = false;
  for (const Target& t : sc.targets) any_rotation = any_rotation || t.use_rotation;
  for (int f = 0; f < frames; ++f) {
    Mat4List basis = sc.basis0;  // bones outside every chain stay as they start
    for (int b = 0; b < s.bone_count(); ++b) {
      bool moves = false;
      for (const Target& t : sc.targets) moves = moves || chain_members(s, t)[b];
      if (!moves) continue;
      Vec3 a;
      for (int k = 0; k < 3; ++k) a[k] = amp[b][k] * std::sin(0.3 * f + phase[b][k]);
      basis[b] = affine(joint_rotation(a), Vec3::Zero());
    }
    const Mat4List pose = reference_fk(s, basis);
    for (size_t t = 0; t < sc.targets.size(); ++t) {
      Vec3 p = effector_point(s, pose, sc.targets[t]);
      if (t == 0 && f >= 12 && f <= 15) p += Vec3(10, 0, 0);
      sc.positions.push_back(p);
      if (any_rotation) sc.rotations.push_back(polar_rotation(pose[sc.targets[t].bone].topLeftCorner<3, 3>()));
    }
  }
}

Mat4List random_start(Rng& g, const Skeleton& s) { return random_pose(g, s, 0.4, 0.4); }

Scene chain_scene(Rng& g, int frames, bool with_rotations) {
  Scene sc{random_chain(g, 6), {}, {}, {}, {}};
  sc.basis0 = random_start(g, sc.skel);
  Target tip;
  tip.bone = 5;
  tip.use_rotation = with_rotations;
  Target mid;
  mid.bone = 2;
  mid.weight = 0.5;
  sc.targets = {tip, mid};
  moving_goals(g, sc, frames);  // the mid target's rotations are ignored (no use_rotation)
  return sc;
}

Scene tree_limbs_scene(Rng& g, int frames) {
  const Tree tree = humanoid_tree();
  Scene sc{tree.skel, {}, {}, {}, {}};
  sc.basis0 = random_start(g, sc.skel);
  for (int e : tree.effectors) {
    Target t;
    t.bone = e;
    t.chain = 2;
    sc.targets.push_back(t);
  }
  moving_goals(g, sc, frames);
  return sc;
}

// Frame f's goals on `targets`.
std::vector<Target> goals_of(const Scene& sc, int f) {
  const int k = static_cast<int>(sc.targets.size());
  std::vector<Target> targets = sc.targets;
  for (int t = 0; t < k; ++t) {
    targets[t].position = sc.positions[f * k + t];
    if (!sc.rotations.empty() && targets[t].use_rotation) targets[t].rotation = sc.rotations[f * k + t];
  }
  return targets;
}

// Largest entry of a - b over frames x bones.
double largest_difference(const Mat4List& a, const Mat4List& b) {
  double d = 0.0;
  for (size_t i = 0; i < a.size(); ++i) d = std::max(d, (a[i] - b[i]).cwiseAbs().maxCoeff());
  return d;
}

// Each frame of solve_sequence against solve() from the sequence's own previous frame: the same targets
// converge, to the same residuals, and the poses agree to rounding (the sequence keeps the angles a frame
// ended with where solve() decomposes its basis again); the bones outside every chain are the start's,
// bit for bit.
void expect_sequence_matches_solve(const Scene& sc, const Options& opt, const std::string& label, bool mixed = true) {
  const SequenceResult seq = pinvik::solve_sequence(sc.skel, sc.basis0, sc.targets, sc.positions, sc.rotations, opt);
  const int n = sc.skel.bone_count(), k = static_cast<int>(sc.targets.size());
  const int frames = static_cast<int>(sc.positions.size()) / k;
  ASSERT_EQ(seq.frames, frames) << label;
  ASSERT_EQ(seq.bones, n);
  ASSERT_EQ(seq.targets, k);
  ASSERT_EQ(seq.basis.size(), static_cast<size_t>(frames) * n);
  std::vector<char> moved(n, 0);
  for (const Target& t : sc.targets)
    for (int b = 0; b < n; ++b) moved[b] = moved[b] || chain_members(sc.skel, t)[b];
  int converged = 0;
  for (int f = 0; f < frames; ++f) {
    const Mat4List start = f == 0 ? sc.basis0 : Mat4List(seq.basis.begin() + (f - 1) * n, seq.basis.begin() + f * n);
    const Result ref = pinvik::solve(sc.skel, start, goals_of(sc, f), opt);
    const Mat4List got(seq.basis.begin() + f * n, seq.basis.begin() + (f + 1) * n);
    for (int b = 0; b < n; ++b) {
      if (!moved[b]) {
        EXPECT_TRUE(same_bits(got[b], start[b])) << label << " frame " << f << " bone " << b;
      }
    }
    EXPECT_LE(largest_difference(got, ref.basis), 1e-8) << label << " frame " << f;
    EXPECT_EQ(seq.converged[f] != 0, ref.converged) << label << " frame " << f;
    for (int t = 0; t < k; ++t) {
      EXPECT_EQ(seq.target_converged[f * k + t] != 0, ref.target_converged[t] != 0) << label << " frame " << f;
      EXPECT_NEAR(seq.residuals[f * k + t], ref.residuals[t], 1e-8) << label << " frame " << f;
      EXPECT_NEAR(seq.rotation_residuals[f * k + t], ref.rotation_residuals[t], 1e-8) << label << " frame " << f;
    }
    converged += ref.converged;
  }
  // The scene is meant to mix reached and unreached frames (unless a translating root reaches them all).
  EXPECT_GT(converged, 0) << label;
  if (mixed) {
    EXPECT_LT(converged, frames) << label;
  }
}

// solve_sequence in pieces of `sizes` frames (SequenceSolver) gives one call's bits.
void expect_pieces_equal_one_call(const Scene& sc, const Options& opt, const std::vector<int>& sizes,
                                  const Mat4List& poses = {}) {
  const int n = sc.skel.bone_count(), k = static_cast<int>(sc.targets.size());
  const SequenceResult one = pinvik::solve_sequence(sc.skel, sc.basis0, sc.targets, sc.positions, sc.rotations, opt, poses);
  pinvik::SequenceSolver pieces(sc.skel, sc.basis0, sc.targets, opt);
  int f = 0;
  bool into_rows = false;  // every other piece writes its bases row-major into the caller's memory
  for (int size : sizes) {
    const auto slice = [&](const auto& all, int per) {
      using V = std::decay_t<decltype(all)>;
      return all.empty() ? V{} : V(all.begin() + f * per, all.begin() + (f + size) * per);
    };
    std::vector<double> rows(static_cast<size_t>(size) * n * 16, std::nan(""));
    const SequenceResult part = pieces.solve(slice(sc.positions, k), slice(sc.rotations, k), slice(poses, n),
                                             into_rows ? rows.data() : nullptr);
    ASSERT_EQ(part.frames, size);
    if (into_rows) {
      EXPECT_TRUE(part.basis.empty());
      for (int i = 0; i < size * n; ++i) {
        const Mat4 written = Eigen::Map<const pinvik::RowMat4>(rows.data() + 16 * i);
        EXPECT_TRUE(same_bits(written, one.basis[f * n + i])) << "rows: frame " << f + i / n << " bone " << i % n;
      }
    }
    for (int i = 0; !into_rows && i < size * n; ++i)
      EXPECT_TRUE(same_bits(part.basis[i], one.basis[f * n + i])) << "frame " << f + i / n << " bone " << i % n;
    into_rows = !into_rows;
    for (int i = 0; i < size * k; ++i) {
      EXPECT_EQ(part.residuals[i], one.residuals[f * k + i]);
      EXPECT_EQ(part.rotation_residuals[i], one.rotation_residuals[f * k + i]);
      EXPECT_EQ(part.target_converged[i], one.target_converged[f * k + i]);
    }
    for (int i = 0; i < size; ++i) EXPECT_EQ(part.iterations[i], one.iterations[f + i]) << "frame " << f + i;
    f += size;
    EXPECT_EQ(pieces.frames_done(), f);
  }
  ASSERT_EQ(f, one.frames);
}

constexpr int kFrames = 20;

}  // namespace

class Sequence : public ::testing::TestWithParam<Method> {};

TEST_P(Sequence, MatchesSolveFrameByFrameOnChain) {
  Rng g(901);
  const Scene sc = chain_scene(g, kFrames, true);
  expect_sequence_matches_solve(sc, options_for(GetParam()), std::string(pinvik::method_name(GetParam())) + " chain");
  const Scene plain = chain_scene(g, kFrames, false);
  expect_sequence_matches_solve(plain, options_for(GetParam()), std::string(pinvik::method_name(GetParam())) + " chain, no rotations");
}

TEST_P(Sequence, MatchesSolveFrameByFrameWithRestartsAndRestWeight) {
  Rng g(902);
  const Scene sc = chain_scene(g, kFrames, false);
  Options opt = options_for(GetParam());
  opt.restarts = 2;
  opt.seed = 42;
  opt.rest_weight = 0.2;
  expect_sequence_matches_solve(sc, opt, std::string(pinvik::method_name(GetParam())) + " restarts");
}

INSTANTIATE_TEST_SUITE_P(Methods, Sequence, ::testing::Values(Method::Pinv, Method::Dls, Method::Lm),
                         [](const ::testing::TestParamInfo<Method>& i) { return std::string(pinvik::method_name(i.param)); });

TEST(Sequence, AnalyticMatchesSolveFrameByFrameOnTreeLimbs) {
  Rng g(903);
  const Scene sc = tree_limbs_scene(g, kFrames);
  expect_sequence_matches_solve(sc, options_for(Method::Analytic), "analytic tree limbs");
}

TEST(Sequence, TreeFullChainsDls) {
  Rng g(904);
  Scene sc = tree_limbs_scene(g, kFrames);
  for (Target& t : sc.targets) t.chain = 0;
  expect_sequence_matches_solve(sc, options_for(Method::Dls), "dls tree chains to the root");
}

// A bake cut into chunks bakes what one call would: pieces of a sequence, of any sizes, with seeded
// restarts and unreachable frames, and with each frame's poses.
TEST(Sequence, PiecesGiveOneCallsBits) {
  Rng g(910);
  Scene sc = chain_scene(g, kFrames, true);
  Options opt = options_for(Method::Dls);
  opt.restarts = 2;
  opt.seed = 7;
  for (const std::vector<int>& sizes : {std::vector<int>{7, 1, 12}, {0, 20, 0}, {1, 1, 18}})
    expect_pieces_equal_one_call(sc, opt, sizes);
  Scene limbs = tree_limbs_scene(g, kFrames);
  const int n = limbs.skel.bone_count();
  Mat4List poses;
  for (int f = 0; f < kFrames; ++f)
    for (int b = 0; b < n; ++b) poses.push_back(affine(joint_rotation(Vec3(0.02 * f, 0.01 * b, 0.0)), Vec3(0, 0.01 * f, 0)));
  expect_pieces_equal_one_call(limbs, options_for(Method::Dls), {5, 15}, poses);
  expect_pieces_equal_one_call(limbs, options_for(Method::Analytic), {3, 3, 14});
}

// Goals that hold still after the first frame: every later frame is the first frame's basis bit for
// bit, without an iteration (its angles carry over; decomposed again they would differ in the last
// bits, and each frame's keys with them).
TEST(Sequence, GoalsHeldStillKeepTheBasisBitForBit) {
  Rng g(911);
  for (const bool rotations : {false, true}) {
    Scene sc = chain_scene(g, 1, rotations);
    Scene still = sc;
    for (int f = 1; f < kFrames; ++f) {
      still.positions.insert(still.positions.end(), sc.positions.begin(), sc.positions.end());
      still.rotations.insert(still.rotations.end(), sc.rotations.begin(), sc.rotations.end());
    }
    const SequenceResult s =
        pinvik::solve_sequence(still.skel, still.basis0, still.targets, still.positions, still.rotations, Options{});
    const int n = sc.skel.bone_count();
    ASSERT_TRUE(s.converged[0]);
    for (int f = 1; f < kFrames; ++f) {
      EXPECT_EQ(s.iterations[f], 0) << "frame " << f;
      for (int t = 0; t < static_cast<int>(sc.targets.size()); ++t)  // from the goals, not the last frame's FK alone
        EXPECT_EQ(s.residuals[f * sc.targets.size() + t], s.residuals[t]) << "frame " << f;
      for (int b = 0; b < n; ++b) EXPECT_TRUE(same_bits(s.basis[f * n + b], s.basis[b])) << "frame " << f << " bone " << b;
    }
  }
}

// The same on a chain with what the kept angles must carry besides rotations: a stretchy bone (a
// stretched frame is decomposed again, its scale taken into the basis), a root that translates, and a
// swing with one axis locked and the other limited (project()'s box).
TEST(Sequence, MatchesSolveWithStretchRootTranslationAndABoxedSwing) {
  Rng g(912);
  Scene sc = chain_scene(g, kFrames, false);
  pinvik::JointSettings stretchy;
  stretchy.stretch = 0.3;
  sc.skel.set_ik(3, stretchy);
  pinvik::JointSettings boxed;
  boxed.lock = {true, false, false};
  boxed.use_limit = {false, false, true};
  boxed.min = Vec3(0, 0, -0.6);
  boxed.max = Vec3(0, 0, 0.6);
  sc.skel.set_ik(4, boxed);
  Options opt = options_for(Method::Dls);
  opt.root_translation = true;
  expect_sequence_matches_solve(sc, opt, "stretch, root translation, boxed swing", false);
}

// A pose that scales the frame of a moved bone unevenly above a bone that inherits scale otherwise
// than fully (which PinvIK cannot differentiate) is refused before any frame of its piece: the error
// names the pose and the bone, frames_done stays where it was, and the solver goes on with a good piece
// as if the bad one had not been given.
TEST(Sequence, APoseWithoutAnExactJacobianIsRefusedBeforeItsPiece) {
  Rng g(913);
  Skeleton s = chain_with_aligned_tip(g);
  const Mat4List basis0 = identity_basis(3);
  const Mat4List rest_pose = reference_fk(s, basis0);
  Target t;
  t.bone = 2;
  t.chain = 2;
  t.position = tail_of(rest_pose[2], s.length(2));
  Mat4List poses;
  for (int f = 0; f < 5; ++f) {
    poses.insert(poses.end(), basis0.begin(), basis0.end());
    if (f == 4) poses[f * 3] = trs(Vec3::Zero(), Mat3::Identity(), Vec3(1.0, 2.0, 0.5));
  }
  const std::vector<Vec3> goals(5, t.position);
  pinvik::SequenceSolver solver(s, basis0, {t}, Options{}), fresh(s, basis0, {t}, Options{});
  EXPECT_EQ(solver.solve({goals.begin(), goals.begin() + 3}, {}, {poses.begin(), poses.begin() + 9}).frames, 3);
  try {
    solver.solve({goals.begin() + 3, goals.end()}, {}, {poses.begin() + 9, poses.end()});
    FAIL() << "accepted a non-uniform frame above an ALIGNED bone";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("poses[1]: bone 1 turns in a non-uniformly scaled frame"), std::string::npos)
        << e.what();
  }
  EXPECT_EQ(solver.frames_done(), 3);
  const SequenceResult went_on = solver.solve({goals.begin() + 3, goals.begin() + 4}, {}, {poses.begin() + 9, poses.begin() + 12});
  fresh.solve({goals.begin(), goals.begin() + 3}, {}, {poses.begin(), poses.begin() + 9});
  const SequenceResult expected = fresh.solve({goals.begin() + 3, goals.begin() + 4}, {}, {poses.begin() + 9, poses.begin() + 12});
  EXPECT_EQ(solver.frames_done(), 4);
  for (int b = 0; b < 3; ++b) EXPECT_TRUE(went_on.basis[b] == expected.basis[b]) << "bone " << b;
}

// Pieces without rotations use each target's own, as one call does, whatever an earlier piece gave.
TEST(Sequence, APieceWithoutRotationsUsesTheTargetsOwn) {
  Rng g(914);
  const Scene sc = chain_scene(g, 4, true);
  const int k = static_cast<int>(sc.targets.size());
  const std::vector<Vec3> later(sc.positions.begin() + 2 * k, sc.positions.end());
  pinvik::SequenceSolver solver(sc.skel, sc.basis0, sc.targets, Options{});
  solver.solve({sc.positions.begin(), sc.positions.begin() + 2 * k}, {sc.rotations.begin(), sc.rotations.begin() + 2 * k});
  const SequenceResult part = solver.solve(later, {});
  pinvik::SequenceSolver plain(sc.skel, sc.basis0, sc.targets, Options{});
  plain.solve({sc.positions.begin(), sc.positions.begin() + 2 * k}, {sc.rotations.begin(), sc.rotations.begin() + 2 * k});
  std::vector<Mat3> own;
  for (int f = 0; f < 2; ++f)
    for (const Target& t : sc.targets) own.push_back(t.rotation);
  const SequenceResult same = plain.solve(later, own);
  ASSERT_EQ(part.basis.size(), same.basis.size());
  for (size_t i = 0; i < part.basis.size(); ++i) EXPECT_TRUE(same_bits(part.basis[i], same.basis[i])) << i;
}

// Turns measured during the solve are what anchored_turns measures on the bases it returns, piece after
// piece (the first frame has none before it), whether the one Problem's poses are read (a chain) or the
// result is taken through FK (limbs in independent groups).
TEST(Sequence, TrackedTurnsAreThoseOfTheBasesItReturns) {
  Rng g(915);
  const Scene chain = chain_scene(g, kFrames, true);
  const Scene limbs = tree_limbs_scene(g, kFrames);
  for (const Scene* sc : {&chain, &limbs}) {
    const int n = sc->skel.bone_count(), k = static_cast<int>(sc->targets.size());
    std::vector<int> bones, anchors;
    for (int b = 1; b < n; ++b) bones.push_back(b), anchors.push_back(b % 3 == 0 ? -1 : sc->skel.parent(b));
    pinvik::SequenceSolver solver(sc->skel, sc->basis0, sc->targets, Options{});
    solver.track_turns(bones, anchors);
    Mat4List all;
    std::vector<double> turns;
    for (const auto& [a, b] : {std::pair<int, int>{0, 7}, {7, kFrames}}) {
      const SequenceResult part = solver.solve(
          {sc->positions.begin() + a * k, sc->positions.begin() + b * k},
          sc->rotations.empty() ? std::vector<Mat3>{} : std::vector<Mat3>(sc->rotations.begin() + a * k, sc->rotations.begin() + b * k));
      ASSERT_EQ(part.turn_bones, static_cast<int>(bones.size()));
      all.insert(all.end(), part.basis.begin(), part.basis.end());
      turns.insert(turns.end(), part.turns.begin(), part.turns.end());
    }
    const std::vector<double> want = pinvik::anchored_turns(sc->skel, all, kFrames, bones, anchors);
    const size_t m = bones.size();
    for (size_t i = 0; i < m; ++i) EXPECT_EQ(turns[i], 0.0);
    double largest = 0.0;
    for (size_t i = 0; i < want.size(); ++i) {
      EXPECT_NEAR(turns[m + i], want[i], 1e-7) << "frame " << i / m + 1 << " bone " << bones[i % m];
      largest = std::max(largest, want[i]);
    }
    EXPECT_GT(largest, 0.1);  // the bones do turn
  }
  // A chain below bones that each frame's poses turn (kept from one evaluate to the next while their
  // basis holds, here on no frame), with the meter set mid-sequence: its first turns are from the
  // frame solved before, not 0.
  {
    Scene sc = chain_scene(g, kFrames, false);
    sc.targets = {sc.targets[0]};
    sc.targets[0].chain = 3;
    const int n = sc.skel.bone_count();
    std::vector<Vec3> goals;
    for (int f = 0; f < kFrames; ++f) goals.push_back(sc.positions[f * 2]);
    Mat4List poses;
    for (int f = 0; f < kFrames; ++f)
      for (int b = 0; b < n; ++b) poses.push_back(b < 3 ? affine(joint_rotation(Vec3(0.05 * f, 0.02 * b, 0.0)), Vec3::Zero()) : sc.basis0[b]);
    const std::vector<int> bones{3, 4, 5, 2}, anchors{2, 2, -1, 1};
    pinvik::SequenceSolver solver(sc.skel, sc.basis0, sc.targets, Options{});
    const SequenceResult head = solver.solve({goals.begin(), goals.begin() + 5}, {}, {poses.begin(), poses.begin() + 5 * n});
    solver.track_turns(bones, anchors);
    const SequenceResult rest = solver.solve({goals.begin() + 5, goals.end()}, {}, {poses.begin() + 5 * n, poses.end()});
    Mat4List all(head.basis.begin() + 4 * n, head.basis.end());
    all.insert(all.end(), rest.basis.begin(), rest.basis.end());
    const std::vector<double> want = pinvik::anchored_turns(sc.skel, all, kFrames - 4, bones, anchors);
    ASSERT_EQ(rest.turns.size(), want.size());
    for (size_t i = 0; i < want.size(); ++i) EXPECT_NEAR(rest.turns[i], want[i], 1e-7) << i;
    EXPECT_GT(rest.turns[0] + rest.turns[3], 0.0);  // the first frame's turns are measured, not 0
  }
  pinvik::SequenceSolver solver(chain.skel, chain.basis0, chain.targets, Options{});
  try {
    solver.track_turns({1, 9}, {0, 0});
    FAIL() << "accepted bone 9 of a 6-bone chain";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("bones[1] = 9"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(solver.solve(chain.positions, chain.rotations).turns.empty());  // not tracking
}

TEST(Sequence, ZeroFrames) {
  Rng g(905);
  const Scene sc = chain_scene(g, 1, false);
  const SequenceResult s = pinvik::solve_sequence(sc.skel, sc.basis0, sc.targets, {}, {}, pinvik::Options{});
  EXPECT_EQ(s.frames, 0);
  EXPECT_TRUE(s.basis.empty());
}

// Determinism: the same input gives the same bits, also with seeded restarts (which must run).
TEST(Determinism, IdenticalSolvesAreBitIdentical) {
  Rng g(906);
  for (Method m : {Method::Pinv, Method::Dls, Method::Lm, Method::Analytic}) {
    Scene sc = m == Method::Analytic ? tree_limbs_scene(g, 1) : chain_scene(g, 1, true);
    // Hold the first target's chain still with limits, its goal in reach, so that the restarts run.
    pinvik::JointSettings stiff;
    stiff.use_limit = {true, true, true};
    stiff.min = Vec3::Constant(-0.01);
    stiff.max = Vec3::Constant(0.01);
    int root = sc.targets[0].bone;
    for (int b = root, n = 0; b >= 0 && (sc.targets[0].chain == 0 || n < sc.targets[0].chain);
         b = sc.skel.parent(b), ++n)
      sc.skel.set_ik(b, stiff), root = b;
    const Mat4List pose = reference_fk(sc.skel, sc.basis0);
    const Vec3 tip = tail_of(pose[sc.targets[0].bone], sc.skel.length(sc.targets[0].bone));
    sc.targets[0].position = tip + 0.2 * (head_of(pose[root]) - tip);  // in reach, past the limits
    for (size_t t = 1; t < sc.targets.size(); ++t) sc.targets[t].position = sc.positions[t];
    Options opt = options_for(m);
    opt.restarts = 0;
    const Result plain = pinvik::solve(sc.skel, sc.basis0, sc.targets, opt);
    opt.restarts = 3;
    opt.seed = 1234;
    const Result a = pinvik::solve(sc.skel, sc.basis0, sc.targets, opt);
    const Result b = pinvik::solve(sc.skel, sc.basis0, sc.targets, opt);
    EXPECT_FALSE(a.converged);
    EXPECT_GT(a.iterations, plain.iterations) << pinvik::method_name(m) << ": restarts did not run";
    ASSERT_EQ(a.basis.size(), b.basis.size());
    EXPECT_EQ(std::memcmp(a.basis.data(), b.basis.data(), a.basis.size() * sizeof(Mat4)), 0) << pinvik::method_name(m);
    EXPECT_EQ(a.residuals, b.residuals);
    EXPECT_EQ(a.rotation_residuals, b.rotation_residuals);
    EXPECT_EQ(a.iterations, b.iterations);
    opt.restarts = 0;
    const Result c = pinvik::solve(sc.skel, sc.basis0, sc.targets, opt);
    EXPECT_EQ(std::memcmp(plain.basis.data(), c.basis.data(), c.basis.size() * sizeof(Mat4)), 0);
  }
}

TEST(Determinism, IdenticalSequencesAreBitIdentical) {
  Rng g(907);
  const Scene sc = chain_scene(g, kFrames, true);
  Options opt;
  opt.restarts = 2;
  opt.seed = 99;
  const SequenceResult a = pinvik::solve_sequence(sc.skel, sc.basis0, sc.targets, sc.positions, sc.rotations, opt);
  const SequenceResult b = pinvik::solve_sequence(sc.skel, sc.basis0, sc.targets, sc.positions, sc.rotations, opt);
  ASSERT_EQ(a.basis.size(), b.basis.size());
  EXPECT_EQ(std::memcmp(a.basis.data(), b.basis.data(), a.basis.size() * sizeof(Mat4)), 0);
  EXPECT_EQ(a.residuals, b.residuals);
  EXPECT_EQ(a.iterations, b.iterations);
}

// An animated spine under IK arms, and squash on the arms: the bones no target moves take each frame's
// pose, the moved ones its location and scale with their rotation solved from the previous frame's,
// exactly as solve() frame by frame on such a start.
TEST(Sequence, PosesMoveStillBonesAndScaleMovedOnesFrameByFrame) {
  Rng g(908);
  Scene sc = tree_limbs_scene(g, kFrames);
  const int n = sc.skel.bone_count(), k = static_cast<int>(sc.targets.size());
  std::vector<char> moved(n, 0);
  for (const Target& t : sc.targets)
    for (int b = 0; b < n; ++b) moved[b] = moved[b] || chain_members(sc.skel, t)[b];
  Mat4List poses;
  for (int f = 0; f < kFrames; ++f)
    for (int b = 0; b < n; ++b) {
      Mat4 m = affine(joint_rotation(moved[b] ? Vec3(1, 2, 3)  // a moved bone's rotation is not used
                                              : Vec3(0.1 * std::sin(0.4 * f + b), 0.05 * f / kFrames, 0.0)),
                      Vec3(0, 0.01 * f, 0));
      if (moved[b]) m.topLeftCorner<3, 3>() *= Vec3(1.0, 1.0 + 0.2 * std::sin(0.5 * f), 1.0).asDiagonal();
      poses.push_back(m);
    }
  sc.positions.clear();  // goals the chains can reach on the moving spine with the squashed arms
  for (int f = 0; f < kFrames; ++f) {
    Mat4List basis(poses.begin() + f * n, poses.begin() + (f + 1) * n);
    for (int b = 0; b < n; ++b)
      if (moved[b])
        basis[b].topLeftCorner<3, 3>() = joint_rotation(Vec3(0.5 * std::sin(0.3 * f + b), 0.2, 0.3)) *
                                         pinvik::split_basis(basis[b]).scale.asDiagonal();
    const Mat4List pose = reference_fk(sc.skel, basis);
    for (const Target& t : sc.targets) sc.positions.push_back(effector_point(sc.skel, pose, t));
  }
  const Options opt = options_for(Method::Dls);
  const SequenceResult seq = pinvik::solve_sequence(sc.skel, sc.basis0, sc.targets, sc.positions, {}, opt, poses);
  Mat4List previous = sc.basis0;
  int converged = 0;
  for (int f = 0; f < kFrames; ++f) {
    Mat4List basis(n);
    for (int b = 0; b < n; ++b) {
      const Mat4& pose = poses[f * n + b];
      basis[b] = !moved[b] ? pose
                 : pinvik::replace_rotation(pose, pinvik::split_basis(pose),
                                            pinvik::split_basis(previous[b]).rotation.toRotationMatrix(), 1.0);
    }
    std::vector<Target> targets = sc.targets;
    for (int t = 0; t < k; ++t) targets[t].position = sc.positions[f * k + t];
    const Result r = pinvik::solve(sc.skel, basis, targets, opt);
    for (int b = 0; b < n; ++b) {
      const Mat4& got = seq.basis[f * n + b];
      const Mat4& pose = poses[f * n + b];
      EXPECT_TRUE(same_bits(got, r.basis[b])) << "frame " << f << " bone " << b;
      if (!moved[b]) {
        EXPECT_TRUE(same_bits(got, pose)) << "frame " << f << " bone " << b;
      }
      EXPECT_EQ(Vec3(got.block<3, 1>(0, 3)), Vec3(pose.block<3, 1>(0, 3))) << "frame " << f << " bone " << b;
      EXPECT_NEAR((pinvik::split_basis(got).scale - pinvik::split_basis(pose).scale).norm(), 0.0, 1e-12)
          << "frame " << f << " bone " << b;
    }
    for (int t = 0; t < k; ++t) EXPECT_EQ(seq.residuals[f * k + t], r.residuals[t]) << "frame " << f;
    converged += r.converged;
    previous = r.basis;
  }
  EXPECT_GT(converged, kFrames / 2);  // the chains reach their goals on the moving spine
}

TEST(Sequence, BadPosesAreNamed) {
  Rng g(909);
  const Scene sc = tree_limbs_scene(g, 3);
  const int n = sc.skel.bone_count();
  const auto message = [&](const Mat4List& poses) {
    try {
      pinvik::solve_sequence(sc.skel, sc.basis0, sc.targets, sc.positions, {}, Options{}, poses);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(Mat4List(2 * n, Mat4::Identity())).find("poses must be empty or hold frames x bones"),
            std::string::npos);
  Mat4List poses(3 * n, Mat4::Identity());
  poses[2 * n + 4](0, 3) = std::nan("");
  EXPECT_NE(message(poses).find("poses[2]"), std::string::npos) << message(poses);
}

namespace {

// Every field of two sequence results, bit for bit (bases from `rows` when given).
void expect_same_results(const SequenceResult& a, const SequenceResult& b, const std::string& label) {
  ASSERT_EQ(a.basis.size(), b.basis.size()) << label;
  for (size_t i = 0; i < a.basis.size(); ++i) EXPECT_TRUE(same_bits(a.basis[i], b.basis[i])) << label << " basis " << i;
  EXPECT_EQ(a.residuals, b.residuals) << label;
  EXPECT_EQ(a.rotation_residuals, b.rotation_residuals) << label;
  EXPECT_EQ(a.target_converged, b.target_converged) << label;
  EXPECT_EQ(a.iterations, b.iterations) << label;
  EXPECT_EQ(a.converged, b.converged) << label;
  EXPECT_EQ(a.turns, b.turns) << label;
}

}  // namespace

// Independent groups solved side by side (one lane per group, Options::threads) give one thread's
// bits: bases (also written as rows), residuals, iterations and tracked turns, across pieces (one of
// them empty), with poses, with poses on some pieces only (the bones no target moves keep the last
// pose given), and with a goal out of reach (its restarts and set-aside solve in its own lane).
TEST(Sequence, GroupsSideBySideGiveOneThreadsBits) {
  Rng g(917);
  Scene sc = tree_limbs_scene(g, kFrames);
  const int n = sc.skel.bone_count(), k = static_cast<int>(sc.targets.size());
  for (int f = 8; f < 14; ++f) sc.positions[f * k + 1] += Vec3(5.0, 0.0, 0.0);  // hand.R out of reach
  Mat4List poses;
  for (int f = 0; f < kFrames; ++f)
    for (int b = 0; b < n; ++b) poses.push_back(affine(joint_rotation(Vec3(0.02 * f, 0.01 * b, 0.0)), Vec3(0, 0.01 * f, 0)));
  std::vector<int> bones, anchors;
  for (int b = 1; b < n; ++b) bones.push_back(b), anchors.push_back(sc.skel.parent(b));
  for (int mode : {0, 1, 2}) {  // no poses, poses on every piece, poses on every other piece
    std::vector<SequenceResult> runs;
    for (int threads : {1, 0, 3}) {
      Options opt = options_for(Method::Dls);
      opt.threads = threads;
      pinvik::SequenceSolver solver(sc.skel, sc.basis0, sc.targets, opt);
      solver.track_turns(bones, anchors);
      SequenceResult all;
      int piece = 0;
      for (const auto& [a, b] : {std::pair<int, int>{0, 5}, {5, 5}, {5, 11}, {11, kFrames}}) {
        const bool posed = mode == 1 || (mode == 2 && piece++ % 2 == 0);
        std::vector<double> rows(static_cast<size_t>(b - a) * n * 16, std::nan(""));
        const bool into_rows = a == 5 && b == 11;
        const SequenceResult part = solver.solve(
            {sc.positions.begin() + a * k, sc.positions.begin() + b * k}, {},
            posed ? Mat4List(poses.begin() + a * n, poses.begin() + b * n) : Mat4List{}, into_rows ? rows.data() : nullptr);
        for (int i = 0; i < (b - a) * n; ++i)
          all.basis.push_back(into_rows ? Mat4(Eigen::Map<const pinvik::RowMat4>(rows.data() + 16 * i)) : part.basis[i]);
        for (auto [to, from] : {std::pair{&all.residuals, &part.residuals}, {&all.rotation_residuals, &part.rotation_residuals},
                                {&all.turns, &part.turns}})
          to->insert(to->end(), from->begin(), from->end());
        all.target_converged.insert(all.target_converged.end(), part.target_converged.begin(), part.target_converged.end());
        all.iterations.insert(all.iterations.end(), part.iterations.begin(), part.iterations.end());
        all.converged.insert(all.converged.end(), part.converged.begin(), part.converged.end());
        EXPECT_EQ(solver.frames_done(), b);
      }
      runs.push_back(all);
    }
    EXPECT_FALSE(runs[0].converged[10]) << "hand.R out of reach";
    for (size_t r = 1; r < runs.size(); ++r)
      expect_same_results(runs[r], runs[0], "poses mode " + std::to_string(mode) + ", run " + std::to_string(r));
  }
}

// A pose one group's chain cannot be differentiated on is refused before its piece whatever the threads
// (lanes of groups or blocks of frames): the same error, naming the caller's target, frames_done the
// frames before the piece, and the solver goes on with a good piece.
TEST(Sequence, APoseOneGroupCannotTakeIsRefusedAlikeOnEveryThreadCount) {
  Tree tree = humanoid_tree();
  const int n = tree.skel.bone_count();
  const int hand = tree.effectors[0], upper_arm = tree.skel.parent(tree.skel.parent(hand));
  pinvik::Inheritance aligned;
  aligned.scale = pinvik::InheritScale::Aligned;
  tree.skel.set_inheritance(hand, aligned);
  const Mat4List basis0 = identity_basis(n);
  const Mat4List rest_pose = reference_fk(tree.skel, basis0);
  std::vector<Target> targets;
  for (int e : tree.effectors) {
    Target t;
    t.bone = e;
    t.chain = 2;
    t.position = tail_of(rest_pose[e], tree.skel.length(e));
    targets.push_back(t);
  }
  const int k = static_cast<int>(targets.size());
  Mat4List poses;
  std::vector<Vec3> goals;
  for (int f = 0; f < 6; ++f) {
    poses.insert(poses.end(), basis0.begin(), basis0.end());
    if (f == 4) poses[f * n + upper_arm] = trs(Vec3::Zero(), Mat3::Identity(), Vec3(1.0, 2.0, 0.5));
    for (const Target& t : targets) goals.push_back(t.position);
  }
  std::vector<std::string> errors;
  for (const auto& [threads, warm] : {std::pair{1, true}, {2, true}, {1, false}, {2, false}}) {
    Options opt;
    opt.threads = threads;
    opt.warm_start = warm;  // without: blocks of frames, one of which throws
    pinvik::SequenceSolver solver(tree.skel, basis0, targets, opt);
    EXPECT_EQ(solver.solve({goals.begin(), goals.begin() + 2 * k}, {}, {poses.begin(), poses.begin() + 2 * n}).frames, 2);
    try {
      solver.solve({goals.begin() + 2 * k, goals.end()}, {}, {poses.begin() + 2 * n, poses.end()});
      ADD_FAILURE() << "threads " << threads << ": accepted a non-uniform frame above an ALIGNED bone";
    } catch (const std::invalid_argument& e) {
      errors.push_back(e.what());
    }
    EXPECT_EQ(solver.frames_done(), 2) << "threads " << threads;
    EXPECT_EQ(solver.solve({goals.begin(), goals.begin() + k}, {}, {basis0.begin(), basis0.end()}).frames, 1);
  }
  ASSERT_EQ(errors.size(), 4u);
  for (size_t i = 1; i < errors.size(); ++i) EXPECT_EQ(errors[i], errors[0]);
  EXPECT_NE(errors[0].find("poses[2]: bone " + std::to_string(tree.skel.parent(hand)) + " turns in a non-uniformly scaled frame above "
                           "bones of targets[0]"), std::string::npos) << errors[0];
}

// Options::warm_start = false: every frame starts from its own pose (poses[f], else basis0), as
// Blender's IK starts from the keyed pose, so it is solve() of that frame alone, bit for bit: on one
// thread, and in blocks of frames side by side (2 and 3 of them, a one-frame piece leaving blocks
// empty), across pieces with and without poses, on four limbs and on a redundant chain (six bones for
// a point and a half), whose warm-started frames differ.
TEST(Sequence, FramesFromTheirOwnPoseAreSolveOfEachFrameAlone) {
  Rng g(931);
  std::vector<double> one_thread_turns;
  for (const bool limbs : {true, false}) {
    Scene sc = limbs ? tree_limbs_scene(g, kFrames) : chain_scene(g, kFrames, false);
    const int n = sc.skel.bone_count(), k = static_cast<int>(sc.targets.size());
    Mat4List poses;
    for (int f = 0; f < kFrames; ++f)
      for (int b = 0; b < n; ++b)
        poses.push_back(affine(joint_rotation(Vec3(0.03 * f, 0.02 * b, 0.1)), Vec3(0, 0.01 * f, 0)));
    for (int threads : {1, 2, 3}) {
      Options opt = options_for(Method::Dls);
      opt.threads = threads;
      opt.warm_start = false;
      pinvik::SequenceSolver solver(sc.skel, sc.basis0, sc.targets, opt);
      std::vector<int> bones, anchors;
      for (int b = 1; b < n; ++b) bones.push_back(b), anchors.push_back(sc.skel.parent(b));
      solver.track_turns(bones, anchors);
      Options warm = opt;
      warm.warm_start = true;
      pinvik::SequenceSolver warm_solver(sc.skel, sc.basis0, sc.targets, warm);
      int piece = 0, differs = 0;
      std::vector<double> turns;
      for (const auto& [a, b] : {std::pair<int, int>{0, 6}, {6, 13}, {13, 14}, {14, kFrames}}) {
        const bool posed = piece++ == 1;
        const Mat4List given = posed ? Mat4List(poses.begin() + a * n, poses.begin() + b * n) : Mat4List{};
        const std::vector<Vec3> goals(sc.positions.begin() + a * k, sc.positions.begin() + b * k);
        std::vector<double> rows(static_cast<size_t>(b - a) * n * 16, std::nan(""));
        const bool into_rows = piece == 4;  // the last piece as the bake takes it
        SequenceResult part = solver.solve(goals, {}, given, into_rows ? rows.data() : nullptr);
        if (into_rows)
          for (int i = 0; i < (b - a) * n; ++i) part.basis.push_back(Mat4(Eigen::Map<const pinvik::RowMat4>(rows.data() + 16 * i)));
        turns.insert(turns.end(), part.turns.begin(), part.turns.end());
        const SequenceResult warm_part = warm_solver.solve(goals, {}, given);
        for (int f = a; f < b; ++f) {
          const Mat4List start = posed ? Mat4List(poses.begin() + f * n, poses.begin() + (f + 1) * n) : sc.basis0;
          const Result ref = pinvik::solve(sc.skel, start, goals_of(sc, f), opt);
          const std::string at = (limbs ? "limbs" : "chain") + std::string(", threads ") + std::to_string(threads) +
                                 ", frame " + std::to_string(f);
          for (int bone = 0; bone < n; ++bone) {
            EXPECT_TRUE(same_bits(part.basis[(f - a) * n + bone], ref.basis[bone])) << at << " bone " << bone;
            differs += !same_bits(warm_part.basis[(f - a) * n + bone], ref.basis[bone]);
          }
          for (int t = 0; t < k; ++t) EXPECT_EQ(part.residuals[(f - a) * k + t], ref.residuals[t]) << at;
          EXPECT_EQ(part.iterations[f - a], ref.iterations) << at;
          EXPECT_EQ(part.converged[f - a] != 0, ref.converged) << at;
        }
      }
      EXPECT_GT(differs, 0) << "the warm start changes nothing here: no test of the option";
      // The turns are those of the bases returned (one thread's: FK of the results by the meter).
      if (threads == 1) one_thread_turns = turns;
      else EXPECT_EQ(turns, one_thread_turns) << "threads " << threads;
      EXPECT_GT(*std::max_element(turns.begin(), turns.end()), 0.0);
    }
  }
}

// Without warm starts a piece without poses starts every frame from basis0, so basis0 is checked there
// too, also after pieces with poses (solve() of such a frame refuses it alike).
TEST(Sequence, FromTheirOwnPoseAnOverflowingBasis0IsRefusedWhereItStartsAFrame) {
  const Skeleton deep = straight_chain(std::vector<double>(40, 1.0));
  const Mat4List big(40, affine(1e12 * Mat3::Identity(), Vec3::Zero()));
  Target tip;
  tip.bone = 39;
  tip.position = Vec3(0.0, 30.0, 0.0);
  for (const bool warm : {true, false}) {
    Options opt;
    opt.warm_start = warm;
    pinvik::SequenceSolver solver(deep, big, {tip}, opt);
    solver.solve({tip.position}, {}, identity_basis(40));  // the first frame from a pose in range
    if (warm) {
      EXPECT_NO_THROW(solver.solve({tip.position}, {}, {})) << "goes on from the last frame, never from basis0";
      continue;
    }
    try {
      solver.solve({tip.position}, {}, {});
      ADD_FAILURE() << "a frame started from an overflowing basis0";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find("basis0"), std::string::npos) << e.what();
    }
  }
}
