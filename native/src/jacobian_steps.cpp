#include <algorithm>
#include <cmath>

#include "methods.hpp"
#include "pinvik/linear.hpp"

namespace pinvik::detail {
namespace {

// DLS damping grows with the error (lambda^2 = damping^2 + kErrorDamping * E, after Sugihara's
// error-damped Levenberg-Marquardt): large errors, unreachable goals and stretched chains take short
// steps, and near the goal the step becomes Gauss-Newton.
constexpr double kErrorDamping = 0.1;

// Scales a step so no DOF moves more than max_step (rad, or chain lengths for a location).
void clamp_step(const Problem& P, const Options& opt, VecX& step) {
  double worst = 0.0;
  for (int j = 0; j < step.size(); ++j) {
    const bool loc = static_cast<int>(P.dofs()[j].kind) >= 4;
    worst = std::max(worst, std::abs(step[j]) / (opt.max_step * (loc ? P.length_scale() : 1.0)));
  }
  if (worst > 1.0) step /= worst;
}

// True when DOF j sits on a bound and the step pushes it further out.
bool pushes_out(const Dof& d, double theta, double step) {
  return (theta <= d.lower && step < 0) || (theta >= d.upper && step > 0);
}

// Two accepted steps in a row that gain almost nothing: the best reach of an unreachable goal.
bool stalled(double before, double after, int& count) {
  count = (before - after <= 1e-9 * before) ? count + 1 : 0;
  return count >= 2;
}

// With coupling C (effectors moved by DOFs outside their chain), dx = G y with (I + C G) y = e: each
// target's error still drives only its own chain, and the chains below a shared ancestor also make up
// for the ancestor's motion, so the full linearisation (J + C) dx = e holds. Chains nest, so I + C G is
// block-triangular with unit diagonal and always invertible.
VecX coupled_step(const MatX& Cw, const VecX& e, const MatX& G) {
  MatX M = Cw * G;
  M.diagonal().array() += 1.0;
  VecX y = M.partialPivLu().solve(e);
  if (!y.allFinite()) y = e;
  return G * y;
}

// The DOFs a step may move (weight non-zero), gathered into a smaller system: DOFs held on a bound by
// the active set, or fully stiff, cost nothing in the factorisations below, and J keeps full column rank
// more often, so pinv rarely needs its slow minimum-norm fallback. Scattering back puts exact zeros
// where the full system's zero columns would.
struct Columns {
  std::vector<int> index;
  void select(const VecX& w) {
    index.clear();
    for (int j = 0; j < w.size(); ++j)
      if (w[j] != 0) index.push_back(j);
  }
  int size() const { return static_cast<int>(index.size()); }
  // M's selected columns, each times its weight.
  void gather(const MatX& M, const VecX& w, MatX& out) const {
    out.resize(M.rows(), size());
    for (int i = 0; i < size(); ++i) out.col(i) = M.col(index[i]) * w[index[i]];
  }
  VecX gather(const VecX& v) const {
    VecX out(size());
    for (int i = 0; i < size(); ++i) out[i] = v[index[i]];
    return out;
  }
  // full[index[i]] += w[index[i]] * part[i]
  void scatter_add(const VecX& part, const VecX& w, VecX& full) const {
    for (int i = 0; i < size(); ++i) full[index[i]] += w[index[i]] * part[i];
  }
};

// One step at theta: the damped or the plain pseudo-inverse step plus the null-space term, with an
// active set: DOFs that sit on a bound and would be pushed out leave the system, the rest solve again.
struct StepInput {
  const MatX& J;
  const MatX* C;  // coupling, or null
  const VecX& e;
  const VecX& z;  // secondary-objective descent, zero when off
  double E;
  bool damped, secondary;
};

// What a step computes into, kept across iterations so a small chain's step allocates nothing.
// `system` keeps the last plain damped step's factorisation; `reusable` says it can take a chord step:
// no DOF left the system, no coupling, no null-space term.
struct StepScratch {
  Columns cols;
  VecX w, dx, step;
  MatX Jw, Cw;
  DampedSystem system;
  bool reusable = false;
};

const VecX& jacobian_step(const Problem& P, const Options& opt, const StepInput& in, const VecX& theta,
                          StepScratch& s) {
  const int d = P.dof_count();
  VecX &w = s.w, &dx = s.dx, &step = s.step;
  w.resize(d);
  for (int j = 0; j < d; ++j) w[j] = P.dofs()[j].weight;
  s.reusable = false;
  for (int pass = 0; pass <= d; ++pass) {
    s.cols.select(w);
    s.cols.gather(in.J, w, s.Jw);
    const double lambda2 = opt.damping * opt.damping + kErrorDamping * in.E;
    if (in.C) {
      s.cols.gather(*in.C, w, s.Cw);
      dx = coupled_step(s.Cw, in.e, in.damped ? dls_matrix(s.Jw, lambda2) : pinv_matrix(s.Jw));
    } else if (in.damped) {
      s.reusable = pass == 0 && !in.secondary && s.system.factor(s.Jw, lambda2) && s.system.solve(in.e, dx);
      if (!s.reusable) dls_solve(s.Jw, in.e, lambda2, dx);
    } else {
      pinv_solve(s.Jw, in.e, dx);
    }
    step.setZero(d);
    s.cols.scatter_add(dx, w, step);
    if (in.secondary) {
      const VecX wz = s.cols.gather(w.cwiseProduct(in.z));
      s.cols.scatter_add(null_space_project(in.C ? MatX(s.Jw + s.Cw) : s.Jw, wz), w, step);
    }
    bool changed = false;
    for (int j = 0; j < d; ++j)
      if (w[j] != 0 && pushes_out(P.dofs()[j], theta[j], step[j])) w[j] = 0, changed = true;
    if (!changed) break;
    s.reusable = false;
  }
  clamp_step(P, opt, step);
  return step;
}

// The chord step at theta: the last factorisation (J and damping of an earlier theta) applied to the
// residual e now. Near a solution J changes little from one step to the next, so this costs a third of
// a step (no Jacobian, no Gram matrix, no factorisation) and still cuts the error by orders of
// magnitude. False when it cannot be taken as it is: a DOF would be pushed past a bound, or the step
// would be clamped.
bool chord_step(const Problem& P, const Options& opt, const VecX& e, const VecX& theta, StepScratch& s) {
  if (!s.reusable || !s.system.solve(e, s.dx)) return s.reusable = false;
  const int d = P.dof_count();
  s.step.setZero(d);
  s.cols.scatter_add(s.dx, s.w, s.step);
  for (int j = 0; j < d; ++j)
    if (s.w[j] != 0 && pushes_out(P.dofs()[j], theta[j], s.step[j])) return false;
  const VecX before = s.step;
  clamp_step(P, opt, s.step);
  return s.step == before;
}

// The gain of the rest objective's descent z = -gamma beta (theta - theta0): rest_weight, capped so that
// no DOF overshoots its rest value in one step. The steps scale a DOF's share by its column weight
// twice (w z, projected, times w again), so a DOF moves by gamma beta w^2 of its distance to rest:
// the cap is gamma max(beta w^2) <= 1.
double rest_gain(const Problem& P, const Options& opt) {
  if (!(opt.rest_weight > 0)) return 0.0;
  double rate_max = 0.0;
  for (const Dof& dof : P.dofs()) rate_max = std::max(rate_max, dof.beta * dof.weight * dof.weight);
  return opt.rest_weight / std::max(1.0, opt.rest_weight * rate_max);
}

// The rest objective's descent direction at theta (zero with gamma = 0).
void rest_descent(const Problem& P, const VecX& theta, double gamma, VecX& z) {
  z.resize(P.dof_count());
  for (int j = 0; j < P.dof_count(); ++j) z[j] = -gamma * P.dofs()[j].beta * (theta[j] - P.dofs()[j].rest);
}

}  // namespace

int run_jacobian_steps(Problem& P, VecX& theta, const Options& opt, int max_iterations) {
  const int d = P.dof_count();
  const bool secondary = opt.rest_weight > 0;
  const double gamma = rest_gain(P, opt);

  VecX e, z(d), trial;
  MatX J, C;
  StepScratch scratch;
  const bool coupled = P.has_coupling();
  P.evaluate(theta);
  double E = P.weighted_error();
  double H = secondary ? P.secondary(theta) : 0.0;  // read only while the rest objective is on
  int it = 0, stalls = 0;
  bool pull = secondary;  // the rest term while the goals are not met; dropped when it holds them back
  int slow = 0;           // iterations in a row that cut the error by less than 10%
  // The Jacobian of the last fresh step may be reused (a chord step) when that step was a full damped
  // one that cut the error a hundredfold: theta is then near a solution, where J hardly changes. A
  // chord step that lowers the error is taken like any step, and another may follow while each cuts
  // the error tenfold; one that does not lower it is undone and a fresh step taken. On the benchmark's
  // five-target body (a frame from the last: 1e-4 -> 1e-7 -> 1e-9 -> 1e-12) this is 13% faster.
  bool chord = false;
  for (; it < max_iterations; ++it) {
    const bool reached = P.within_tolerance();
    if (reached && !secondary) break;
    const bool rest_on = secondary && (reached || pull);
    P.residual(e);
    if (chord && !reached && !rest_on) {
      chord = false;
      if (chord_step(P, opt, e, theta, scratch)) {
        trial = theta + opt.step * scratch.step;
        P.project(trial);
        P.evaluate(trial);
        const double E2 = P.weighted_error();
        if (E2 < E) {
          const double E_before = E;
          theta = trial, E = E2, H = secondary ? P.secondary(trial) : 0.0;
          chord = E2 <= 1e-1 * E_before;
          slow = 0;
          if (stalled(E_before, E, stalls)) {
            ++it;
            break;
          }
          continue;
        }
        P.evaluate(theta);
        P.residual(e);
      }
    }
    P.jacobian(J, coupled ? &C : nullptr);
    rest_descent(P, theta, rest_on ? gamma : 0.0, z);

    // The lecture's rule: theta += alpha * step, alpha halved while the error does not drop (once the
    // goals are met: while they would not stay met or H would not drop). pinv's undamped step is
    // useless near a singularity (a limb aimed past its reach), so when its line search fails or needs
    // more than two halvings the damped step is tried from the same theta too, and the better kept.
    const VecX start = theta;
    const double E_before = E, H_before = H;
    bool accepted = false, at_theta = true;
    for (int attempt = 0; attempt < 2; ++attempt) {
      const bool damped = opt.method != Method::Pinv || attempt == 1;
      const VecX& step =
          jacobian_step(P, opt, {J, coupled ? &C : nullptr, e, z, E_before, damped, rest_on}, start, scratch);
      double alpha = opt.step;
      bool ok = false;
      int h = 0;
      for (; h <= opt.max_halvings && !ok; ++h, alpha *= 0.5) {
        trial = start + alpha * step;
        P.project(trial);
        P.evaluate(trial);
        const double E2 = P.weighted_error();
        const double H2 = secondary ? P.secondary(trial) : 0.0;
        ok = reached ? (P.within_tolerance() && H2 < H_before) : (E2 < E);  // E: the best so far
        if (ok) theta = trial, E = E2, H = H2;
      }
      accepted = accepted || ok;
      at_theta = ok;
      chord = ok && h == 1 && opt.method != Method::Pinv && !reached && scratch.reusable && E <= 1e-2 * E_before;
      if (damped || reached || (ok && h <= 3)) break;
    }
    if (!at_theta) P.evaluate(theta);
    const bool settled = !accepted || (reached ? H > (1.0 - 1e-3) * H_before : stalled(E_before, E, stalls));
    slow = (!reached && E_before - E <= 0.1 * E_before) ? slow + 1 : 0;
    if (!reached && rest_on && (settled || slow >= 3)) {  // the rest term holds the goals back: reach
      pull = false;                                          // them first, then lower H keeping them
      stalls = slow = 0;
      continue;
    }
    if (settled) {  // no step helps (a local minimum, the best reach), gains below 0.1% of H, or two
      ++it;         // steps in a row that gain almost nothing
      break;
    }
  }
  return it;
}

int run_null_space_targets(Problem& P, VecX& theta, const Options& opt, const std::vector<int>& secondary,
                           int max_iterations) {
  const int d = P.dof_count(), k = static_cast<int>(P.targets().size());
  std::vector<char> is_secondary(k, 0);
  for (int t : secondary) is_secondary[t] = 1;
  std::vector<int> primary_rows, secondary_rows;
  for (int t = 0, r = 0; t < k; ++t) {
    const int rows = P.targets()[t].use_rotation ? 6 : 3;
    for (int i = 0; i < rows; ++i) (is_secondary[t] ? secondary_rows : primary_rows).push_back(r + i);
    r += rows;
  }
  // Each primary target stays within max(its residual now, half the tolerance): a margin, so that the
  // pose Blender reads back (in single precision from 5.0) still shows it within tolerance.
  std::vector<double> pos, rot, pos_limit(k), rot_limit(k);
  P.evaluate(theta);
  P.residuals(pos, rot);
  for (int t = 0; t < k; ++t)
    pos_limit[t] = std::max(pos[t], 0.5 * opt.tolerance), rot_limit[t] = std::max(rot[t], 0.5 * opt.rotation_tolerance);
  const auto primary_met = [&] {
    P.residuals(pos, rot);
    for (int t = 0; t < k; ++t)
      if (!is_secondary[t] && P.targets()[t].weight > 0 &&
          (!(pos[t] <= pos_limit[t]) ||
           (P.targets()[t].use_rotation && P.targets()[t].rotation_weight > 0 && !(rot[t] <= rot_limit[t]))))
        return false;
    return true;
  };
  // The task-priority step (the lecture's null space, taken one level further): what the secondary
  // targets need, in the null space of the primary rows, and once the secondary targets are met the
  // rest objective (when on) in the null space of both. A step in a null space still moves the primary
  // effectors to second order, so each trial step is followed by Gauss-Newton corrections of the
  // primary targets alone until they are held again (a retraction onto the poses that hold them). A
  // step is taken when, so corrected, it lowers the secondary error; once the secondary targets are
  // met, when they stay met and the rest objective drops (run_jacobian_steps' rule, one level down).
  constexpr int kCorrections = 4;
  const bool coupled = P.has_coupling();
  const double gamma = rest_gain(P, opt);
  VecX e, step, trial, w(d), dx, z(d);
  MatX J, C;
  const auto primary_jacobian = [&](const VecX& weights) {
    P.jacobian(J, coupled ? &C : nullptr);
    return MatX((coupled ? MatX(J + C) : J)(primary_rows, Eigen::all) * weights.asDiagonal());
  };
  const auto hold_primary = [&](VecX& x) {
    for (int c = 0;; ++c) {
      P.evaluate(x);
      if (primary_met()) return true;
      if (c == kCorrections) return false;
      P.residual(e);
      for (int j = 0; j < d; ++j) w[j] = P.dofs()[j].weight;
      dls_solve(primary_jacobian(w), e(primary_rows), opt.damping * opt.damping * 1e-6, dx);
      dx = w.cwiseProduct(dx);
      clamp_step(P, opt, dx);  // as every step: a far primary target would ask for turns of 1e6 rad
      x += dx;
      P.project(x);
    }
  };
  P.evaluate(theta);
  P.residual(e);
  double E = e(secondary_rows).squaredNorm(), H = P.secondary(theta);
  int it = 0, stalls = 0;
  for (; it < max_iterations; ++it) {
    const bool reached = P.within_tolerance();
    if (reached && !(gamma > 0)) break;
    for (int j = 0; j < d; ++j) w[j] = P.dofs()[j].weight;
    const MatX Jp_all = primary_jacobian(VecX::Ones(d));
    const MatX Jm_all = J(secondary_rows, Eigen::all);  // the secondary targets pull their own chains only
    const VecX em = e(secondary_rows);
    rest_descent(P, theta, gamma, z);
    for (int pass = 0; pass <= d; ++pass) {  // the same active set as jacobian_step
      const MatX Jp = Jp_all * w.asDiagonal(), Jm = Jm_all * w.asDiagonal();
      const MatX N = MatX::Identity(d, d) - pinv_matrix(Jp) * Jp;
      VecX y;
      dls_solve(Jm * N, em, opt.damping * opt.damping + kErrorDamping * E, y);
      step = w.cwiseProduct(N * y);
      if (reached) {  // the secondary targets first; the rest objective only once they are met
        MatX both(Jp.rows() + Jm.rows(), d);
        both << Jp, Jm;
        step += w.cwiseProduct(null_space_project(both, w.cwiseProduct(z)));
      }
      bool changed = false;
      for (int j = 0; j < d; ++j)
        if (w[j] != 0 && pushes_out(P.dofs()[j], theta[j], step[j])) w[j] = 0, changed = true;
      if (!changed) break;
    }
    clamp_step(P, opt, step);
    double alpha = opt.step, E2 = E, H2 = H;
    bool ok = false;
    for (int h = 0; h <= opt.max_halvings && !ok; ++h, alpha *= 0.5) {
      trial = theta + alpha * step;
      P.project(trial);
      if (!hold_primary(trial)) continue;
      P.residual(e);
      E2 = e(secondary_rows).squaredNorm();
      H2 = P.secondary(trial);
      ok = reached ? (P.within_tolerance() && H2 < H) : E2 < E;
    }
    if (!ok) {
      ++it;
      break;
    }
    theta = trial;
    const double E_before = E, H_before = H;
    E = E2, H = H2;
    if (reached ? H > (1.0 - 1e-3) * H_before : stalled(E_before, E, stalls)) {
      ++it;
      break;
    }
  }
  P.evaluate(theta);
  return it;
}

int run_levenberg_marquardt(Problem& P, VecX& theta, const Options& opt, int max_iterations) {
  const int d = P.dof_count();
  const double gamma = rest_gain(P, opt);
  VecX w(d), e, dx, step, trial, z(d);
  MatX J, Jw, C, Cw;
  Columns cols;
  const bool coupled = P.has_coupling();
  P.evaluate(theta);
  double E = P.weighted_error();
  double mu = -1.0, nu = 2.0;
  bool fresh = false;  // J and e belong to theta
  int it = 0, stalls = 0;
  bool pull = gamma > 0;  // the rest term, dropped when it holds the goals back
  for (; it < max_iterations; ++it) {
    if (P.within_tolerance()) break;
    if (!fresh) {
      P.residual(e);
      P.jacobian(J, coupled ? &C : nullptr);
      fresh = true;
    }
    if (pull) rest_descent(P, theta, gamma, z);
    for (int j = 0; j < d; ++j) w[j] = P.dofs()[j].weight;
    for (int pass = 0; pass <= d; ++pass) {
      cols.select(w);
      cols.gather(J, w, Jw);
      // (Jw^T Jw + mu I)^-1 Jw^T e, solved in the smaller of the row and DOF spaces.
      if (mu < 0) mu = std::max(opt.damping * opt.damping, 1e-12) * std::max(1.0, Jw.cols() ? Jw.colwise().squaredNorm().maxCoeff() : 0.0);
      if (coupled) {
        cols.gather(C, w, Cw);
        dx = coupled_step(Cw, e, dls_matrix(Jw, mu));
      } else {
        dls_solve(Jw, e, mu, dx);
      }
      if (!dx.allFinite()) dx.setZero(cols.size());
      step.setZero(d);
      cols.scatter_add(dx, w, step);
      if (pull)  // the rest objective in the null space, as in jacobian_step
        cols.scatter_add(null_space_project(coupled ? MatX(Jw + Cw) : Jw, cols.gather(w.cwiseProduct(z))), w, step);
      bool changed = false;
      for (int j = 0; j < d; ++j)
        if (w[j] != 0 && pushes_out(P.dofs()[j], theta[j], step[j])) w[j] = 0, changed = true;
      if (!changed) break;
    }
    clamp_step(P, opt, step);
    trial = theta + step;
    P.project(trial);
    P.evaluate(trial);
    const double E2 = P.weighted_error();
    const double predicted = E - (e - (coupled ? MatX(J + C) : J) * (trial - theta)).squaredNorm();
    if (E2 < E) {
      const double rho = predicted > 0 ? (E - E2) / predicted : 1.0;
      mu *= std::max(1.0 / 3.0, 1.0 - std::pow(2.0 * rho - 1.0, 3));
      nu = 2.0;
      theta = trial;
      fresh = false;
      const double E_before = E;
      E = E2;
      if (stalled(E_before, E, stalls)) {
        if (pull) {  // the rest term holds the goals back: reach them first
          pull = false, stalls = 0;
          continue;
        }
        ++it;
        break;
      }
    } else {
      mu *= nu;
      nu *= 2.0;
      P.evaluate(theta);
      if (!(mu < 1e30)) {
        if (pull) {
          pull = false, mu = -1.0, nu = 2.0;
          continue;
        }
        ++it;
        break;
      }
    }
  }
  return it;
}

}  // namespace pinvik::detail
