#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <utility>

#include "methods.hpp"
#include "pinvik/fk.hpp"
#include "pinvik/problem.hpp"
#include "pinvik/rotation.hpp"
#include "pinvik/solver.hpp"
#include "pinvik/turns.hpp"
#include "validate.hpp"

namespace pinvik {
namespace {

// splitmix64: a tiny, fully specified generator, so restarts are identical on every machine.
struct Random {
  std::uint64_t state;
  double uniform() {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return static_cast<double>(z >> 11) * 0x1.0p-53;
  }
};

int run_method(Problem& P, VecX& theta, const Options& opt, int max_iterations) {
  if (opt.method != Method::Lm) return detail::run_jacobian_steps(P, theta, opt, max_iterations);
  int it = detail::run_levenberg_marquardt(P, theta, opt, max_iterations);
  // LM reaches the goals; the rest objective then descends in their null space as with dls, whose
  // steps keep the goals met (an objective term inside LM would trade reach for rest instead).
  if (opt.rest_weight > 0 && it < max_iterations && P.within_tolerance()) {
    Options rest = opt;
    rest.method = Method::Dls;
    it += detail::run_jacobian_steps(P, theta, rest, max_iterations - it);
  }
  return it;
}

// A start around the seed: each angle moves by up to `spread` of its range either way (free angles:
// of [-pi, pi]), inside the bounds; other DOFs stay where the seed has them.
VecX nearby_start(const Problem& P, const VecX& seed, double spread, Random& rng) {
  VecX out = seed;
  for (int j = 0; j < P.dof_count(); ++j) {
    const Dof& d = P.dofs()[j];
    if (static_cast<int>(d.kind) >= 3) continue;
    const double lo = std::isfinite(d.lower) ? d.lower : -M_PI;
    const double hi = std::isfinite(d.upper) ? d.upper : M_PI;
    out[j] = std::clamp(seed[j] + spread * (hi - lo) * (2.0 * rng.uniform() - 1.0), lo, hi);
  }
  P.project(out);
  return out;
}

// How far a solution lies from the seed: sum beta (theta - seed)^2, stiff joints counting more.
double seed_distance(const Problem& P, const VecX& theta, const VecX& seed) {
  double d = 0.0;
  for (int j = 0; j < P.dof_count(); ++j) d += P.dofs()[j].beta * (theta[j] - seed[j]) * (theta[j] - seed[j]);
  return d;
}

// Whether a restart could reach more: some counted target is off its goal and within its own reach.
bool restart_may_help(const Problem& P) {
  for (int t = 0; t < static_cast<int>(P.targets().size()); ++t)
    if (!P.target_within_tolerance(t) && !P.beyond_own_reach(t)) return true;
  return false;
}

// Restarts look this many more times for a solution nearer the seed once one converged, each with no
// more iterations than the first that converged took (what keeps the tail of a solve's cost short).
constexpr int kMoreLooks = 1;

// The start's pose must stay in range: scales within bounds still multiply down a chain. A bound by
// norms (|pose| <= |parent pose| |offset| |basis|, row-sum norms) settles the usual case for a few
// flops; only a rig it cannot clear gets its pose computed, by a Problem of its own (P keeps its state).
void require_pose_in_range(const Problem& P, const Options& opt, const Mat4List& basis, const std::string& name) {
  const Skeleton& skel = P.skeleton();
  const auto norm = [](const Mat4& m) { return m.cwiseAbs().rowwise().sum().maxCoeff(); };
  std::vector<double> bound(skel.bone_count());
  double top = 0.0;
  for (int b = 0; b < skel.bone_count(); ++b) {
    const int p = skel.parent(b);
    bound[b] = (p < 0 ? 1.0 : bound[p]) * norm(skel.offset(b)) * norm(basis[b]);
    top = std::max(top, bound[b]);
  }
  if (top <= detail::kMaxPose) return;
  Problem Q(skel, basis, P.targets(), opt);
  Q.evaluate(Q.initial_theta());
  top = 0.0;
  for (const Mat4& m : Q.pose()) top = std::max(top, m.cwiseAbs().maxCoeff());
  detail::require(top <= detail::kMaxPose, name + " gives a pose beyond 1e15 in magnitude (the bones' scales "
                                                  "multiply down the chain); PinvIK refuses it rather than overflow");
}

// What a unit may spend beyond its first run (restarts, setting targets aside), in Options.restart_budget's
// units: an iteration costs rows x DOFs.
struct ExtraWork {
  double left;
  static double cost(const Problem& P) { return std::max(1.0, static_cast<double>(P.row_count()) * P.dof_count()); }
  int iterations(const Problem& P) const {
    return static_cast<int>(std::min(1e9, std::floor(std::max(0.0, left) / cost(P))));
  }
  void spend(const Problem& P, int its) { left -= its * cost(P); }
};

// The first run from P's seed and, when it does not converge and a restart may help, the restarts:
// seeded, from starts around the seed that widen with each try; among the solutions that converge,
// the nearest the seed wins (in a sequence the seed is the previous frame, so a frame that needs a
// restart does not pop). At most `budget` iterations; returns those spent, theta the result. Every
// iteration but the first run's (all of them unless `first_is_free`) is paid from `extra`.
int search(Problem& P, const Options& opt, VecX& theta, int budget, ExtraWork& extra, bool first_is_free = true) {
  theta = P.initial_theta();
  int iterations = 0;
  if (!first_is_free) budget = std::min(budget, extra.iterations(P));
  if (P.dof_count() == 0 || budget <= 0) {
    // Every chain bone locked (or no chain at all): nothing can move, so the start is the answer.
  } else if (opt.method == Method::Analytic || detail::closed_form_applies(P, opt)) {
    Options polish = opt;
    if (opt.method == Method::Analytic) polish.method = Method::Dls;
    detail::run_two_bone(P, theta);
    iterations = 1;
    const int more = std::min(opt.max_iterations, budget) - 1;
    if (!P.within_tolerance() && more > 0)  // limits, locks or a rotation goal: refine
      iterations += run_method(P, theta, polish, more);
  } else {
    iterations = run_method(P, theta, opt, std::min(opt.max_iterations, budget));
  }
  if (!first_is_free) extra.spend(P, iterations);
  P.evaluate(theta);
  if (P.within_tolerance() || opt.restarts == 0 || P.dof_count() == 0 || iterations >= budget || !restart_may_help(P))
    return iterations;
  Options again = opt;
  if (again.method == Method::Analytic) again.method = Method::Dls;
  const VecX seed = P.initial_theta();
  VecX best = theta;  // without a restart that converges, the first run's result: in a sequence it
                      // follows from the previous frame, where a restart's lower miss would be a pop
  double best_distance = 0.0;
  bool found = false;
  int looks = 0, cap = opt.max_iterations;  // once one converged, the others get as many iterations
  Random rng{opt.seed};
  for (int k = 0; k < opt.restarts && iterations < budget && extra.iterations(P) > 0; ++k) {
    VecX start = nearby_start(P, seed, 2.0 * (k + 1) / opt.restarts, rng);
    const int used = run_method(P, start, again, std::min({cap, budget - iterations, extra.iterations(P)}));
    iterations += used;
    extra.spend(P, used);
    P.evaluate(start);
    if (P.within_tolerance()) {
      const double d = seed_distance(P, start, seed);
      if (!found || d < best_distance) best = start, best_distance = d;
      if (!found) cap = std::min(cap, std::max(used, 5));
      found = true;
      if (++looks > kMoreLooks) break;
    }
  }
  theta = best;
  P.evaluate(theta);
  return iterations;
}

VecX solve_unit(Problem& P, const Options& opt, Result& r, int budget, ExtraWork& extra);

// The targets set aside descend in the null space of the others from P's start (where the solve
// without them left the bones); theta gets the result. Returns the iterations spent (within `budget`).
int descend_set_aside(Problem& P, const Options& opt, const std::vector<int>& aside, int budget, ExtraWork& extra,
                      VecX& theta) {
  theta = P.initial_theta();
  const int more = std::min({opt.max_iterations, budget, extra.iterations(P)});
  if (more <= 0) return 0;
  const int spent = detail::run_null_space_targets(P, theta, opt, aside, more);
  extra.spend(P, spent);
  return spent;
}

// The targets `kept` solved from P's start as a problem of their own, exactly as a solve of them alone
// (their own priorities included); then P's targets `aside` descend in the null space of the others,
// each held where that solve left it; theta gets the result. Returns the iterations spent.
int others_first(Problem& P, const Options& opt, const std::vector<Target>& kept, const std::vector<int>& aside,
                 int budget, ExtraWork& extra, VecX& theta) {
  Problem Q(P.skeleton(), P.start_basis(), kept, opt);
  Result rq;
  const VecX q = solve_unit(Q, opt, rq, budget, extra);
  P.reset(Q.basis_for(q));  // its bones where Q left them, every other bone as at the seed
  const int used = rq.iterations + descend_set_aside(P, opt, aside, budget - rq.iterations, extra, theta);
  P.evaluate(theta);
  return used;
}

// Reachable targets before unreachable ones. When a unit does not converge, some of its targets are
// set aside and the rest solved again from the seed as a problem of their own, as a solve without
// those targets would run (its own length scale, rows and restart costs; the budget is what is left
// of this one's). The ones provably out of reach go first, and the rest then get the whole of such a
// solve, its own priorities included. Otherwise: the ones that missed while others converged, else
// the one that missed most; while the rest still miss, the one of them that missed most joins them.
// Once the rest all converge, the ones set aside descend in the null space of the others, which stay
// within max(their residual, half the tolerance), and that is the result; should none converge so,
// the joint solution stays. Returns the iterations spent (within `budget`).
int prioritise(Problem& P, const Options& opt, VecX& theta, int budget, ExtraWork& extra) {
  const int k = static_cast<int>(P.targets().size());
  if (k < 2 || budget <= 0 || extra.iterations(P) <= 0) return 0;
  const Mat4List seed = P.start_basis();
  std::vector<char> aside(k, 0);
  int count = 0, met = 0;
  std::vector<int> beyond;
  std::vector<Target> kept;
  for (int t = 0; t < k; ++t) {
    if (!P.target_within_tolerance(t) && P.beyond_own_reach(t)) aside[t] = 1, ++count, beyond.push_back(t);
    else kept.push_back(P.targets()[t]);
    met += P.target_within_tolerance(t) && P.targets()[t].weight > 0;
  }
  if (count > 0 && count < k) return others_first(P, opt, kept, beyond, budget, extra, theta);
  if (count == 0 && met > 0)
    for (int t = 0; t < k; ++t)
      if (!P.target_within_tolerance(t)) aside[t] = 1, ++count;
  // Among `which` targets, at residuals (pos, rot) of a problem of just them, the one that missed most.
  const auto worst_missed = [&](const std::vector<int>& which, const Problem& Q) {
    int worst = -1;
    double most = -1.0;
    std::vector<double> pos, rot;
    Q.residuals(pos, rot);
    for (size_t i = 0; i < which.size(); ++i) {
      if (Q.target_within_tolerance(static_cast<int>(i))) continue;
      const double miss = pos[i] / opt.tolerance + rot[i] / opt.rotation_tolerance;
      if (miss > most) most = miss, worst = which[i];
    }
    return worst;
  };
  if (count == 0) {
    std::vector<int> all(k);
    for (int t = 0; t < k; ++t) all[t] = t;
    const int t = worst_missed(all, P);
    if (t < 0) return 0;
    aside[t] = 1, ++count;
  }
  int used = 0;
  bool others_met = false;
  while (count < k && used < budget) {
    std::vector<int> rest;
    kept.clear();
    for (int t = 0; t < k; ++t)
      if (!aside[t]) rest.push_back(t), kept.push_back(P.targets()[t]);
    Problem Q(P.skeleton(), seed, kept, opt);
    VecX q;
    used += search(Q, opt, q, budget - used, extra);
    others_met = Q.within_tolerance();
    if (others_met) {
      P.reset(Q.basis_for(q));  // its bones where Q left them, every other bone as at the seed
      break;
    }
    const int t = worst_missed(rest, Q);
    if (t < 0) break;
    aside[t] = 1, ++count;
  }
  if (others_met) {
    std::vector<int> secondary;
    for (int t = 0; t < k; ++t)
      if (aside[t]) secondary.push_back(t);
    used += descend_set_aside(P, opt, secondary, budget - used, extra, theta);
  }
  P.evaluate(theta);
  return used;
}

// With targets of several priorities: all but the lowest solved as a problem of their own (their own
// priorities in turn), then the lowest in its null space, the others held. Returns the iterations
// spent, or -1 when every target has the same priority.
int by_priority(Problem& P, const Options& opt, VecX& theta, int budget, ExtraWork& extra) {
  const std::vector<Target>& all = P.targets();
  int lowest = all.empty() ? 0 : all[0].priority, highest = lowest;
  for (const Target& t : all) lowest = std::min(lowest, t.priority), highest = std::max(highest, t.priority);
  if (highest == lowest) return -1;  // the usual case, before any allocation
  std::vector<Target> kept;
  std::vector<int> aside;
  for (int t = 0; t < static_cast<int>(all.size()); ++t)
    if (all[t].priority > lowest) kept.push_back(all[t]);
    else aside.push_back(t);
  return others_first(P, opt, kept, aside, budget, extra, theta);
}

// Goals out of reach are solved for inset by kInset tolerances (Problem::inset_goals): a two-bone limb
// then keeps a bend of about 4 sqrt(tolerance / its length) rad, and every chain misses by at most three
// tolerances more than the least it could.
constexpr double kInset = 2.0;

// Solves P into r, all but r.basis: P.basis_for(the returned theta) holds it (P evaluated there).
// Within `budget` iterations, the restarts and the rest paid from `extra`.
VecX solve_unit(Problem& P, const Options& opt, Result& r, int budget, ExtraWork& extra) {
  VecX theta;
  int iterations = P.dof_count() > 0 ? by_priority(P, opt, theta, budget, extra) : -1;
  if (iterations < 0) {
    // The goals inset for the search only: prioritise and by_priority take the real goals (the
    // problems by_priority makes, solved as units, inset their own).
    P.evaluate(P.initial_theta());
    Options as_steps = opt;  // a free two-bone limb goes straight and bends again as at rest instead
    if (opt.method == Method::Analytic) as_steps.method = Method::Dls;
    const bool steps = !detail::closed_form_applies(P, as_steps);
    const bool sides_kept = steps && P.inset_goals(kInset * opt.tolerance, true);
    iterations = search(P, opt, theta, budget, extra);
    bool met = P.within_tolerance();  // every goal, those out of reach inset
    P.restore_goals();
    if (!met && sides_kept) {  // a hinge kept on its side may be what kept its goal from reach: free
      P.evaluate(P.initial_theta());
      P.inset_goals(kInset * opt.tolerance);
      iterations += search(P, opt, theta, budget - iterations, extra);
      met = P.within_tolerance();
      P.restore_goals();
    }
    P.evaluate(theta);
    if (!met && P.dof_count() > 0) iterations += prioritise(P, opt, theta, budget - iterations, extra);
  }
  // Last line of defence for "never NaN": should a step ever go non-finite, return the start. (The
  // bones without DOFs are the validated input.)
  bool finite = theta.allFinite();
  const Mat4List& basis = P.basis_for(theta);
  for (int b = 0; b < static_cast<int>(basis.size()); ++b) finite = finite && (P.first_dof(b) < 0 || basis[b].allFinite());
  if (!finite) theta = P.initial_theta();
  P.evaluate(theta);
  P.residuals(r.residuals, r.rotation_residuals);
  r.target_converged.resize(r.residuals.size());
  for (size_t t = 0; t < r.residuals.size(); ++t) r.target_converged[t] = P.target_within_tolerance(static_cast<int>(t));
  r.iterations = iterations;
  r.converged = P.within_tolerance();
  return theta;
}

VecX solve_problem(Problem& P, const Options& opt, Result& r) {
  ExtraWork extra{opt.restart_budget};
  return solve_unit(P, opt, r, opt.iteration_budget, extra);
}

// One Problem per unit of targets (Problem::solve_order: independent groups, and within a group the
// units that share no bone, upstream first); solving merges their results into one.
class GroupedProblem {
 public:
  // `all` (every target, on `basis`) serves as the only unit's problem when the targets do not split;
  // it must outlive this.
  GroupedProblem(const Skeleton& skel, const Mat4List& basis, const std::vector<Target>& targets, const Options& opt,
                 Problem& all)
      : k_(static_cast<int>(targets.size())),
        units_(opt.split_groups ? all.solve_order() : std::vector<Problem::Unit>{whole(k_)}),
        place_(k_) {
    for (int u = 0; u < size(); ++u)
      for (size_t i = 0; i < units_[u].targets.size(); ++i) place_[units_[u].targets[i]] = {u, static_cast<int>(i)};
    if (units_.size() == 1) {
      problems_.push_back(&all);
      return;
    }
    for (const Problem::Unit& unit : units_) {
      std::vector<Target> mine;
      std::vector<int> names;
      for (int t : unit.targets) mine.push_back(targets[t]), names.push_back(all.caller_target(t));
      owned_.push_back(std::make_unique<Problem>(skel, basis, mine, opt, false));
      owned_.back()->name_targets(std::move(names));
      problems_.push_back(owned_.back().get());
    }
  }
  // What each unit's reset would throw for the basis's scales (a unit downstream starts from what the
  // units before it made of the basis, the same scales).
  void check_scales(const Mat4List& basis) const {
    for (const Problem* P : problems_) P->check_scales(basis);
  }
  int size() const { return static_cast<int>(units_.size()); }
  static Problem::Unit whole(int k) {
    Problem::Unit u;
    for (int t = 0; t < k; ++t) u.targets.push_back(t);
    return u;
  }
  void reset(const Mat4List& basis) {
    for (auto& P : problems_) P->reset(basis);
  }
  void follow_frames() {
    for (auto& P : problems_) P->follow_frames();
  }
  void set_goal(int t, const Vec3& position, const Mat3* rotation) {
    problems_[place_[t].first]->set_goal(place_[t].second, position, rotation);
  }
  // Solves every unit from the basis it was reset to (`start`), a downstream unit from what the units
  // before it made of it, and merges: the bones a unit moves from its result, every other from `start`.
  void solve(const Mat4List& start, const Options& opt, Result& r) {
    r.basis = start;
    r.residuals.assign(k_, 0.0);
    r.rotation_residuals.assign(k_, 0.0);
    r.target_converged.assign(k_, 0);
    r.iterations = 0;
    r.converged = true;
    for (int u = 0; u < size(); ++u) {
      Problem& P = *problems_[u];
      if (units_[u].downstream) P.reset(r.basis);
      const Mat4List& solved = P.basis_for(solve_problem(P, opt, part_));
      for (int b = 0; b < static_cast<int>(start.size()); ++b)
        if (P.first_dof(b) >= 0) r.basis[b] = solved[b];
      for (size_t i = 0; i < units_[u].targets.size(); ++i) {
        const int t = units_[u].targets[i];
        r.residuals[t] = part_.residuals[i];
        r.rotation_residuals[t] = part_.rotation_residuals[i];
        r.target_converged[t] = part_.target_converged[i];
      }
      r.iterations += part_.iterations;
      r.converged = r.converged && part_.converged;
    }
  }

