// Humanoid animation benchmark: pinvik::solve_sequence on a Blender-style humanoid tree (pelvis root,
// spine, neck, head, two arms, two legs; ball joints with limits, hinge elbows and knees) following a
// smooth, reachable goal path (FK of a smoothly varying random pose), warm-started frame to frame.
// Then how the time per frame grows with the number of bones and with the number of targets.
//
// usage: bench_humanoid_sequence [frames=480] [max_runs=7]
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <utility>
#include <string>
#include <vector>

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

// --- rig ------------------------------------------------------------------------------------------------
struct Rig {
  std::vector<int> parents;
  Mat4List rest;
  std::vector<double> lengths;
  std::vector<pinvik::JointSettings> ik;
  std::vector<pinvik::Target> targets;  // left hand, right hand, head, left foot, right foot
  std::vector<std::string> target_names;

  int add(int parent, const Vec3& head, const Vec3& tail, const Vec3& x_hint, const pinvik::JointSettings& js) {
    const Vec3 y = (tail - head).normalized();
    Vec3 x = x_hint - y * y.dot(x_hint);
    x.normalize();
    Mat4 R = Mat4::Identity();
    R.block<3, 1>(0, 0) = x;
    R.block<3, 1>(0, 1) = y;
    R.block<3, 1>(0, 2) = x.cross(y);
    R.block<3, 1>(0, 3) = head;
    parents.push_back(parent);
    rest.push_back(R);
    lengths.push_back((tail - head).norm());
    ik.push_back(js);
    return static_cast<int>(parents.size()) - 1;
  }
  int bones() const { return static_cast<int>(parents.size()); }
};

pinvik::JointSettings locked() {
  pinvik::JointSettings s;
  s.lock = {{true, true, true}};
  return s;
}
// Ball joint: swing x, z within +-swing, twist y within +-twist.
pinvik::JointSettings ball(double swing, double twist) {
  pinvik::JointSettings s;
  s.use_limit = {{true, true, true}};
  s.min = Vec3(-swing, -twist, -swing);
  s.max = Vec3(swing, twist, swing);
  return s;
}
// Hinge about the bone's local X (Y, Z locked), x in [lo, hi].
pinvik::JointSettings hinge(double lo, double hi) {
  pinvik::JointSettings s;
  s.lock = {{false, true, true}};
  s.use_limit = {{true, false, false}};
  s.min = Vec3(lo, 0, 0);
  s.max = Vec3(hi, 0, 0);
  return s;
}

// A limb of n >= 2 bones from `root` along `dir` (unit), total length `len`; when n >= 3 the last bone
// is a locked end bone (hand, foot) of length `end_len` along `end_dir`. Bone 0 is a ball joint; the
// others alternate hinge and ball; ranges are divided by the count of bones of that kind so the limb's
// reach stays human. As riggers do for IK, the rest pose is slightly bent (`bend` radians in all, shared
// by the hinges, about the hinge axis, the positive direction of the hinges) and the hinge limits are
// relative to it: [-bend_i, max_i - bend_i], i.e. from straight to fully flexed.
// Returns {last moving bone (wrist / ankle at its tail), last bone (end bone, or the same)}.
std::pair<int, int> add_limb(Rig& rig, int parent, const Vec3& root, const Vec3& dir, double len, const Vec3& hinge_axis,
             double ball_swing, double ball_twist, double hinge_max, int n, const Vec3& end_dir, double end_len,
             double bend) {
  const int moving = n >= 3 ? n - 1 : n;
  int hinges = 0, balls = 0;
  for (int k = 1; k < moving; ++k) (k % 2 ? hinges : balls)++;
  const double bend_i = bend / std::max(1, hinges), max_i = hinge_max / std::max(1, hinges);
  Vec3 d = Eigen::AngleAxisd(-0.5 * bend, hinge_axis) * dir;
  int b = parent;
  Vec3 head = root;
  for (int k = 0; k < moving; ++k) {
    pinvik::JointSettings js;
    if (k == 0) {
      js = ball(ball_swing, ball_twist);
    } else if (k % 2) {
      js = hinge(-bend_i, max_i - bend_i);
      d = Eigen::AngleAxisd(bend_i, hinge_axis) * d;
    } else {
      js = ball(0.6 * ball_swing / balls, 0.6 * ball_twist / balls);
    }
    const Vec3 tail = head + d * (len / moving);
    b = rig.add(b, head, tail, hinge_axis, js);
    head = tail;
  }
  const int last_moving = b;
  if (n >= 3) b = rig.add(b, head, head + end_dir * end_len, hinge_axis, locked());
  return {last_moving, b};
}

