// TRAC-IK-style benchmark: a 7-DOF Franka-Panda-like hinge chain with joint limits, solved by pinvik
// (pinv, dls, lm; with and without restarts) and by orocos KDL (ChainIkSolverPos_NR_JL, ChainIkSolverPos_LMA).
//
// Protocol: N joint vectors uniform inside the limits (std::mt19937_64, fixed seed); FK gives a 6D goal
// (tip position + rotation); every solver starts from the mid-limit seed; a solve counts as solved when the
// returned joints put the tip within 1e-5 (m) and 1e-5 rad of the goal and every joint lies inside its
// limits (checked here from the returned joint values, not taken from the solver).
//
// usage: bench_chain_vs_kdl [N=10000] [max_iterations=100] [kdl_N=N]
//   max_iterations applies to pinvik (per start, also per restart); KDL keeps NR_JL 100 / LMA 500.
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include <kdl/chain.hpp>
#include <kdl/chainfksolverpos_recursive.hpp>
#include <kdl/chainiksolverpos_lma.hpp>
#include <kdl/chainiksolverpos_nr_jl.hpp>
#include <kdl/chainiksolvervel_pinv.hpp>
#include <kdl/frames.hpp>
#include <kdl/jntarray.hpp>

#include "pinvik/fk.hpp"
#include "pinvik/rotation.hpp"
#include "pinvik/skeleton.hpp"
#include "pinvik/solver.hpp"
#include "pinvik/target.hpp"
#include "bench_common.hpp"

using pinvik::Mat3;
using pinvik::Mat4;
using pinvik::Mat4List;
using pinvik::Vec3;
using bench::Clock;

namespace {

constexpr int kJoints = 7;
constexpr double kPosTol = 1e-5;     // m
constexpr double kRotTol = 1e-5;     // rad
constexpr double kLimitSlack = 1e-9; // rad: quaternion round trip of a value clamped onto a bound
constexpr double kFkAgree = 1e-9;

[[noreturn]] void die(const std::string& msg) { bench::die("bench_chain_vs_kdl", msg); }

// --- geometry -----------------------------------------------------------------------------------------
// Franka Panda, modified (Craig) DH: T_i = RotX(alpha_i) TransX(a_i) RotZ(q_i) TransZ(d_i); flange d = 0.107.
struct Dh {
  double a, d, alpha;
};
const Dh kPanda[kJoints] = {{0, 0.333, 0},          {0, 0, -M_PI / 2},      {0, 0.316, M_PI / 2},
                            {0.0825, 0, M_PI / 2},  {-0.0825, 0.384, -M_PI / 2}, {0, 0, M_PI / 2},
                            {0.088, 0, M_PI / 2}};
constexpr double kFlangeD = 0.107;
const double kPandaLo[kJoints] = {-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973};
const double kPandaHi[kJoints] = {2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973};

Mat4 rot_x(double a) {
  Mat4 T = Mat4::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(a, Vec3::UnitX()).toRotationMatrix();
  return T;
}
Mat4 trans(double x, double y, double z) {
  Mat4 T = Mat4::Identity();
  T.block<3, 1>(0, 3) = Vec3(x, y, z);
  return T;
}

KDL::Frame to_kdl(const Mat4& T) {
  KDL::Rotation R(T(0, 0), T(0, 1), T(0, 2), T(1, 0), T(1, 1), T(1, 2), T(2, 0), T(2, 1), T(2, 2));
  return KDL::Frame(R, KDL::Vector(T(0, 3), T(1, 3), T(2, 3)));
}
Mat4 from_kdl(const KDL::Frame& F) {
  Mat4 T = Mat4::Identity();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) T(i, j) = F.M(i, j);
    T(i, 3) = F.p(i);
  }
  return T;
}

double rot_angle(const Mat3& A, const Mat3& B) { return pinvik::so3_log(A * B.transpose()).norm(); }

struct Model {
  double lo[kJoints], hi[kJoints], mid[kJoints];
  KDL::Chain chain;
  pinvik::Skeleton* skel = nullptr;  // owned by main
  int tip_bone = kJoints;            // the locked tip bone
  Mat3 rot_offset;                   // R_pinvik_effector = R_kdl_tip * rot_offset
};