 private:
  int k_;
  std::vector<Problem::Unit> units_;
  std::vector<std::pair<int, int>> place_;  // per target: its unit, and its index there
  std::vector<std::unique_ptr<Problem>> owned_;
  std::vector<Problem*> problems_;
  Result part_;
};

}  // namespace

Method parse_method(const std::string& name) {
  if (name == "pinv") return Method::Pinv;
  if (name == "dls") return Method::Dls;
  if (name == "analytic") return Method::Analytic;
  if (name == "lm") return Method::Lm;
  throw std::invalid_argument("method must be one of 'pinv', 'dls', 'analytic', 'lm', not '" + name + "'");
}

const char* method_name(Method m) {
  switch (m) {
    case Method::Pinv: return "pinv";
    case Method::Dls: return "dls";
    case Method::Analytic: return "analytic";
    case Method::Lm: return "lm";
  }
  return "?";
}

std::vector<std::vector<int>> independent_groups(const Skeleton& skel, const Mat4List& basis,
                                                 const std::vector<Target>& targets, const Options& opt) {
  return Problem(skel, basis, targets, opt, false).independent_groups();  // it solves nothing
}

Result solve(const Skeleton& skel, const Mat4List& basis, const std::vector<Target>& targets, const Options& opt) {
  Problem P(skel, basis, targets, opt, false);
  if (opt.method == Method::Analytic) detail::check_two_bone(P);
  require_pose_in_range(P, opt, basis, "basis");
  Result r;
  GroupedProblem G(skel, basis, targets, opt, P);
  G.check_scales(basis);  // with the units it solves in: each needs only its own chains exact
  if (G.size() == 1)
    r.basis = P.basis_for(solve_problem(P, opt, r));  // the usual case: no merge needed
  else
    G.solve(basis, opt, r);
  return r;
}

// The frames solved so far are the state: the Problems (the angles they ended with) and the last
// frame's result, which the next frame starts from.
struct SequenceSolver::State {
  State(const Skeleton& s, const Mat4List& b, const std::vector<Target>& t, const Options& o)
      : skel(s), basis0(b), targets(t), opt(o), P(skel, basis0, targets, opt, false) {}
  Skeleton skel;  // a copy: the Problems refer to it, and the caller's may go
  Mat4List basis0;
  std::vector<Target> targets;
  Options opt;
  Problem P;
  std::unique_ptr<GroupedProblem> G;
  int done = 0;
  bool broken = false;  // a frame threw: the state is half a frame's
  bool basis0_checked = false;  // require_pose_in_range has cleared it
  std::unique_ptr<TurnMeter> meter;
  bool meter_reads_P = false;  // the one Problem poses every measured bone (else FK of the result)
  Mat4List pose;               // that FK