// Blender axes: Z up, -Y forward, +X the character's left.
// Targets: hands and feet at the wrist / ankle (the tail of the limb's last moving bone, as IK rigs put
// them), or with toe_targets the feet at the tip of the locked foot bone, which is then in the chain.
Rig make_humanoid(int spine_n, int neck_n, int limb_n, double bend = 0.15, bool toe_targets = false) {
  Rig rig;
  const int pelvis = rig.add(-1, Vec3(0, 0, 1.0), Vec3(0, 0, 1.1), Vec3::UnitX(), locked());
  int b = pelvis;
  const double spine_bottom = 1.1, spine_top = 1.55;
  for (int k = 0; k < spine_n; ++k) {
    const double z0 = spine_bottom + (spine_top - spine_bottom) * k / spine_n;
    const double z1 = spine_bottom + (spine_top - spine_bottom) * (k + 1) / spine_n;
    b = rig.add(b, Vec3(0, 0, z0), Vec3(0, 0, z1), Vec3::UnitX(), ball(1.2 / spine_n, 0.9 / spine_n));
  }
  const int chest = b;
  for (int k = 0; k < neck_n; ++k) {
    const double z0 = spine_top + 0.1 * k / neck_n, z1 = spine_top + 0.1 * (k + 1) / neck_n;
    b = rig.add(b, Vec3(0, 0, z0), Vec3(0, 0, z1), Vec3::UnitX(), ball(0.5 / neck_n, 0.7 / neck_n));
  }
  pinvik::JointSettings head_js = ball(0.4, 0.0);
  head_js.lock = {{false, true, false}};
  head_js.use_limit = {{true, false, true}};
  const int head = rig.add(b, Vec3(0, 0, spine_top + 0.1), Vec3(0, 0, spine_top + 0.32), Vec3::UnitX(), head_js);

  std::pair<int, int> hands[2], feet[2];
  for (int side = 0; side < 2; ++side) {
    const double s = side == 0 ? 1.0 : -1.0;  // left = +X
    // Elbow axis: world -Z on the left, +Z on the right, so positive bends bring the hand forward (-Y).
    hands[side] = add_limb(rig, chest, Vec3(0.18 * s, 0, 1.5), Vec3(s, 0, 0), 0.54, Vec3(0, 0, -s), 1.3, 1.0, 2.4,
                           limb_n, Vec3(s, 0, 0), 0.08, bend);
    // Knee axis: world +X, positive bends the shin backwards (+Y).
    feet[side] = add_limb(rig, pelvis, Vec3(0.1 * s, 0, 1.0), Vec3(0, 0, -1), 0.88, Vec3::UnitX(), 1.0, 0.6, 2.4,
                          limb_n, Vec3(0, -1, 0), 0.15, bend);
  }
  auto target = [&](int bone, int chain, const char* name) {
    pinvik::Target t;
    t.bone = bone;
    t.chain = chain;
    rig.targets.push_back(t);
    rig.target_names.push_back(name);
  };
  const int leg_moving = limb_n >= 3 ? limb_n - 1 : limb_n;
  target(hands[0].first, 0, "hand.L");  // to the root: arm, spine (pelvis is locked)
  target(hands[1].first, 0, "hand.R");
  target(head, 0, "head");
  for (int side = 0; side < 2; ++side)  // to the limb root (thigh)
    target(toe_targets ? feet[side].second : feet[side].first, toe_targets ? limb_n : leg_moving,
           side == 0 ? "foot.L" : "foot.R");
  return rig;
}

