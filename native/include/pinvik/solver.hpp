// The IK entry points: one pose (solve) or a whole frame sequence (solve_sequence).
#pragma once
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "pinvik/skeleton.hpp"
#include "pinvik/target.hpp"

namespace pinvik {

enum class Method { Pinv, Dls, Analytic, Lm };
Method parse_method(const std::string& name);  // "pinv", "dls", "analytic", "lm"
const char* method_name(Method m);

struct Options {
  Method method = Method::Dls;
  int max_iterations = 100;
  double tolerance = 1e-5;           // position error, armature units
  double rotation_tolerance = 1e-5;  // radians
  double damping = 1e-3;             // smallest DLS damping (lambda^2 = damping^2 + 0.1 error^2) / LM start
  double step = 1.0;                 // first alpha of every iteration; halved while the error grows
  int max_halvings = 12;
  double max_step = 1.0;             // largest change of one DOF per iteration (rad; chain lengths for location)
  // Null-space secondary objective H = sum beta_i (theta_i - theta0_i)^2, scaled by rest_weight (0 = off).
  // theta0 comes from `preferred` (a basis per bone; empty = rest pose), beta from `beta`
  // (3 per bone: x, y, z; empty = 1 / (1 - stiffness)).
  double rest_weight = 0.0;
  Mat4List preferred;
  std::vector<double> beta;
  bool use_stretch = true;           // bones with ik stretch > 0 may scale (uniformly, as in Blender)
  bool root_translation = false;     // a root bone in a chain may also translate
  // Restarts when a solve does not converge and some target that missed is within its own chain's
  // reach: seeded (deterministic) starts around the seed, widening with each; of the solutions that
  // converge, the nearest the seed (sum over DOFs of beta * dtheta^2) wins. 0 turns them off.
  // Should targets still miss, those that cannot reach are set aside and the others solved without
  // them; the ones set aside then get as near as they can in the null space of the others.
  int restarts = 20;
  std::uint64_t seed = 0;
  // Most iterations one solve (one frame of a sequence) spends over its first run and all restarts:
  // what bounds a call's cost, however many restarts are asked for.
  int iteration_budget = 10000;
  // Most work a unit of targets may do beyond its first run (restarts, and solving again with the
  // targets that cannot reach set aside), each iteration counting rows x DOFs of the unit (a 6D goal on
  // a 7-DOF chain: 42). That pays off on small chains with local minima; on a large tree one iteration
  // costs as much as a thousand of those, and this keeps its extra cost near a small chain's (about
  // 50 ms here) rather than many times its first run. 0 leaves the first run alone.
  double restart_budget = 2e6;
  // Solve the independent groups (see independent_groups) each as its own problem, and within a group
  // the units that share no bone upstream first (see Problem::solve_order). false solves every target
  // as one system, as PinvIK did before groups: what the split saves, for the benchmarks.
  bool split_groups = true;
  // SequenceSolver: with two or more independent groups, each group's frames are solved on their own,
  // side by side on up to this many threads (0: one per core, 1: every frame's groups one after the
  // other). A group never reads another's bones, so the bits are those of one thread. Without warm
  // starts (below) every frame is its own solve, and the threads take blocks of frames instead.
  int threads = 0;
  // SequenceSolver: where each frame starts. true: from the previous frame's result, its angles kept
  // (the fewest steps; but a chain with more DOFs than its goals ask for drifts in what they leave
  // free, the path it took deciding a knee's swivel or a bone's twist). false: from the frame's own
  // pose (poses[f], else basis0), as Blender's IK starts from the keyed pose: each frame is what
  // solve() gives on its own, whatever frames came before.
  bool warm_start = true;
};

struct Result {
  Mat4List basis;
  std::vector<double> residuals;           // per target, armature units
  std::vector<double> rotation_residuals;  // per target, radians (0 when position only)
  std::vector<char> target_converged;      // per target: within tolerance (a target of weight 0 always)
  int iterations = 0;                      // summed over the independent groups and their restarts
  bool converged = false;                  // every target
};

struct SequenceResult {
  int frames = 0, bones = 0, targets = 0;
  Mat4List basis;                          // frames * bones, frame-major (empty when written elsewhere)
  std::vector<double> residuals;           // frames * targets
  std::vector<double> rotation_residuals;  // frames * targets
  std::vector<char> target_converged;      // frames * targets
  std::vector<int> iterations;             // frames
  std::vector<char> converged;             // frames
  // With SequenceSolver::track_turns: frames * its bones, each bone's turn from the frame solved before
  // (0 on the solver's first frame); empty otherwise.
  std::vector<double> turns;
  int turn_bones = 0;
};

// Targets are solved in independent groups: two targets share a group when their chains share a
// bone that can move, or one's chain moves the other's effector. Each group is its own problem (its
// iterations, convergence, stall test, restarts and budget), bit-identical to solving it alone, so an
// unreachable target never changes another group's result. Within a group, targets whose chains share
// no bone are solved in Blender's order, upstream first: a chain that moves another's effector is
// solved on its own, the other then on its result (Problem::solve_order).
std::vector<std::vector<int>> independent_groups(const Skeleton& skel, const Mat4List& basis,
                                                 const std::vector<Target>& targets, const Options& opt);

// Throws std::invalid_argument naming the argument on bad input; never returns non-finite numbers.
Result solve(const Skeleton& skel, const Mat4List& basis, const std::vector<Target>& targets, const Options& opt);

// positions: frames * targets goals (frame-major); rotations: empty, or frames * targets matrices,
// used for the targets whose use_rotation is set. Each frame starts from the previous frame's solution.
// poses: empty, or frames * bones matrix_basis (frame-major) of each frame: the bones no target moves
// take it as it is (an animated spine under IK arms), the bones the targets move its location and
// scale (an animated squash), their rotation starting from the previous frame's solution.
// Each frame is solved as solve() solves it from the previous frame's result, except that the angles
// the previous frame ended with carry over as they are, where solve() decomposes its basis again and
// gets them back to rounding. The results agree to rounding, but for a solve that ends on a threshold
// (a stall short of an unreachable goal, the rest objective's last gain), which may end a step apart;
// the same call gives the same bits.
SequenceResult solve_sequence(const Skeleton& skel, const Mat4List& basis0, const std::vector<Target>& targets,
                              const std::vector<Vec3>& positions, const std::vector<Mat3>& rotations,
                              const Options& opt, const Mat4List& poses = {});

// solve_sequence in pieces: each solve() goes on from where the last stopped, so the pieces together
// are one solve_sequence over all their frames, bit for bit (a bake cut into chunks for progress and
// cancel bakes what one call would).
class SequenceSolver {
 public:
  SequenceSolver(const Skeleton& skel, const Mat4List& basis0, const std::vector<Target>& targets, const Options& opt);
  ~SequenceSolver();
  SequenceSolver(const SequenceSolver&) = delete;
  SequenceSolver& operator=(const SequenceSolver&) = delete;
  // The next frames: arguments as solve_sequence's, frame indices in messages counted from this piece.
  // Bad input found before the first frame changes nothing (every pose is checked then, also for scales
  // that leave a chain of the units it solves in without an exact Jacobian); a frame that throws (a
  // start refused: poses[f][bone]) stops the solver (every later call refuses), and frames_done() then
  // counts the frames before it. With `basis_rows`, each
  // frame's bases go there instead of into the result's `basis` (left empty): frames x bones row-major
  // 4x4 matrices, as a C-ordered (frames, bones, 4, 4) array holds them (no copy of a large rig's every
  // bone on every frame on its way to the caller).
  SequenceResult solve(const std::vector<Vec3>& positions, const std::vector<Mat3>& rotations,
                       const Mat4List& poses = {}, double* basis_rows = nullptr);
  int frames_done() const;
  // From the next frame on, measure how far `bones` turn from frame to frame in their anchors' space
  // (TurnMeter; anchors[i] -1 for the armature) on the poses the solve has just computed: a bake's pop
  // count without FK of every frame again. Validates them, naming them. Unlike anchored_turns it does
  // not refuse poses beyond 1e15 (the solve keeps them finite; a pop count is all they feed).
  void track_turns(const std::vector<int>& bones, const std::vector<int>& anchors);
  const Skeleton& skeleton() const;
  int target_count() const;

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace pinvik