  // With two or more independent groups (and Options::threads != 1): one lane per group, which solves
  // the group's frames on its own, as G would (its units, in their order, on the same Problems), while
  // other lanes solve theirs. A group reads only its own chains and the bones above them, which no
  // other group moves, so a lane's frames are bit for bit G's.
  // `whole`, every target on P and G, is the one lane of a single thread.
  // Without warm starts every frame is a solve of its own, so lanes are blocks of frames instead: each
  // a copy of `whole` on Problems of its own, solving one contiguous share of a piece's frames.
  struct Lane {
    std::vector<int> targets;  // indices into `targets`, in order
    int block = -1, blocks = 1;  // a block: share `block` of `blocks` of a piece's frames; -1: all of them
    Problem* P = nullptr;
    GroupedProblem* G = nullptr;
    std::unique_ptr<Problem> own_P;  // a group's own (not whole's)
    std::unique_ptr<GroupedProblem> own_G;
    Mat4List start;  // the basis the next frame starts from (without poses)
    Result r;        // the last frame's (whole's, with lanes: the last frame merged)
    std::vector<int> iterations;
    std::vector<char> converged;
    int failed_at = -1;  // the frame of this piece that threw, and what it threw
    std::exception_ptr error;
  };
  Lane whole;
  std::vector<Lane> lanes;

