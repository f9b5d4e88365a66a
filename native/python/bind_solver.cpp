// pinvik_core.Target, Options, solve, solve_sequence and SequenceSolver.
#include <pybind11/stl.h>

#include "convert.hpp"
#include "pinvik/solver.hpp"

namespace py = pybind11;
using namespace pinvik;
using namespace pinvik::py_convert;

namespace {

py::object rotation_of(const Target& t) {
  if (!t.use_rotation) return py::none();
  py::array_t<double> out({3, 3});
  Eigen::Map<RowMat3>(out.mutable_data()) = t.rotation;
  return out;
}

void set_rotation(Target& t, const py::handle& r) {
  t.use_rotation = !r.is_none();
  if (t.use_rotation) t.rotation = to_mat3(r, "rotation");
}

py::array_t<double> vec3_array(const Vec3& v) {
  py::array_t<double> out(3);
  std::copy(v.data(), v.data() + 3, out.mutable_data());
  return out;
}

// A sequence's per-frame input, checked for shape: positions (F,k,3), rotations (F,k,3,3) or None, poses
// (F,n,4,4) or None.
struct FrameGoals {
  std::vector<Vec3> positions;
  std::vector<Mat3> rotations;
  Mat4List poses;
};

FrameGoals to_frame_goals(const Skeleton& skel, py::ssize_t k, const py::handle& positions,
                          const py::handle& rotations, const py::handle& poses) {
  FrameGoals out;
  FloatArray pos = as_float_array(positions, "positions");
  require_shape(pos, {-1, k, 3}, "positions", "(frames, " + std::to_string(k) + ", 3)");
  const py::ssize_t frames = pos.shape(0);
  out.positions.resize(frames * k);
  for (size_t i = 0; i < out.positions.size(); ++i) out.positions[i] = Eigen::Map<const Vec3>(pos.data() + 3 * i);
  if (!rotations.is_none()) {
    FloatArray rot = as_float_array(rotations, "rotations");
    require_shape(rot, {frames, k, 3, 3}, "rotations", "(" + std::to_string(frames) + ", " + std::to_string(k) + ", 3, 3)");
    out.rotations.resize(frames * k);
    for (size_t i = 0; i < out.rotations.size(); ++i) out.rotations[i] = Eigen::Map<const RowMat3>(rot.data() + 9 * i);
  }
  if (!poses.is_none()) {
    FloatArray a = as_float_array(poses, "poses");
    const std::string want = "(" + std::to_string(frames) + ", " + std::to_string(skel.bone_count()) + ", 4, 4)";
    require_shape(a, {frames, skel.bone_count(), 4, 4}, "poses", want);
    out.poses.resize(static_cast<size_t>(frames) * skel.bone_count());
    for (size_t i = 0; i < out.poses.size(); ++i) out.poses[i] = Eigen::Map<const RowMat4>(a.data() + 16 * i);
  }
  return out;
}

std::vector<Target> to_targets(const py::handle& obj) {
  std::vector<Target> out;
  if (!py::isinstance<py::sequence>(obj) || py::isinstance<py::str>(obj))
    throw py::value_error("targets must be a list of pinvik_core.Target");
  for (const py::handle& t : obj) {
    if (!py::isinstance<Target>(t)) throw py::value_error("targets must be a list of pinvik_core.Target");
    out.push_back(t.cast<Target>());
  }
  return out;
}

Options to_options(const py::object& obj) { return obj.is_none() ? Options{} : obj.cast<Options>(); }

py::object preferred_of(const Options& o) {
  if (o.preferred.empty()) return py::none();
  return from_mat4_list(o.preferred, {static_cast<py::ssize_t>(o.preferred.size())});
}

}  // namespace