pinvik::Skeleton make_skeleton(const Rig& rig) {
  pinvik::Skeleton s(rig.parents, rig.rest, rig.lengths);
  for (int i = 0; i < rig.bones(); ++i) s.set_ik(i, rig.ik[i]);
  return s;
}

// --- goal path ---------------------------------------------------------------------------------------------
// Every unlocked axis follows c + a sin(2 pi f t / F + phi), inside its limits (a <= 45% of the range);
// goals = FK of that pose, so every frame is reachable by every subset of the targets.
// With ramp > 0 the pose is blended in from the rest pose over the first `ramp` frames (smoothstep), so
// the path starts where solve_sequence starts; ramp = 0 jumps straight into the motion at frame 0.
std::vector<Vec3> goal_path(const Rig& rig, const pinvik::Skeleton& skel, int frames, std::uint64_t seed,
                            int ramp) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  struct Wave {
    double c, a, f, phi;
  };
  std::vector<std::array<Wave, 3>> waves(rig.bones());
  for (int b = 0; b < rig.bones(); ++b)
    for (int ax = 0; ax < 3; ++ax) {
      const pinvik::JointSettings& js = rig.ik[b];
      Wave w{0, 0, 0, 0};
      if (!js.lock[ax]) {
        const double lo = js.use_limit[ax] ? js.min[ax] : -1.0, hi = js.use_limit[ax] ? js.max[ax] : 1.0;
        w.c = 0.5 * (lo + hi);
        w.a = (0.2 + 0.25 * u01(rng)) * (hi - lo);
        w.f = 0.5 + 1.0 * u01(rng);  // cycles per clip
        w.phi = 2 * M_PI * u01(rng);
      }
      waves[b][ax] = w;
    }
  const int k = static_cast<int>(rig.targets.size());
  std::vector<Vec3> goals(static_cast<size_t>(frames) * k);
  Mat4List basis(rig.bones(), Mat4::Identity()), pose;
  for (int f = 0; f < frames; ++f) {
    const double u = ramp > 0 ? std::min(1.0, static_cast<double>(f) / ramp) : 1.0;
    const double blend = u * u * (3 - 2 * u);
    for (int b = 0; b < rig.bones(); ++b) {
      Vec3 a;
      for (int ax = 0; ax < 3; ++ax) {
        const Wave& w = waves[b][ax];
        a[ax] = blend * (w.c + w.a * std::sin(2 * M_PI * w.f * f / frames + w.phi));
      }
      basis[b] = Mat4::Identity();
      basis[b].topLeftCorner<3, 3>() = pinvik::swing_twist_quat(a).toRotationMatrix();
    }
    pinvik::forward_kinematics(skel, basis, pose);
    for (int t = 0; t < k; ++t) {
      const Mat4& P = pose[rig.targets[t].bone];
      goals[static_cast<size_t>(f) * k + t] = P.block<3, 1>(0, 3) + P.block<3, 1>(0, 1) * skel.length(rig.targets[t].bone);
    }
  }
  return goals;
}

// --- measurement ---------------------------------------------------------------------------------------------
struct Measure {
  int bones = 0, dofs = 0, rows = 0, runs = 0;
  double us_frame = 0, us_best = 0, mean_iter = 0, converged = 0, max_res = 0, mean_res = 0;
};

int count_dofs(const Rig& rig, int k) {
  // DOFs of the bones in the first k targets' chains.
  std::vector<char> moving(rig.bones(), 0);
  for (int t = 0; t < k; ++t) {
    const pinvik::Target& tg = rig.targets[t];
    int b = tg.bone, c = 0;
    while (b >= 0 && (tg.chain == 0 || c < tg.chain)) moving[b] = 1, b = rig.parents[b], ++c;
  }
  int d = 0;
  for (int b = 0; b < rig.bones(); ++b)
    if (moving[b])
      for (int ax = 0; ax < 3; ++ax) d += !rig.ik[b].lock[ax];
  return d;
}