  // `whole` on P and G; a lane per independent group where they go side by side, or without warm
  // starts a block of frames per thread (at most kMaxBlocks: each holds a copy of every Problem).
  static constexpr int kMaxBlocks = 16;
  int thread_count() const {
    return opt.threads > 0 ? opt.threads : static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  }
  void make_lanes() {
    whole.P = &P, whole.G = G.get(), whole.start = basis0;
    for (int t = 0; t < static_cast<int>(targets.size()); ++t) whole.targets.push_back(t);
    if (opt.threads == 1) return;
    if (!opt.warm_start) {
      const int count = std::min(kMaxBlocks, thread_count());
      for (int i = 0; count > 1 && i < count; ++i) {
        Lane L;
        L.targets = whole.targets;
        L.block = i, L.blocks = count;
        L.own_P = std::make_unique<Problem>(skel, basis0, targets, opt, false);
        L.own_G = std::make_unique<GroupedProblem>(skel, basis0, targets, opt, *L.own_P);
        L.P = L.own_P.get(), L.G = L.own_G.get();
        L.start = basis0;
        lanes.push_back(std::move(L));
      }
      return;
    }
    if (!opt.split_groups || G->size() < 2) return;
    const std::vector<std::vector<int>> groups = P.independent_groups();
    if (groups.size() < 2) return;
    for (const std::vector<int>& group : groups) {
      Lane L;
      L.targets = group;
      std::vector<Target> mine;
      for (int t : group) mine.push_back(targets[t]);
      L.own_P = std::make_unique<Problem>(skel, basis0, mine, opt, false);
      L.own_P->name_targets(group);
      L.own_G = std::make_unique<GroupedProblem>(skel, basis0, mine, opt, *L.own_P);
      L.P = L.own_P.get(), L.G = L.own_G.get();
      if (opt.warm_start) L.G->follow_frames();
      L.start = basis0;
      lanes.push_back(std::move(L));
    }
  }

