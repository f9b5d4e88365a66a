// pinvik_core.Skeleton: the bone tree, its IK settings and forward kinematics.
#include <pybind11/stl.h>

#include "convert.hpp"
#include "pinvik/fk.hpp"
#include "pinvik/turns.hpp"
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

const char* const kScaleNames[] = {"FULL", "FIX_SHEAR", "ALIGNED", "AVERAGE", "NONE", "NONE_LEGACY"};

InheritScale scale_mode(const std::string& name) {
  for (int i = 0; i < 6; ++i)
    if (name == kScaleNames[i]) return static_cast<InheritScale>(i);
  throw py::value_error("inherit_scale must be one of 'FULL', 'FIX_SHEAR', 'ALIGNED', 'AVERAGE', 'NONE', "
                        "'NONE_LEGACY', not '" + name + "'");
}

void check_bone(const Skeleton& s, int bone) {
  if (bone < 0 || bone >= s.bone_count())
    throw py::value_error("bone " + std::to_string(bone) + " is out of range [0, " + std::to_string(s.bone_count()) + ")");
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
          "set_inheritance",
          [](Skeleton& s, int bone, bool inherit_rotation, const std::string& inherit_scale, bool local_location) {
            check_bone(s, bone);
            s.set_inheritance(bone, Inheritance{inherit_rotation, scale_mode(inherit_scale), local_location});
          },
          py::arg("bone"), py::arg("inherit_rotation") = true, py::arg("inherit_scale") = "FULL",
          py::arg("local_location") = true,
          "Blender's Bone.use_inherit_rotation, Bone.inherit_scale and Bone.use_local_location.")
      .def(
          "get_inheritance",
          [](const Skeleton& s, int bone) {
            check_bone(s, bone);
            const Inheritance& h = s.inheritance(bone);
            py::dict d;
            d["inherit_rotation"] = h.rotation;
            d["inherit_scale"] = kScaleNames[static_cast<int>(h.scale)];
            d["local_location"] = h.local_location;
            return d;
          },
          py::arg("bone"), "How one bone inherits from its parent, as a dict.")
      .def(
          "basis_from_pose",
          [](const Skeleton& s, const py::handle& pose, const std::vector<int>& bones) {
            const py::ssize_t n = s.bone_count();
            FloatArray a = as_float_array(pose, "pose");
            const bool many = a.ndim() == 4;
            const std::string shapes = "(" + std::to_string(n) + ", 4, 4) or (frames, " + std::to_string(n) + ", 4, 4)";
            if (!many) {
              require_shape(a, {n, 4, 4}, "pose", shapes);
              a = a.reshape({py::ssize_t{1}, n, py::ssize_t{4}, py::ssize_t{4}});
            }
            require_shape(a, {-1, n, 4, 4}, "pose", shapes);
            for (int b : bones) check_bone(s, b);
            const py::ssize_t frames = a.shape(0), m = static_cast<py::ssize_t>(bones.size());
            const Mat4List all = to_mat4_list(a.reshape({frames * n, py::ssize_t{4}, py::ssize_t{4}}), "pose", -1);
            Mat4List out(static_cast<size_t>(frames * m));
            for (py::ssize_t f = 0; f < frames; ++f)
              for (py::ssize_t j = 0; j < m; ++j) {
                const int b = bones[j], p = s.parent(b);
                const ParentFrame fr = s.frame(b, p < 0 ? nullptr : &all[f * n + p]);
                const Mat4 basis = basis_in_frame(fr, all[f * n + b]);
                if (!basis.allFinite())
                  throw py::value_error("bone " + std::to_string(b) + " has a singular frame in pose[" +
                                        std::to_string(f) + "] (a scale of 0 above it?)");
                out[f * m + j] = basis;
              }
            return many ? from_mat4_list(out, {frames, m}) : from_mat4_list(out, {m});
          },
          py::arg("pose"), py::arg("bones"),
          "matrix_basis of `bones` that gives PoseBone.matrix `pose` (n,4,4) or (F,n,4,4) under their parents' "
          "poses, each bone as it inherits: what keys, drivers or constraints made of a bone becomes a basis.")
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
          "PoseBone.matrix of every bone from matrix_basis: (n,4,4) -> (n,4,4), or (F,n,4,4) -> (F,n,4,4).")
      .def(
          "frame_turns",
          [](const Skeleton& s, const py::handle& basis, const std::vector<int>& bones, const std::vector<int>& anchors) {
            const py::ssize_t n = s.bone_count();
            FloatArray a = as_float_array(basis, "basis");
            require_shape(a, {-1, n, 4, 4}, "basis", "(frames, " + std::to_string(n) + ", 4, 4)");
            const py::ssize_t frames = a.shape(0);
            if (frames < 1) throw py::value_error("basis must hold at least one frame");
            const Mat4List all = to_mat4_list(a.reshape({frames * n, py::ssize_t{4}, py::ssize_t{4}}), "basis", -1);
            std::vector<double> turns;
            {
              py::gil_scoped_release release;
              turns = anchored_turns(s, all, static_cast<int>(frames), bones, anchors);
            }
            return from_vec(turns, {frames - 1, static_cast<py::ssize_t>(bones.size())});
          },
          py::arg("basis"), py::arg("bones"), py::arg("anchors"),
          "(F-1, len(bones)) angle in radians each of `bones` turns from one frame to the next in the space of "
          "its anchor bone (anchors[i], -1: the armature), the poses by FK of basis (F,n,4,4).");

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