// Joint frames at q = 0 (origin on the joint axis, z = axis) and the tip frame, in the base frame.
void panda_frames(std::vector<Mat4>& G, Mat4& tip) {
  G.resize(kJoints);
  Mat4 F = Mat4::Identity();  // frame i after TransZ(d_i)
  for (int i = 0; i < kJoints; ++i) {
    G[i] = F * rot_x(kPanda[i].alpha) * trans(kPanda[i].a, 0, 0);
    F = G[i] * trans(0, 0, kPanda[i].d);
  }
  tip = F * trans(0, 0, kFlangeD);
}

KDL::Chain build_kdl(const std::vector<Mat4>& G, const Mat4& tip) {
  KDL::Chain c;
  c.addSegment(KDL::Segment("base", KDL::Joint("base_fixed", KDL::Joint::None), to_kdl(G[0])));
  for (int i = 0; i < kJoints; ++i) {
    const Mat4 next = i + 1 < kJoints ? G[i + 1] : tip;
    const Mat4 f_tip = G[i].inverse() * next;
    const std::string n = "joint" + std::to_string(i + 1);
    c.addSegment(KDL::Segment("link" + std::to_string(i + 1), KDL::Joint(n, KDL::Joint::RotZ), to_kdl(f_tip)));
  }
  return c;
}

// One bone per joint: head at the joint, local X = the joint axis (so hinge angle x == KDL q, same sign),
// local Y = the part of (next joint - this joint) perpendicular to the axis, length = its norm (0 when the
// next joint lies on the axis; Y is then any perpendicular). The tip lies on joint 7's axis, which a bone
// rotating about its own X cannot reach with its tail, so an 8th bone with all axes locked runs from
// joint 7 to the tip: its tail is the KDL tip point, its pose rotation a constant offset from the KDL tip's.
// A bone's rest matrix from its X and Y axes (unit, orthogonal) and its head.
Mat4 frame(const Vec3& x, const Vec3& y, const Vec3& head) {
  Mat4 R = Mat4::Identity();
  R.block<3, 1>(0, 0) = x;
  R.block<3, 1>(0, 1) = y;
  R.block<3, 1>(0, 2) = x.cross(y);
  R.block<3, 1>(0, 3) = head;
  return R;
}

pinvik::Skeleton build_skeleton(const std::vector<Mat4>& G, const Mat4& tip, const Model& m) {
  std::vector<int> parents;
  Mat4List rest;
  std::vector<double> lengths;
  Vec3 prev_y = Vec3::UnitX();
  for (int i = 0; i < kJoints; ++i) {
    const Vec3 p = G[i].block<3, 1>(0, 3);
    const Vec3 x = G[i].block<3, 1>(0, 2).normalized();
    const Vec3 next = (i + 1 < kJoints ? G[i + 1] : tip).block<3, 1>(0, 3);
    Vec3 perp = (next - p) - x * x.dot(next - p);
    double len = perp.norm();
    Vec3 y;
    if (len > 1e-9) {
      y = perp / len;
    } else {
      len = 0.0;
      y = prev_y - x * x.dot(prev_y);
      if (y.norm() < 1e-6) y = x.unitOrthogonal();
      y.normalize();
    }
    parents.push_back(i - 1);
    rest.push_back(frame(x, y, p));
    lengths.push_back(len);
    prev_y = y;
  }
  {  // the locked tip bone
    const Vec3 p = G[kJoints - 1].block<3, 1>(0, 3);
    const Vec3 d = tip.block<3, 1>(0, 3) - p;
    const Vec3 y = d.normalized();
    Vec3 x = prev_y - y * y.dot(prev_y);
    if (x.norm() < 1e-6) x = y.unitOrthogonal();
    x.normalize();
    parents.push_back(kJoints - 1);
    rest.push_back(frame(x, y, p));
    lengths.push_back(d.norm());
  }
  pinvik::Skeleton s(parents, rest, lengths);
  for (int i = 0; i < kJoints; ++i) {
    pinvik::JointSettings js;
    js.lock = {{false, true, true}};
    js.use_limit = {{true, false, false}};
    js.min = Vec3(m.lo[i], 0, 0);
    js.max = Vec3(m.hi[i], 0, 0);
    s.set_ik(i, js);
  }
  pinvik::JointSettings locked;
  locked.lock = {{true, true, true}};
  s.set_ik(kJoints, locked);
  return s;
}