  // L's Problems reset to L.start, frame f's start; what the start's bones are refused for (a Problem
  // calls its input `basis`) named as the frame's pose, poses[f][bone], when it comes from poses.
  static void reset_from(Lane& L, int f, bool posed) {
    try {
      L.G->reset(L.start);
    } catch (const std::invalid_argument& e) {
      const std::string what = e.what();
      if (!posed || what.rfind("basis[", 0) != 0) throw;
      throw std::invalid_argument("poses[" + std::to_string(f) + "][" + what.substr(6));
    }
  }

  // Frame f of a piece in lane L, `before` frames solved before it: its start (without warm starts the
  // frame's own pose, poses[f] else basis0; with them and poses, the frame's pose, the moved bones turned
  // as the lane's previous result; else that result, basis0 at first), its goals (without rotations,
  // each target's own, as one call keeps it), solved into L.r.
  void step(Lane& L, int f, int before, const std::vector<Vec3>& positions, const std::vector<Mat3>& rotations,
            const Mat4List& poses) {
    const int k = static_cast<int>(targets.size()), n = skel.bone_count();
    if (!opt.warm_start) {  // the frame's own pose, as solve() of this frame alone starts
      for (int b = 0; b < n; ++b) L.start[b] = poses.empty() ? basis0[b] : poses[static_cast<size_t>(f) * n + b];
      reset_from(L, f, !poses.empty());
    } else if (!poses.empty()) {
      const Mat4List& previous = before > 0 ? L.r.basis : basis0;
      for (int b = 0; b < n; ++b) {
        const Mat4& pose = poses[static_cast<size_t>(f) * n + b];
        L.start[b] = L.P->first_dof(b) < 0 ? pose
                     : replace_rotation(pose, split_basis(pose), split_basis(previous[b]).rotation.toRotationMatrix(), 1.0);
      }
      reset_from(L, f, true);
    } else if (before > 0) {
      std::swap(L.start, L.r.basis);  // G.solve sets r.basis afresh
      L.G->reset(L.start);            // warm start: what solve() on the previous result sees
    }
    for (size_t i = 0; i < L.targets.size(); ++i) {
      const int t = L.targets[i];
      L.G->set_goal(static_cast<int>(i), positions[f * k + t], rotations.empty() ? &targets[t].rotation : &rotations[f * k + t]);
    }
    L.G->solve(L.start, opt, L.r);
  }