void bind_solver(py::module_& m) {
  py::class_<Target>(m, "Target", "A goal for one effector bone's tail (or head), optionally with a rotation.")
      .def(py::init([](int bone, const py::handle& position, const py::handle& rotation, double weight,
                       double rotation_weight, int chain, bool use_tail, const py::handle& pole, double pole_angle,
                       int priority) {
             Target t;
             t.bone = bone;
             t.position = to_vec3(position, "position");
             set_rotation(t, rotation);
             t.weight = weight;
             t.rotation_weight = rotation_weight;
             t.chain = chain;
             t.use_tail = use_tail;
             t.use_pole = !pole.is_none();
             if (t.use_pole) t.pole = to_vec3(pole, "pole");
             t.pole_angle = pole_angle;
             t.priority = priority;
             return t;
           }),
           py::arg("bone"), py::arg("position"), py::arg("rotation") = py::none(), py::arg("weight") = 1.0,
           py::arg("rotation_weight") = 1.0, py::arg("chain") = 0, py::arg("use_tail") = true,
           py::arg("pole") = py::none(), py::arg("pole_angle") = 0.0, py::arg("priority") = 0)
      .def_readwrite("bone", &Target::bone)
      .def_property(
          "position", [](const Target& t) { return vec3_array(t.position); },
          [](Target& t, const py::handle& p) { t.position = to_vec3(p, "position"); })
      .def_property("rotation", &rotation_of, &set_rotation)
      .def_readwrite("weight", &Target::weight)
      .def_readwrite("rotation_weight", &Target::rotation_weight)
      .def_readwrite("chain", &Target::chain)
      .def_readwrite("use_tail", &Target::use_tail)
      .def_property(
          "pole", [](const Target& t) -> py::object { return t.use_pole ? py::object(vec3_array(t.pole)) : py::none(); },
          [](Target& t, const py::handle& p) {
            t.use_pole = !p.is_none();
            if (t.use_pole) t.pole = to_vec3(p, "pole");
          })
      .def_readwrite("pole_angle", &Target::pole_angle)
      .def_readwrite("priority", &Target::priority)
      .def("__repr__", [](const Target& t) {
        return "Target(bone=" + std::to_string(t.bone) + ", chain=" + std::to_string(t.chain) +
               (t.use_rotation ? ", rotation" : "") + ")";
      });

  py::class_<Options>(m, "Options", "Solver settings; every field is also a keyword of the constructor.")
      .def(py::init([](const std::string& method, int max_iterations, double tolerance, double rotation_tolerance,
                       double damping, double step, int max_halvings, double max_step, double rest_weight,
                       const py::handle& preferred, const py::handle& beta, bool use_stretch, bool root_translation,
                       int restarts, std::uint64_t seed, int iteration_budget,
                       double restart_budget, bool split_groups, int threads, bool warm_start) {
             Options o;
             o.method = parse_method(method);
             o.max_iterations = max_iterations;
             o.tolerance = tolerance;
             o.rotation_tolerance = rotation_tolerance;
             o.damping = damping;
             o.step = step;
             o.max_halvings = max_halvings;
             o.max_step = max_step;
             o.rest_weight = rest_weight;
             if (!preferred.is_none()) o.preferred = to_mat4_list(preferred, "preferred", -1);
             if (!beta.is_none()) {
               FloatArray b = as_float_array(beta, "beta");
               require_shape(b, {-1, 3}, "beta", "(n, 3)");
               o.beta.assign(b.data(), b.data() + b.size());
             }
             o.use_stretch = use_stretch;
             o.root_translation = root_translation;
             o.restarts = restarts;
             o.seed = seed;
             o.iteration_budget = iteration_budget;
             o.restart_budget = restart_budget;
             o.split_groups = split_groups;
             o.threads = threads;
             o.warm_start = warm_start;
             return o;
           }),
           py::arg("method") = "dls", py::arg("max_iterations") = 100, py::arg("tolerance") = 1e-5,
           py::arg("rotation_tolerance") = 1e-5, py::arg("damping") = 1e-3, py::arg("step") = 1.0,
           py::arg("max_halvings") = 12, py::arg("max_step") = 1.0, py::arg("rest_weight") = 0.0,
           py::arg("preferred") = py::none(), py::arg("beta") = py::none(), py::arg("use_stretch") = true,
           py::arg("root_translation") = false, py::arg("restarts") = 20, py::arg("seed") = 0,
           py::arg("iteration_budget") = 10000, py::arg("restart_budget") = 2e6, py::arg("split_groups") = true,
           py::arg("threads") = 0, py::arg("warm_start") = true)
      .def_property(
          "method", [](const Options& o) { return std::string(method_name(o.method)); },
          [](Options& o, const std::string& s) { o.method = parse_method(s); })
      .def_readwrite("max_iterations", &Options::max_iterations)
      .def_readwrite("tolerance", &Options::tolerance)
      .def_readwrite("rotation_tolerance", &Options::rotation_tolerance)
      .def_readwrite("damping", &Options::damping)
      .def_readwrite("step", &Options::step)
      .def_readwrite("max_halvings", &Options::max_halvings)
      .def_readwrite("max_step", &Options::max_step)
      .def_readwrite("rest_weight", &Options::rest_weight)
      .def_property_readonly("preferred", &preferred_of)
      .def_readwrite("use_stretch", &Options::use_stretch)
      .def_readwrite("root_translation", &Options::root_translation)
      .def_readwrite("restarts", &Options::restarts)
      .def_readwrite("seed", &Options::seed)
      .def_readwrite("iteration_budget", &Options::iteration_budget)
      .def_readwrite("restart_budget", &Options::restart_budget)
      .def_readwrite("split_groups", &Options::split_groups)
      .def_readwrite("threads", &Options::threads)
      .def_readwrite("warm_start", &Options::warm_start);

  py::class_<Result>(m, "Result", "One solved pose.")
      .def_property_readonly("basis",
                             [](const Result& r) {
                               return from_mat4_list(r.basis, {static_cast<py::ssize_t>(r.basis.size())});
                             })
      .def_property_readonly("residuals",
                             [](const Result& r) {
                               return from_vec(r.residuals, {static_cast<py::ssize_t>(r.residuals.size())});
                             })
      .def_property_readonly("rotation_residuals",
                             [](const Result& r) {
                               return from_vec(r.rotation_residuals,
                                               {static_cast<py::ssize_t>(r.rotation_residuals.size())});
                             })
      .def_property_readonly("target_converged",
                             [](const Result& r) {
                               py::array_t<bool> out(static_cast<py::ssize_t>(r.target_converged.size()));
                               std::copy(r.target_converged.begin(), r.target_converged.end(), out.mutable_data());
                               return out;
                             })
      .def_readonly("iterations", &Result::iterations)
      .def_readonly("converged", &Result::converged);

  py::class_<SequenceResult>(m, "SequenceResult", "A solved frame sequence, frame-major.", py::dynamic_attr())
      .def_property_readonly(
          "basis",
          [](py::object self) -> py::object {
            const SequenceResult& s = self.cast<const SequenceResult&>();
            // Solved into SequenceSolver.solve's `out`: kept in the result's __dict__ (why it has one).
            const py::dict own = self.attr("__dict__");
            if (own.contains("_out")) return own["_out"];
            // A read-only view of the solver's own matrices (Eigen's column-major 4x4s, by strides):
            // no copy of every bone on every frame; it keeps the result alive.
            const py::ssize_t d = sizeof(double);
            py::array out(py::dtype::of<double>(), {py::ssize_t{s.frames}, py::ssize_t{s.bones}, py::ssize_t{4}, py::ssize_t{4}},
                          {s.bones * 16 * d, 16 * d, d, 4 * d}, s.basis.empty() ? nullptr : s.basis.front().data(), self);
            out.attr("setflags")(py::arg("write") = false);
            return out;
          },
          "(frames, bones, 4, 4) matrix_basis per frame and bone: a read-only view (copy it to change it), or "
          "SequenceSolver.solve's `out` when the bases were written there")
      .def_property_readonly("residuals", [](const SequenceResult& s) { return from_vec(s.residuals, {s.frames, s.targets}); })
      .def_property_readonly(
          "rotation_residuals",
          [](const SequenceResult& s) { return from_vec(s.rotation_residuals, {s.frames, s.targets}); })
      .def_property_readonly("iterations",
                             [](const SequenceResult& s) {
                               py::array_t<int> out(s.frames);
                               std::copy(s.iterations.begin(), s.iterations.end(), out.mutable_data());
                               return out;
                             })
      .def_property_readonly("converged",
                             [](const SequenceResult& s) {
                               py::array_t<bool> out(s.frames);
                               std::copy(s.converged.begin(), s.converged.end(), out.mutable_data());
                               return out;
                             })
      .def_property_readonly("turns",
                             [](const SequenceResult& s) { return from_vec(s.turns, {s.frames, s.turn_bones}); })
      .def_property_readonly("target_converged", [](const SequenceResult& s) {
        py::array_t<bool> out({s.frames, s.targets});
        std::copy(s.target_converged.begin(), s.target_converged.end(), out.mutable_data());
        return out;
      });

  m.def(
      "independent_groups",
      [](const Skeleton& skel, const py::handle& basis, const py::handle& targets, const py::object& options) {
        const Mat4List b = to_mat4_list(basis, "basis", skel.bone_count());
        return independent_groups(skel, b, to_targets(targets), to_options(options));
      },
      py::arg("skeleton"), py::arg("basis"), py::arg("targets"), py::arg("options") = py::none(),
      "The targets' indices in groups that cannot affect each other, each solved on its own.");

  m.def(
      "solve",
      [](const Skeleton& skel, const py::handle& basis, const py::handle& targets, const py::object& options) {
        const Mat4List b = to_mat4_list(basis, "basis", skel.bone_count());
        const std::vector<Target> t = to_targets(targets);
        const Options o = to_options(options);
        py::gil_scoped_release release;
        return solve(skel, b, t, o);
      },
      py::arg("skeleton"), py::arg("basis"), py::arg("targets"), py::arg("options") = py::none(),
      "Solve one pose; basis (n,4,4) is matrix_basis per bone and the starting point.");

  m.def(
      "solve_sequence",
      [](const Skeleton& skel, const py::handle& basis0, const py::handle& targets, const py::handle& positions,
         const py::handle& rotations, const py::object& options, const py::handle& poses) {
        const Mat4List b = to_mat4_list(basis0, "basis0", skel.bone_count());
        const std::vector<Target> t = to_targets(targets);
        const FrameGoals goals = to_frame_goals(skel, static_cast<py::ssize_t>(t.size()), positions, rotations, poses);
        const Options o = to_options(options);
        py::gil_scoped_release release;
        return solve_sequence(skel, b, t, goals.positions, goals.rotations, o, goals.poses);
      },
      py::arg("skeleton"), py::arg("basis0"), py::arg("targets"), py::arg("positions"),
      py::arg("rotations") = py::none(), py::arg("options") = py::none(), py::arg("poses") = py::none(),
      "Solve F frames of goals in one call, each frame warm-started from the previous one (with "
      "options.warm_start False: from its own pose, as solve() of that frame alone); poses (F,n,4,4), "
      "when given, is each frame's matrix_basis: the bones no target moves follow it, the others take its "
      "location and scale.");

  // The solver keeps its own copy of the skeleton, targets and options: nothing Python holds can change it.
  py::class_<SequenceSolver>(m, "SequenceSolver")
      .def(py::init([](const Skeleton& skel, const py::handle& basis0, const py::handle& targets,
                       const py::object& options) {
             const Mat4List b = to_mat4_list(basis0, "basis0", skel.bone_count());
             return std::make_unique<SequenceSolver>(skel, b, to_targets(targets), to_options(options));
           }),
           py::arg("skeleton"), py::arg("basis0"), py::arg("targets"), py::arg("options") = py::none())
      .def(
          "solve",
          [](SequenceSolver& self, const py::handle& positions, const py::handle& rotations, const py::handle& poses,
             const py::handle& out) -> py::object {
            const FrameGoals goals = to_frame_goals(self.skeleton(), self.target_count(), positions, rotations, poses);
            const py::ssize_t frames = static_cast<py::ssize_t>(goals.positions.size()) / self.target_count();
            double* rows = out.is_none() ? nullptr
                                         : writable_float_array(out, "out", {frames, self.skeleton().bone_count(), 4, 4});
            // The GIL stays held: it keeps two Python threads from solving on one state (or writing one out) at once.
            py::object result = py::cast(self.solve(goals.positions, goals.rotations, goals.poses, rows));
            if (rows) result.attr("__dict__")["_out"] = out;
            return result;
          },
          py::arg("positions"), py::arg("rotations") = py::none(), py::arg("poses") = py::none(),
          py::arg("out") = py::none(),
          "The next F frames, going on from the last frame solved: the pieces together give one "
          "solve_sequence's bits. With `out` (a writeable C-contiguous float64 (F, n, 4, 4) array) the bases "
          "are written there, and the result's basis is `out`. Should a frame throw, frames_done tells how many "
          "rows of `out` hold results; with groups side by side the rows after them may be partly written.")
      .def("track_turns", &SequenceSolver::track_turns, py::arg("bones"), py::arg("anchors"),
           "From the next frame on, each result's turns (F, len(bones)): how far each bone turns from the frame "
           "solved before in its anchor's space (anchors[i], -1: the armature), as Skeleton.frame_turns measures "
           "it; 0 on the solver's first frame.")
      .def_property_readonly("frames_done", &SequenceSolver::frames_done);
}