Measure measure(const Rig& rig, const pinvik::Skeleton& skel, const std::vector<Vec3>& all_goals, int k,
                int frames, pinvik::Method method, int max_runs) {
  const int k_all = static_cast<int>(rig.targets.size());
  std::vector<pinvik::Target> targets(rig.targets.begin(), rig.targets.begin() + k);
  std::vector<Vec3> goals(static_cast<size_t>(frames) * k);
  for (int f = 0; f < frames; ++f)
    for (int t = 0; t < k; ++t) goals[static_cast<size_t>(f) * k + t] = all_goals[static_cast<size_t>(f) * k_all + t];
  const Mat4List rest_basis(rig.bones(), Mat4::Identity());
  pinvik::Options opt;
  opt.method = method;

  std::vector<double> times;
  pinvik::SequenceResult s;
  double spent = 0;
  for (int r = 0; r < max_runs; ++r) {
    const auto t0 = Clock::now();
    s = pinvik::solve_sequence(skel, rest_basis, targets, goals, {}, opt);
    const double dt = std::chrono::duration<double>(Clock::now() - t0).count();
    times.push_back(dt);
    spent += dt;
    if (r >= 2 && spent > 2.0) break;  // keep the whole benchmark around a minute
  }
  std::sort(times.begin(), times.end());
  Measure m;
  m.bones = rig.bones();
  m.dofs = count_dofs(rig, k);
  m.rows = 3 * k;
  m.runs = static_cast<int>(times.size());
  m.us_frame = times[times.size() / 2] * 1e6 / frames;
  m.us_best = times.front() * 1e6 / frames;
  double it = 0, conv = 0, sum_res = 0;
  for (int f = 0; f < frames; ++f) it += s.iterations[f], conv += s.converged[f];
  for (double r : s.residuals) m.max_res = std::max(m.max_res, r), sum_res += r;
  m.mean_iter = it / frames;
  m.converged = conv / frames;
  m.mean_res = sum_res / s.residuals.size();
  return m;
}