  // Lane L's frames of a piece (goals as SequenceSolver::solve takes them), its bones' bases and its
  // targets' results written into `s` or `rows`; stops at the first frame that throws, and at the frame
  // where another lane's threw (`stop`: nothing after it is kept).
  void run_lane(Lane& L, const std::vector<Vec3>& positions, const std::vector<Mat3>& rotations,
                const Mat4List& poses, int frames, SequenceResult& s, double* rows, std::atomic<int>& stop) {
    const int k = static_cast<int>(targets.size()), n = skel.bone_count();
    const int from = L.block < 0 ? 0 : static_cast<int>(static_cast<long>(frames) * L.block / L.blocks);
    const int to = L.block < 0 ? frames : static_cast<int>(static_cast<long>(frames) * (L.block + 1) / L.blocks);
    // No frame past one that threw elsewhere; that frame itself still runs, so that of two lanes that
    // throw on one frame the first lane's error is rethrown, whichever threw first.
    for (int f = from; f < to && f <= stop.load(); ++f) {
      try {
        step(L, f, done + f, positions, rotations, poses);
      } catch (...) {  // nothing may leave a thread
        L.failed_at = f;
        L.error = std::current_exception();
        for (int now = stop.load(); f < now && !stop.compare_exchange_weak(now, f);) {
        }
        return;
      }
      for (int b = 0; b < n; ++b) {  // plain stores into memory made before the lanes started
        if (L.P->first_dof(b) < 0) continue;
        if (rows) Eigen::Map<RowMat4>(rows + 16 * (static_cast<size_t>(f) * n + b)) = L.r.basis[b];
        else s.basis[static_cast<size_t>(f) * n + b] = L.r.basis[b];
      }
      for (size_t i = 0; i < L.targets.size(); ++i) {
        const size_t at = static_cast<size_t>(f) * k + L.targets[i];
        s.residuals[at] = L.r.residuals[i];
        s.rotation_residuals[at] = L.r.rotation_residuals[i];
        s.target_converged[at] = L.r.target_converged[i];
      }
      L.iterations[f] = L.r.iterations;
      L.converged[f] = L.r.converged;
    }
  }