Mat4List basis_from_q(const double* q) {
  Mat4List b(kJoints + 1, Mat4::Identity());
  for (int i = 0; i < kJoints; ++i) b[i] = rot_x(q[i]);
  return b;
}

struct Pose {
  Vec3 p;
  Mat3 R;
};

KDL::Frame to_kdl(const Pose& pose) {
  Mat4 T = Mat4::Identity();
  T.topLeftCorner<3, 3>() = pose.R;
  T.block<3, 1>(0, 3) = pose.p;
  return to_kdl(T);
}

Pose kdl_fk(KDL::ChainFkSolverPos_recursive& fk, const double* q) {
  KDL::JntArray jq(kJoints);
  for (int i = 0; i < kJoints; ++i) jq(i) = q[i];
  KDL::Frame F;
  if (fk.JntToCart(jq, F) < 0) die("KDL FK failed");
  const Mat4 T = from_kdl(F);
  return {T.block<3, 1>(0, 3), T.topLeftCorner<3, 3>()};
}

Pose pinvik_fk(const Model& m, const Mat4List& basis) {
  const Mat4List pose = pinvik::forward_kinematics(*m.skel, basis);
  const Mat4& P = pose[m.tip_bone];
  return {P.block<3, 1>(0, 3) + P.block<3, 1>(0, 1) * m.skel->length(m.tip_bone), P.topLeftCorner<3, 3>()};
}

// --- KDL solvers with iteration counting ----------------------------------------------------------------
struct CountingVelPinv : KDL::ChainIkSolverVel_pinv {
  using KDL::ChainIkSolverVel_pinv::ChainIkSolverVel_pinv;
  using KDL::ChainIkSolverVel_pinv::CartToJnt;
  long calls = 0;
  int CartToJnt(const KDL::JntArray& q, const KDL::Twist& v, KDL::JntArray& qdot) override {
    ++calls;
    return KDL::ChainIkSolverVel_pinv::CartToJnt(q, v, qdot);
  }
};

// --- statistics -------------------------------------------------------------------------------------------
struct Row {
  std::string name;
  int n = 0;
  int solved = 0, reported = 0, out_of_limits = 0, off_tolerance = 0;
  double iter_sum = 0;
  bool has_iter = true;
  std::vector<double> us;
  // failure analysis (pinvik rows without restarts): stalled before max_iterations vs ran out
  int stalled = 0, ran_out = 0, at_pi = 0;
  std::vector<double> fail_pos;
};

double percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const size_t k = static_cast<size_t>(std::ceil(q * v.size()));
  return v[std::min(v.size() - 1, k == 0 ? 0 : k - 1)];
}

// Scores one solve: `q` are the returned joint values (limits), `got` the tip pose they give (tolerances).
void score(Row& row, const Model& m, const double* q, const Pose& got, const Pose& goal, bool reported) {
  bool inside = true;
  for (int i = 0; i < kJoints; ++i)
    if (!(q[i] >= m.lo[i] - kLimitSlack && q[i] <= m.hi[i] + kLimitSlack)) inside = false;
  const double ep = (got.p - goal.p).norm();
  const double er = rot_angle(goal.R, got.R);
  const bool tol = ep <= kPosTol && er <= kRotTol;
  row.reported += reported;
  if (!inside) ++row.out_of_limits;
  if (!tol) ++row.off_tolerance;
  if (inside && tol) ++row.solved;
  else row.fail_pos.push_back(ep);
}

void print_header() {
  std::printf("%-28s %6s %8s %9s %8s %8s %9s %9s %9s %9s\n", "solver", "N", "solved%", "reported%", "lim_fail",
              "tol_fail", "median_us", "p99_us", "mean_us", "mean_iter");
}

