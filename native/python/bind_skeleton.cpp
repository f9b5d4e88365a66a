// pinvik_core.Skeleton: the bone tree, its IK settings and forward kinematics.
#include <pybind11/stl.h>

#include "convert.hpp"
#include "pinvik/fk.hpp"
#include "pinvik/rotation.hpp"
#include "pinvik/skeleton.hpp"

namespace py = pybind11;
using namespace pinvik;
using namespace pinvik::py_convert;

namespace {

Skeleton make_skeleton(const py::handle& parents, const py::handle& rest, const py::handle& lengths) {
  py::array p = py::array::ensure(parents);
  if (!p || (p.dtype().kind() != 'i' && p.dtype().kind() != 'u'))
    throw py::value_error("parents must be an integer array of shape (n,)");
  require_shape(p, {-1}, "parents", "(n,)");
  const py::ssize_t n = p.shape(0);
  auto pi = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(p);
  std::vector<int> par(n);
  for (py::ssize_t i = 0; i < n; ++i) {
    const long long v = pi.data()[i];
    if (v < -1 || v >= i) throw py::value_error("parents[" + std::to_string(i) + "] = " + std::to_string(v) +
                                                ": must be -1 or the index of an earlier bone (parents before children)");
    par[i] = static_cast<int>(v);
  }
  Mat4List r = to_mat4_list(rest, "rest", n);
  FloatArray l = as_float_array(lengths, "lengths");
  require_shape(l, {n}, "lengths", "(" + std::to_string(n) + ",)");
  return Skeleton(std::move(par), std::move(r), std::vector<double>(l.data(), l.data() + n));
}

}  // namespace

void bind_skeleton(py::module_& m) {
  py::class_<Skeleton>(m, "Skeleton", "Bones in parent-before-child order, in Blender's conventions.")
      .def(py::init(&make_skeleton), py::arg("parents"), py::arg("rest"), py::arg("lengths"),
           "parents int (n,), rest float64 (n,4,4) = Bone.matrix_local, lengths float64 (n,) = Bone.length")
      .def_property_readonly("bone_count", &Skeleton::bone_count)
      .def_property_readonly("parents", [](const Skeleton& s) { return s.parents(); })
      .def(
          "set_ik",
          [](Skeleton& s, int bone, std::array<bool, 3> lock, std::array<bool, 3> use_limit, const py::handle& min,
             const py::handle& max, const py::handle& stiffness, double stretch) {
            JointSettings j;
            j.lock = lock;
            j.use_limit = use_limit;
            j.min = to_vec3(min, "min");
            j.max = to_vec3(max, "max");
            j.stiffness = to_vec3(stiffness, "stiffness");
            j.stretch = stretch;
            s.set_ik(bone, j);
          },
          py::arg("bone"), py::arg("lock") = std::array<bool, 3>{false, false, false},
          py::arg("use_limit") = std::array<bool, 3>{false, false, false},
          py::arg("min") = py::make_tuple(0.0, 0.0, 0.0), py::arg("max") = py::make_tuple(0.0, 0.0, 0.0),
          py::arg("stiffness") = py::make_tuple(0.0, 0.0, 0.0), py::arg("stretch") = 0.0,
          "Blender's lock_ik_*, use_ik_limit_*, ik_min_*, ik_max_* (radians), ik_stiffness_*, ik_stretch.")
      .def(
          "get_ik",
          [](const Skeleton& s, int bone) {
            if (bone < 0 || bone >= s.bone_count())
              throw py::value_error("bone " + std::to_string(bone) + " is out of range");
            const JointSettings& j = s.ik(bone);
            py::dict d;
            d["lock"] = py::make_tuple(j.lock[0], j.lock[1], j.lock[2]);
            d["use_limit"] = py::make_tuple(j.use_limit[0], j.use_limit[1], j.use_limit[2]);
            d["min"] = py::make_tuple(j.min.x(), j.min.y(), j.min.z());
            d["max"] = py::make_tuple(j.max.x(), j.max.y(), j.max.z());
            d["stiffness"] = py::make_tuple(j.stiffness.x(), j.stiffness.y(), j.stiffness.z());
            d["stretch"] = j.stretch;
            return d;
          },
          py::arg("bone"), "The IK settings of one bone as a dict.")
      .def(
          "fk",
          [](const Skeleton& s, const py::handle& basis) {
            const py::ssize_t n = s.bone_count();
            FloatArray a = as_float_array(basis, "basis");
            if (a.ndim() != 4) {  // one pose
              const Mat4List b = to_mat4_list(a, "basis", n);
              return from_mat4_list(forward_kinematics(s, b), {n});
            }
            // Many poses (frames, n, 4, 4) in one call: no Python loop per frame.
            require_shape(a, {-1, n, 4, 4}, "basis", "(n, 4, 4) or (frames, " + std::to_string(n) + ", 4, 4)");
            const py::ssize_t frames = a.shape(0);
            const Mat4List all = to_mat4_list(a.reshape({frames * n, py::ssize_t{4}, py::ssize_t{4}}), "basis", -1);
            Mat4List out(all.size()), one(n), pose;
            {
              py::gil_scoped_release release;
              for (py::ssize_t f = 0; f < frames; ++f) {
                std::copy(all.begin() + f * n, all.begin() + (f + 1) * n, one.begin());
                check_basis(s, one, "basis");
                forward_kinematics(s, one, pose);
                std::copy(pose.begin(), pose.end(), out.begin() + f * n);
              }
            }
            return from_mat4_list(out, {frames, n});
          },
          py::arg("basis"),
          "PoseBone.matrix of every bone from matrix_basis: (n,4,4) -> (n,4,4), or (F,n,4,4) -> (F,n,4,4).");

  m.def(
      "swing_twist",
      [](const py::handle& basis) {
        const Mat4List b = to_mat4_list(basis, "basis", -1);
        py::array_t<double> out({static_cast<py::ssize_t>(b.size()), py::ssize_t{3}});
        double* p = out.mutable_data();
        for (size_t i = 0; i < b.size(); ++i) {
          if (!b[i].allFinite()) throw py::value_error("basis[" + std::to_string(i) + "] contains a non-finite number");
          const Vec3 a = swing_twist_angles(split_basis(b[i]).rotation);
          p[3 * i] = a.x(), p[3 * i + 1] = a.y(), p[3 * i + 2] = a.z();
        }
        return out;
      },
      py::arg("basis"),
      "The (x, y, z) angles the joint limits bound, per basis (n,4,4): rotation = exp([x,0,z]) @ rotY(y).");
}