  // A piece's frames, the lanes side by side; then each frame merged as G's solve merges: the bones no
  // target moves from the pose (or basis0), iterations summed. Rethrows the earliest frame's error.
  void solve_lanes(const std::vector<Vec3>& positions, const std::vector<Mat3>& rotations, const Mat4List& poses,
                   int frames, SequenceResult& s, double* rows) {
    const int n = skel.bone_count(), count = static_cast<int>(lanes.size());
    for (Lane& L : lanes) {  // everything a lane writes to exists before any lane runs
      L.iterations.assign(frames, 0);
      L.converged.assign(frames, 1);
      L.failed_at = -1;
      L.error = nullptr;
    }
    if (frames == 0) return;
    const int wanted = thread_count();
    std::atomic<int> next{0}, stop{frames};
    const auto work = [&] {
      for (int i; (i = next.fetch_add(1)) < count;) run_lane(lanes[i], positions, rotations, poses, frames, s, rows, stop);
    };
    std::vector<std::thread> pool;
    for (int t = 1; t < std::min(wanted, count); ++t) {
      try {
        pool.emplace_back(work);
      } catch (...) {  // no thread to be had: this one does the rest
        break;
      }
    }
    work();
    for (std::thread& t : pool) t.join();
    int upto = frames;
    const Lane* failed = nullptr;
    for (const Lane& L : lanes)
      if (L.failed_at >= 0 && L.failed_at < upto) upto = L.failed_at, failed = &L;
    Mat4List merged(n);
    const Mat4List& before = done > 0 ? whole.r.basis : basis0;  // the last frame merged before this piece
    for (int f = 0; f < upto; ++f, ++done) {
      int its = 0;
      bool ok = true;
      for (const Lane& L : lanes) its += L.iterations[f], ok = ok && L.converged[f];
      s.iterations[f] = its;
      s.converged[f] = ok;
      for (int b = 0; b < n; ++b) {
        const size_t at = static_cast<size_t>(f) * n + b;
        if (P.first_dof(b) < 0) {
          // Without poses a frame keeps what the one before had (the last pose given, if any), or
          // starts from basis0 when no frame starts from the one before.
          const Mat4& still = !poses.empty() ? poses[at] : opt.warm_start ? before[b] : basis0[b];
          if (rows) Eigen::Map<RowMat4>(rows + 16 * at) = still;
          else s.basis[at] = still;
        }
        merged[b] = rows ? Mat4(Eigen::Map<const RowMat4>(rows + 16 * at)) : s.basis[at];
      }
      if (meter) measure(merged, s.turns.data() + static_cast<size_t>(f) * s.turn_bones);
      if (f == upto - 1) whole.r.basis = merged;  // what track_turns measures a later frame from
    }
    if (failed) std::rethrow_exception(failed->error);
  }

