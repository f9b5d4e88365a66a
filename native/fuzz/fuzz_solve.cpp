// libFuzzer target for the core's promises (make fuzz; clang with ASan and UBSan): any bytes become a
// skeleton, IK settings, a basis, targets and options, partly well-formed and partly raw doubles. A
// call either raises std::invalid_argument or returns finite results with locks, limits and the
// bones outside every chain held; anything else (a crash, a sanitizer report, a broken promise)
// stops the fuzzer with the input that did it.
#include <fuzzer/FuzzedDataProvider.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <vector>

#include "pinvik/rotation.hpp"
#include "pinvik/solver.hpp"

using namespace pinvik;

// A broken promise names itself and stops the fuzzer, which keeps the input.
#define PROMISE(ok)                                                               \
  do {                                                                            \
    if (!(ok)) {                                                                  \
      std::fprintf(stderr, "broken promise (line %d): %s\n", __LINE__, #ok);     \
      std::abort();                                                               \
    }                                                                             \
  } while (0)

namespace {


// A double: mostly in [lo, hi], sometimes anything at all (NaN, inf, huge), which must be refused.
double number(FuzzedDataProvider& in, double lo, double hi) {
  if (in.ConsumeIntegralInRange(0, 15) == 0 || !(lo <= hi && hi - lo < 1e300)) return in.ConsumeFloatingPoint<double>();
  return in.ConsumeFloatingPointInRange(lo, hi);
}

Mat3 rotation(FuzzedDataProvider& in) {
  Eigen::Vector4d q(in.ConsumeFloatingPointInRange(-1.0, 1.0), in.ConsumeFloatingPointInRange(-1.0, 1.0),
                    in.ConsumeFloatingPointInRange(-1.0, 1.0), in.ConsumeFloatingPointInRange(-1.0, 1.0));
  if (!(q.norm() > 1e-6)) return Mat3::Identity();
  q.normalize();
  return Quat(q[0], q[1], q[2], q[3]).toRotationMatrix();
}

Mat4 affine(FuzzedDataProvider& in, double reach) {
  Mat4 m = Mat4::Identity();
  const double s = in.ConsumeBool() ? 1.0 : number(in, 1e-3, 3.0);
  m.topLeftCorner<3, 3>() = rotation(in) * s;
  for (int a = 0; a < 3; ++a) m(a, 3) = number(in, -reach, reach);
  return m;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  FuzzedDataProvider in(data, size);
  const int n = in.ConsumeIntegralInRange(1, 10);
  std::vector<int> parents(n);
  Mat4List rest(n), basis(n);
  std::vector<double> lengths(n);
  for (int i = 0; i < n; ++i) {
    parents[i] = in.ConsumeIntegralInRange(-1, i - 1);
    rest[i] = affine(in, 3.0);
    lengths[i] = number(in, 0.0, 2.0);
    basis[i] = affine(in, 0.5);
  }
  try {
    Skeleton skel(parents, rest, lengths);
    std::vector<JointSettings> ik(n);
    for (int b = 0; b < n; ++b) {
      if (!in.ConsumeBool()) continue;
      JointSettings j;
      for (int a = 0; a < 3; ++a) {
        j.lock[a] = in.ConsumeIntegralInRange(0, 5) == 0;
        j.use_limit[a] = in.ConsumeBool();
        j.min[a] = number(in, -M_PI, M_PI);
        j.max[a] = number(in, j.min[a], M_PI);
        j.stiffness[a] = in.ConsumeBool() ? 0.0 : number(in, 0.0, 0.99);
      }
      j.stretch = in.ConsumeIntegralInRange(0, 7) == 0 ? number(in, 0.0, 1.0) : 0.0;
      try {
        skel.set_ik(b, j);
        ik[b] = j;
      } catch (const std::invalid_argument&) {
      }
    }
    for (int b = 0; b < n; ++b) {
      if (in.ConsumeIntegralInRange(0, 3) != 0) continue;
      pinvik::Inheritance how;
      how.rotation = in.ConsumeIntegralInRange(0, 3) != 0;
      how.scale = static_cast<pinvik::InheritScale>(in.ConsumeIntegralInRange(0, 5));
      how.local_location = in.ConsumeIntegralInRange(0, 3) != 0;
      skel.set_inheritance(b, how);
    }
    std::vector<Target> targets(in.ConsumeIntegralInRange(1, 4));
    for (Target& t : targets) {
      t.bone = in.ConsumeIntegralInRange(-1, n);
      t.position = Vec3(number(in, -10, 10), number(in, -10, 10), number(in, -10, 10));
      t.use_rotation = in.ConsumeIntegralInRange(0, 3) == 0;
      if (t.use_rotation) t.rotation = rotation(in);
      t.chain = in.ConsumeIntegralInRange(0, n);
      t.use_tail = in.ConsumeIntegralInRange(0, 4) != 0;
      t.weight = in.ConsumeBool() ? 1.0 : number(in, 0.0, 1.0);
      t.priority = in.ConsumeIntegralInRange(-1, 2);
    }
    Options opt;
    opt.method = static_cast<Method>(in.ConsumeIntegralInRange(0, 3));
    opt.max_iterations = in.ConsumeIntegralInRange(0, 60);
    opt.restarts = in.ConsumeIntegralInRange(0, 3);
    opt.iteration_budget = in.ConsumeIntegralInRange(1, 400);
    opt.restart_budget = in.ConsumeBool() ? 2e6 : number(in, 0.0, 5e4);  // the extra work: restarts, targets set aside
    opt.rest_weight = in.ConsumeBool() ? 0.0 : number(in, 0.0, 1.0);
    opt.damping = in.ConsumeBool() ? 1e-3 : number(in, 0.0, 1.0);
    const Result r = solve(skel, basis, targets, opt);
    PROMISE(static_cast<int>(r.basis.size()) == n && r.residuals.size() == targets.size());
    for (const Mat4& m : r.basis) PROMISE(m.allFinite());
    for (double v : r.residuals) PROMISE(std::isfinite(v));
    for (double v : r.rotation_residuals) PROMISE(std::isfinite(v));
    std::vector<char> moved(n, 0);
    for (const Target& t : targets)
      for (int b = t.bone, c = 0; b >= 0 && (t.chain == 0 || c < t.chain); b = skel.parent(b), ++c)
        if (t.use_tail || b != t.bone) moved[b] = 1;
    for (int b = 0; b < n; ++b) {
      if (!moved[b]) {
        PROMISE(r.basis[b] == basis[b]);
        continue;
      }
      const Vec3 before = swing_twist_angles(split_basis(basis[b]).rotation);
      const Vec3 after = swing_twist_angles(split_basis(r.basis[b]).rotation);
      for (int a = 0; a < 3; ++a) {
        if (ik[b].use_limit[a] && !ik[b].lock[a]) PROMISE(after[a] >= ik[b].min[a] - 1e-7 && after[a] <= ik[b].max[a] + 1e-7);
        if (ik[b].lock[a] && std::abs(std::hypot(before[0], before[2]) - M_PI) > 1e-6)
          PROMISE(std::abs(after[a] - before[a]) <= 1e-7);
      }
    }
    const Result again = solve(skel, basis, targets, opt);
    PROMISE(again.basis == r.basis && again.residuals == r.residuals);  // deterministic
  } catch (const std::invalid_argument&) {
    // refused by name: a kept promise
  }
  return 0;
}