void header(const char* first) {
  std::printf("%-15s %6s %5s %5s %4s %9s %9s %8s %8s %7s %10s %10s %4s\n", first, "method", "bones", "dofs", "rows",
              "us/frame", "best_us", "mean_it", "us/iter", "conv%", "max_res_m", "mean_res_m", "runs");
}
void row(const std::string& first, const char* method, const Measure& m) {
  std::printf("%-15s %6s %5d %5d %4d %9.1f %9.1f %8.2f %8.2f %7.2f %10.2e %10.2e %4d\n", first.c_str(), method,
              m.bones, m.dofs, m.rows, m.us_frame, m.us_best, m.mean_iter,
              m.mean_iter > 0 ? m.us_frame / m.mean_iter : 0.0, 100 * m.converged, m.max_res, m.mean_res, m.runs);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  if (bench::help_asked(argc, argv, "[frames=480] [max_runs=7]")) return 0;
  const int frames = bench::positive_arg(argc, argv, 1, 480, "bench_humanoid_sequence", "frames");
  const int max_runs = bench::positive_arg(argc, argv, 2, 7, "bench_humanoid_sequence", "max_runs");
  const auto t_start = Clock::now();
  const std::uint64_t seed = 7;
  const int ramp = std::max(1, frames / 6);

  const Rig base = make_humanoid(3, 1, 3);
  const pinvik::Skeleton base_skel = make_skeleton(base);
  const std::vector<Vec3> base_goals = goal_path(base, base_skel, frames, seed, ramp);

  std::printf("Humanoid sequence: solve_sequence from the rest pose, %d frames, each frame warm-started from the\n"
              "previous one. Goals = FK of a smooth random pose (every unlocked axis a sine inside its limits,\n"
              "blended in from rest over the first %d frames), so all are reachable. Position targets only:\n"
              "wrists, head tail, ankles; hands and head chain to the root through the spine, feet to the thigh.\n"
              "Pelvis and the hand/foot end bones locked (not in any chain); spine, neck, shoulders, hips ball\n"
              "joints; elbows, knees hinges on X (rest bent 0.15 rad); head swing only. Options: defaults\n"
              "(tolerance 1e-5, max_iterations 100, damping 0.03, no restarts) but method. us/frame = median over\n"
              "runs of the solve_sequence wall time / frames, best_us the fastest run; mean_it, conv%% and\n"
              "residuals from the last run; us/iter = us/frame / mean_it.\n\n",
              frames, ramp);

  std::printf("Base humanoid (spine 3, neck 1, limbs of 3 bones), 5 targets:\n");
  header("rig");
  for (const char* meth : {"pinv", "dls", "lm"})
    row("base", meth, measure(base, base_skel, base_goals, 5, frames, pinvik::parse_method(meth), max_runs));

  {
    // Failure modes: the same motion without the blend-in (frame 0 far from rest), and the rig with
    // straight rest limbs, whose elbow/knee hinges then rest exactly on their limit.
    const std::vector<Vec3> jump_goals = goal_path(base, base_skel, frames, seed, 0);
    const Rig straight = make_humanoid(3, 1, 3, 0.0);
    const pinvik::Skeleton straight_skel = make_skeleton(straight);
    const std::vector<Vec3> straight_goals = goal_path(straight, straight_skel, frames, seed, ramp);
    const Rig toe = make_humanoid(3, 1, 3, 0.15, true);
    const pinvik::Skeleton toe_skel = make_skeleton(toe);
    const std::vector<Vec3> toe_goals = goal_path(toe, toe_skel, frames, seed, ramp);
    for (const char* meth : {"dls", "lm"}) {
      const pinvik::Method m = pinvik::parse_method(meth);
      row("jump", meth, measure(base, base_skel, jump_goals, 5, frames, m, max_runs));
      row("straight", meth, measure(straight, straight_skel, straight_goals, 5, frames, m, max_runs));
      row("toe", meth, measure(toe, toe_skel, toe_goals, 5, frames, m, max_runs));
    }
    std::printf("(jump = base rig, no blend-in: frame 0 asks for the mid-range pose, far from rest; straight =\n"
                " base motion on a rig with straight rest limbs, elbow/knee hinges resting ON their limit [0, 2.4];\n"
                " toe = foot targets at the tip of the locked, forward-pointing foot bone instead of the ankle.)\n");
  }

  std::printf("\nTime versus bones (5 targets; the spine, neck and limbs are subdivided):\n");
  header("spine/neck/limb");
  struct Size {
    int spine, neck, limb;
  };
  const Size sizes[] = {{1, 0, 2}, {3, 1, 3}, {6, 2, 7}, {12, 3, 16}};
  for (const char* meth : {"dls", "lm"}) {
    for (const Size& z : sizes) {
      const Rig rig = make_humanoid(z.spine, z.neck, z.limb);
      const pinvik::Skeleton skel = make_skeleton(rig);
      const std::vector<Vec3> goals = goal_path(rig, skel, frames, seed, ramp);
      const std::string tag = std::to_string(z.spine) + "/" + std::to_string(z.neck) + "/" + std::to_string(z.limb);
      row(tag, meth, measure(rig, skel, goals, 5, frames, pinvik::parse_method(meth), max_runs));
    }
  }

  std::printf("\nTime versus targets (base humanoid; the first k of hand.L, hand.R, head, foot.L, foot.R):\n");
  header("targets");
  for (const char* meth : {"dls", "lm"})
    for (int k = 1; k <= 5; ++k)
      row(std::to_string(k), meth, measure(base, base_skel, base_goals, k, frames, pinvik::parse_method(meth), max_runs));

  bench::print_total(t_start);
  return 0;
}