  // The meter's turns into `out` for the frame whose result is `basis`, P evaluated on it.
  void measure(const Mat4List& basis, double* out) {
    if (!meter_reads_P)
      for (int b : meter->posed()) {
        const int p = skel.parent(b);
        pose[b] = skel.compose(b, p < 0 ? nullptr : &pose[p], basis[b]);
      }
    meter->next(meter_reads_P ? P.pose() : pose, out);
  }
};

SequenceSolver::SequenceSolver(const Skeleton& skel, const Mat4List& basis0, const std::vector<Target>& targets,
                               const Options& opt) {
  check_basis(skel, basis0, "basis0");
  state_ = std::make_unique<State>(skel, basis0, targets, opt);
  State& st = *state_;
  if (opt.method == Method::Analytic) detail::check_two_bone(st.P);
  st.G = std::make_unique<GroupedProblem>(st.skel, st.basis0, st.targets, st.opt, st.P);
  st.G->check_scales(st.basis0);
  if (opt.warm_start) st.G->follow_frames();  // else each frame decomposes its start as solve() does
  st.make_lanes();
}

SequenceSolver::~SequenceSolver() = default;

int SequenceSolver::frames_done() const { return state_->done; }

void SequenceSolver::track_turns(const std::vector<int>& bones, const std::vector<int>& anchors) {
  State& st = *state_;
  st.meter = std::make_unique<TurnMeter>(st.skel, bones, anchors);  // validates before anything changes
  st.meter_reads_P = st.G->size() == 1 && st.lanes.empty();  // blocks of frames never evaluate P
  for (int b : st.meter->measured()) st.meter_reads_P = st.meter_reads_P && st.P.poses_bone(b);
  st.pose.assign(st.skel.bone_count(), Mat4::Identity());
  if (st.done > 0) {  // called mid-sequence: the next frame's turns are from the last one solved
    std::vector<double> none(st.meter->size());
    st.measure(st.whole.r.basis, none.data());
  }
}
const Skeleton& SequenceSolver::skeleton() const { return state_->skel; }
int SequenceSolver::target_count() const { return static_cast<int>(state_->targets.size()); }

SequenceResult SequenceSolver::solve(const std::vector<Vec3>& positions, const std::vector<Mat3>& rotations,
                                     const Mat4List& poses, double* basis_rows) {
  State& st = *state_;
  detail::require(!st.broken, "this SequenceSolver stopped on bad input at frame " + std::to_string(st.done) +
                                  " (frames_done); start a new one from the last good frame");
  const Skeleton& skel = st.skel;
  const std::vector<Target>& targets = st.targets;
  const Options& opt = st.opt;
  Problem& P = st.P;
  const int k = static_cast<int>(targets.size());
  const int n = skel.bone_count();
  // basis0 starts the first frame, or without warm starts every frame given no poses.
  if (poses.empty() && !st.basis0_checked && (st.done == 0 || !opt.warm_start)) {
    require_pose_in_range(P, opt, st.basis0, "basis0");
    st.basis0_checked = true;
  }
  detail::require(positions.size() % k == 0, "positions must hold frames x targets goals");
  const int frames = static_cast<int>(positions.size() / k);
  detail::require(rotations.empty() || rotations.size() == positions.size(),
                  "rotations must be empty or hold frames x targets matrices");
  for (size_t i = 0; i < positions.size(); ++i) {
    const auto at = [&](const char* what) {
      return what + ("[" + std::to_string(i / k) + ", " + std::to_string(i % k) + "]");
    };
    detail::require_magnitude(positions[i], [&] { return at("positions"); });
    if (rotations.empty() || !targets[i % k].use_rotation) continue;
    detail::require_rotation(rotations[i], [&] { return at("rotations"); });
  }

  detail::require(poses.empty() || poses.size() == static_cast<size_t>(frames) * n,
                  "poses must be empty or hold frames x bones matrices");
  for (int f = 0; f < static_cast<int>(poses.size()) / std::max(n, 1); ++f) {
    const Mat4List frame(poses.begin() + static_cast<long>(f) * n, poses.begin() + static_cast<long>(f + 1) * n);
    check_basis(skel, frame, ("poses[" + std::to_string(f) + "]").c_str());
    require_pose_in_range(P, opt, frame, "poses[" + std::to_string(f) + "]");
    try {  // what the frame's start would throw, before any frame, naming the caller's targets
      st.G->check_scales(frame);
    } catch (const std::invalid_argument& e) {
      throw std::invalid_argument("poses[" + std::to_string(f) + "]: " + e.what());
    }
  }
  SequenceResult s;
  s.frames = frames, s.bones = n, s.targets = k;
  if (!basis_rows) s.basis.resize(static_cast<size_t>(frames) * n);
  s.residuals.resize(static_cast<size_t>(frames) * k);
  s.rotation_residuals.resize(s.residuals.size());
  s.target_converged.resize(s.residuals.size());
  s.iterations.resize(frames);
  s.converged.resize(frames);
  if (st.meter) s.turn_bones = st.meter->size(), s.turns.resize(static_cast<size_t>(frames) * s.turn_bones);
  const Result& r = st.whole.r;
  st.broken = true;  // until the frames are through: a throw below leaves the Problems mid-frame
  if (!st.lanes.empty()) {
    st.solve_lanes(positions, rotations, poses, frames, s, basis_rows);
    st.broken = false;
    return s;
  }
  for (int f = 0; f < frames; ++f, ++st.done) {
    st.step(st.whole, f, st.done, positions, rotations, poses);
    if (basis_rows)
      for (int b = 0; b < n; ++b)
        Eigen::Map<RowMat4>(basis_rows + 16 * (static_cast<size_t>(f) * n + b)) = r.basis[b];
    else
      std::copy(r.basis.begin(), r.basis.end(), s.basis.begin() + static_cast<long>(f) * n);
    std::copy(r.residuals.begin(), r.residuals.end(), s.residuals.begin() + static_cast<long>(f) * k);
    std::copy(r.rotation_residuals.begin(), r.rotation_residuals.end(),
              s.rotation_residuals.begin() + static_cast<long>(f) * k);
    std::copy(r.target_converged.begin(), r.target_converged.end(),
              s.target_converged.begin() + static_cast<long>(f) * k);
    s.iterations[f] = r.iterations;
    s.converged[f] = r.converged;
    if (st.meter) st.measure(r.basis, s.turns.data() + static_cast<size_t>(f) * s.turn_bones);
  }
  st.broken = false;
  return s;
}

SequenceResult solve_sequence(const Skeleton& skel, const Mat4List& basis0, const std::vector<Target>& targets,
                              const std::vector<Vec3>& positions, const std::vector<Mat3>& rotations,
                              const Options& opt, const Mat4List& poses) {
  return SequenceSolver(skel, basis0, targets, opt).solve(positions, rotations, poses);
}

}  // namespace pinvik