void print_row(const Row& r) {
  double mean = 0;
  for (double t : r.us) mean += t;
  mean /= std::max<size_t>(1, r.us.size());
  char iter[32];
  if (r.has_iter) std::snprintf(iter, sizeof iter, "%9.2f", r.iter_sum / std::max(1, r.n));
  else std::snprintf(iter, sizeof iter, "%9s", "n/a");
  std::printf("%-28s %6d %8.2f %9.2f %8d %8d %9.1f %9.1f %9.1f %s\n", r.name.c_str(), r.n, 100.0 * r.solved / r.n,
              100.0 * r.reported / r.n, r.out_of_limits, r.off_tolerance, percentile(r.us, 0.5), percentile(r.us, 0.99),
              mean, iter);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  if (bench::help_asked(argc, argv, "[N=10000] [max_iterations=100] [kdl_N=N]")) return 0;
  const char* me = "bench_chain_vs_kdl";
  const int N = bench::positive_arg(argc, argv, 1, 10000, me, "N");
  const int max_iter = bench::positive_arg(argc, argv, 2, 100, me, "max_iterations");
  const int kdl_n = std::min(N, bench::positive_arg(argc, argv, 3, N, me, "kdl_N"));

  const auto t_start = Clock::now();
  Model m;
  bool clamped = false;
  for (int i = 0; i < kJoints; ++i) {
    m.lo[i] = std::max(kPandaLo[i], -M_PI);
    m.hi[i] = std::min(kPandaHi[i], M_PI);
    clamped |= m.lo[i] != kPandaLo[i] || m.hi[i] != kPandaHi[i];
    m.mid[i] = 0.5 * (m.lo[i] + m.hi[i]);
  }
  std::vector<Mat4> G;
  Mat4 tip;
  panda_frames(G, tip);
  m.chain = build_kdl(G, tip);
  pinvik::Skeleton skel = build_skeleton(G, tip, m);
  m.skel = &skel;

  KDL::ChainFkSolverPos_recursive fk(m.chain);
  if (static_cast<int>(m.chain.getNrOfJoints()) != kJoints) die("KDL chain has the wrong joint count");

  // Constant rotation offset between the KDL tip frame and the pinvik effector bone, at q = 0.
  {
    const double zero[kJoints] = {0, 0, 0, 0, 0, 0, 0};
    const Pose a = kdl_fk(fk, zero), b = pinvik_fk(m, basis_from_q(zero));
    m.rot_offset = a.R.transpose() * b.R;
  }

  std::mt19937_64 rng(20240607);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  auto sample = [&](double* q) {
    for (int i = 0; i < kJoints; ++i) q[i] = m.lo[i] + (m.hi[i] - m.lo[i]) * u01(rng);
  };

  // --- FK agreement -------------------------------------------------------------------------------------
  double worst_p = 0, worst_r = 0;
  for (int s = 0; s < 2000; ++s) {
    double q[kJoints];
    if (s == 0) std::fill(q, q + kJoints, 0.0);
    else if (s < 50) for (int i = 0; i < kJoints; ++i) q[i] = (s % 2 ? m.lo[i] : m.hi[i]);  // bounds
    else for (int i = 0; i < kJoints; ++i) q[i] = -M_PI + 2 * M_PI * u01(rng);
    const Pose a = kdl_fk(fk, q), b = pinvik_fk(m, basis_from_q(q));
    worst_p = std::max(worst_p, (a.p - b.p).norm());
    worst_r = std::max(worst_r, rot_angle(a.R * m.rot_offset, b.R));
  }
  if (!(worst_p <= kFkAgree && worst_r <= kFkAgree))
    die("pinvik and KDL FK disagree: position " + std::to_string(worst_p) + ", rotation " + std::to_string(worst_r));

  std::printf("7-DOF Franka-Panda-like chain (modified DH, flange 0.107 m), TRAC-IK protocol\n");
  std::printf("  KDL chain: 1 fixed base segment + 7 RotZ segments; pinvik: 7 hinge bones (X axis = joint axis,\n"
              "  Y, Z locked; x == KDL q, same sign) + 1 fully locked tip bone (joint 7 -> tip, 0.107 m).\n");
  std::printf("  FK agreement on 2000 joint vectors: max |dp| = %.2e m, max rot = %.2e rad (tol %.0e)\n", worst_p,
              worst_r, kFkAgree);
  std::printf("  joint limits used by both solvers (rad):");
  for (int i = 0; i < kJoints; ++i) std::printf(" [%.4f,%.4f]", m.lo[i], m.hi[i]);
  std::printf("\n");
  if (clamped)
    std::printf("  NOTE: joint 6 upper limit 3.7525 > pi was clamped to pi for BOTH solvers (pinvik limits must\n"
                "        lie in [-pi, pi]); goals are sampled inside the clamped limits.\n");

  // --- goals ----------------------------------------------------------------------------------------------
  std::vector<std::array<double, kJoints>> qs(N);
  std::vector<Pose> goals(N);
  for (int s = 0; s < N; ++s) {
    sample(qs[s].data());
    goals[s] = kdl_fk(fk, qs[s].data());
  }
  const Mat4List seed_basis = basis_from_q(m.mid);
  KDL::JntArray seed(kJoints), qmin(kJoints), qmax(kJoints);
  for (int i = 0; i < kJoints; ++i) seed(i) = m.mid[i], qmin(i) = m.lo[i], qmax(i) = m.hi[i];

  std::printf("  N = %d goals (mt19937_64 seed 20240607), seed = mid-limit; success = |dp| <= %.0e m and\n"
              "  rot <= %.0e rad and every joint within its limits (+%.0e rad slack), checked here from the returned\n"
              "  joints. pinvik: tolerance = rotation_tolerance = 1e-5, max_iterations = %d, other options default;\n"
              "  timing per solve() call includes building its Problem. KDL: solvers built once, time = CartToJnt.\n",
              N, kPosTol, kRotTol, kLimitSlack, max_iter);
  std::printf("  reported%% = the solver's own success flag (pinvik converged / KDL return >= 0).\n\n");
  print_header();

  // --- pinvik -----------------------------------------------------------------------------------------------
  auto run_pinvik = [&](const Model& mm, const char* meth, int restarts, const std::string& name) {
    pinvik::Options opt;
    opt.method = pinvik::parse_method(meth);
    opt.tolerance = kPosTol;
    opt.rotation_tolerance = kRotTol;
    opt.max_iterations = max_iter;
    if (restarts >= 0) opt.restarts = restarts, opt.seed = 12345;  // < 0: the defaults, as a user gets them
    Row row;
    row.name = name;
    row.n = N;
    row.us.reserve(N);
    std::vector<pinvik::Target> targets(1);
    targets[0].bone = mm.tip_bone;
    targets[0].use_rotation = true;
    for (int s = 0; s < N; ++s) {
      targets[0].position = goals[s].p;
      targets[0].rotation = goals[s].R * mm.rot_offset;
      const auto t0 = Clock::now();
      const pinvik::Result r = pinvik::solve(*mm.skel, seed_basis, targets, opt);
      const auto t1 = Clock::now();
      row.us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
      row.iter_sum += r.iterations;
      double q[kJoints];
      for (int i = 0; i < kJoints; ++i) q[i] = pinvik::swing_twist_angles(pinvik::split_basis(r.basis[i]).rotation).x();
      const Pose got = pinvik_fk(mm, r.basis);
      const int before = row.solved;
      score(row, mm, q, got, {goals[s].p, goals[s].R * mm.rot_offset}, r.converged);
      if (row.solved == before) {
        (r.iterations >= max_iter ? row.ran_out : row.stalled)++;
        bool cap = false;
        for (int i = 0; i < kJoints; ++i)
          cap |= (mm.hi[i] >= M_PI && q[i] > M_PI - 1e-6) || (mm.lo[i] <= -M_PI && q[i] < -M_PI + 1e-6);
        row.at_pi += cap;
      }
    }
    print_row(row);
    return row;
  };
  std::vector<Row> pinvik_rows;
  const char* methods[] = {"pinv", "dls", "lm"};
  for (int restarts : {0, -1})
    for (const char* meth : methods)
      pinvik_rows.push_back(run_pinvik(m, meth, restarts, std::string("pinvik ") + meth +
                                                              (restarts ? " (defaults)" : " restarts=0")));

  // --- KDL -------------------------------------------------------------------------------------------------
  {
    CountingVelPinv vel(m.chain);
    KDL::ChainFkSolverPos_recursive fk2(m.chain);
    KDL::ChainIkSolverPos_NR_JL nrjl(m.chain, qmin, qmax, fk2, vel, 100, 1e-5);
    Row row;
    row.name = "KDL NR_JL (pinv, 100, 1e-5)";
    row.n = kdl_n;
    KDL::JntArray out(kJoints);
    for (int s = 0; s < kdl_n; ++s) {
      const KDL::Frame goal = to_kdl(goals[s]);
      const long c0 = vel.calls;
      const auto t0 = Clock::now();
      const int rc = nrjl.CartToJnt(seed, goal, out);
      const auto t1 = Clock::now();
      row.us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
      row.iter_sum += static_cast<double>(vel.calls - c0);
      double q[kJoints];
      for (int i = 0; i < kJoints; ++i) q[i] = out(i);
      score(row, m, q, kdl_fk(fk, q), goals[s], rc >= 0);
    }
    print_row(row);
  }
  auto run_lma = [&](const char* name, const Eigen::Matrix<double, 6, 1>* L) {
    KDL::ChainIkSolverPos_LMA lma = L ? KDL::ChainIkSolverPos_LMA(m.chain, *L, 1e-5, 500)
                                      : KDL::ChainIkSolverPos_LMA(m.chain, 1e-5, 500);
    Row row;
    row.name = name;
    row.n = kdl_n;
    KDL::JntArray out(kJoints);
    for (int s = 0; s < kdl_n; ++s) {
      const KDL::Frame goal = to_kdl(goals[s]);
      const auto t0 = Clock::now();
      const int rc = lma.CartToJnt(seed, goal, out);
      const auto t1 = Clock::now();
      row.us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
      row.iter_sum += lma.lastNrOfIter;
      double q[kJoints];
      for (int i = 0; i < kJoints; ++i) q[i] = out(i);
      score(row, m, q, kdl_fk(fk, q), goals[s], rc >= 0);
    }
    print_row(row);
  };
  run_lma("KDL LMA (default L, 500)", nullptr);
  Eigen::Matrix<double, 6, 1> ones = Eigen::Matrix<double, 6, 1>::Ones();
  run_lma("KDL LMA (L = 1, 500) [extra]", &ones);

  if (kdl_n < N) std::printf("NOTE: KDL rows use the first %d of the %d goals (kdl_N).\n", kdl_n, N);
  std::printf("\nNotes: KDL LMA ignores joint limits (lim_fail) and with its default L = (1,1,1,.01,.01,.01) stops\n"
              "at a weighted error < 1e-5, i.e. rotation error up to ~1e-3 rad (tol_fail); the [extra] row uses L = 1.\n"
              "KDL NR_JL stops when every twist component is < 1e-5, so |dp| may reach sqrt(3)*1e-5 (reported, not\n"
              "solved). mean_iter: pinvik = Result.iterations (summed over restarts), NR_JL = velocity-IK steps,\n"
              "LMA = lastNrOfIter. lim_fail / tol_fail can overlap.\n");

  std::printf("\npinvik failures without restarts (stalled = the solver stopped before max_iterations: a local\n"
              "minimum, usually against a limit; ran_out = hit max_iterations; at_pi = a joint whose limit is pi\n"
              "ended within 1e-6 of pi); position error of the failures:\n");
  std::printf("%-28s %8s %8s %8s %8s %12s %12s\n", "solver", "failed", "stalled", "ran_out", "at_pi", "median_dp_m",
              "max_dp_m");
  auto print_failures = [&](const Row& r) {
    const double med = percentile(r.fail_pos, 0.5);
    const double mx = r.fail_pos.empty() ? 0 : *std::max_element(r.fail_pos.begin(), r.fail_pos.end());
    std::printf("%-28s %8d %8d %8d %8d %12.3e %12.3e\n", r.name.c_str(), r.n - r.solved, r.stalled, r.ran_out, r.at_pi,
                med, mx);
  };
  for (const Row& r : pinvik_rows)
    if (r.name.find("restarts=0") != std::string::npos) print_failures(r);

  // Diagnostic: the same goals with joint 6's upper limit just below pi. Problem::project caps a limited
  // swing at pi - 1e-9 while the DOF's bound stays pi, so a joint pushed to its pi limit sits 1e-9 inside
  // it, the active set never holds it, and the step it keeps asking for stalls the line search.
  std::printf("\nDiagnostic [pinvik only, same goals and seed]: joint 6 upper limit pi - 1e-4 instead of pi.\n");
  print_header();
  Model m2 = m;
  m2.hi[5] = M_PI - 1e-4;
  pinvik::Skeleton skel2 = build_skeleton(G, tip, m2);
  m2.skel = &skel2;
  std::vector<Row> diag_rows;
  for (const char* meth : methods)
    diag_rows.push_back(run_pinvik(m2, meth, 0, std::string("pinvik ") + meth + " [q6 <= pi-1e-4]"));
  std::printf("%-28s %8s %8s %8s %8s %12s %12s\n", "solver", "failed", "stalled", "ran_out", "at_pi", "median_dp_m",
              "max_dp_m");
  for (const Row& r : diag_rows) print_failures(r);

  bench::print_total(t_start);
  return 0;
}
