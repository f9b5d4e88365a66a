// pinvik_core.rotation_channels, basis_scales and frame_turns: baked bases as key values.
#include <pybind11/stl.h>

#include "convert.hpp"
#include "pinvik/channels.hpp"

namespace py = pybind11;
using namespace pinvik;
using namespace pinvik::py_convert;

namespace {

// The matrices of `bones` (all when None) out of basis (frames, n, 4, 4), frame-major; frames, bones.
Mat4List selected(const py::handle& basis, const py::handle& bones, py::ssize_t& frames, py::ssize_t& m) {
  FloatArray a = as_float_array(basis, "basis");
  require_shape(a, {-1, -1, 4, 4}, "basis", "(frames, bones, 4, 4)");
  frames = a.shape(0);
  const py::ssize_t n = a.shape(1);
  if (frames == 0) throw py::value_error("basis holds no frames");
  std::vector<py::ssize_t> which;
  if (bones.is_none()) {
    for (py::ssize_t b = 0; b < n; ++b) which.push_back(b);
  } else {
    if (!py::isinstance<py::iterable>(bones)) throw py::value_error("bones must be a sequence of bone indices or None");
    for (const py::handle& h : bones) {
      py::ssize_t b;
      try {
        b = py::cast<py::ssize_t>(h);
      } catch (const py::cast_error&) {
        throw py::value_error("bones must hold bone indices (integers), not " + std::string(py::repr(h)));
      }
      if (b < 0 || b >= n)
        throw py::value_error("bones: " + std::to_string(b) + " is out of range [0, " + std::to_string(n) + ")");
      which.push_back(b);
    }
  }
  m = static_cast<py::ssize_t>(which.size());
  Mat4List out(static_cast<size_t>(frames * m));
  const double* p = a.data();
  for (py::ssize_t f = 0; f < frames; ++f)
    for (py::ssize_t j = 0; j < m; ++j) {
      Mat4& M = out[f * m + j];
      M = Eigen::Map<const RowMat4>(p + 16 * (f * n + which[j]));
      if (!M.allFinite())
        throw py::value_error("basis[" + std::to_string(f) + ", " + std::to_string(which[j]) + "] is not finite");
    }
  return out;
}

}  // namespace

void bind_channels(py::module_& m) {
  m.def(
      "rotation_channels",
      [](const py::handle& basis, const py::handle& bones, const std::string& mode, const py::handle& previous) {
        py::ssize_t frames, count;
        const Mat4List all = selected(basis, bones, frames, count);
        const RotationMode how = parse_rotation_mode(mode);
        const py::ssize_t C = channel_count(how);
        std::vector<double> before;
        if (!previous.is_none()) {
          FloatArray p = as_float_array(previous, "previous");
          require_shape(p, {count, C}, "previous", "(" + std::to_string(count) + ", " + std::to_string(C) + ")");
          before.assign(p.data(), p.data() + p.size());
          for (double v : before)
            if (!std::isfinite(v)) throw py::value_error("previous is not finite");
        }
        py::gil_scoped_release release;
        std::vector<double> values = rotation_channels(all, static_cast<int>(frames), how, before);
        py::gil_scoped_acquire acquire;
        return from_vec(values, {frames, count, C});
      },
      py::arg("basis"), py::arg("bones") = py::none(), py::arg("mode") = "QUATERNION", py::arg("previous") = py::none(),
      "(frames, bones, C) rotation channel values of basis[:, bones] in Blender's rotation `mode`, continuous "
      "across frames from `previous` (bones, C): quaternions sign-continuous, Euler angles unwrapped.");
  m.def(
      "basis_scales",
      [](const py::handle& basis, const py::handle& bones) {
        py::ssize_t frames, count;
        const Mat4List all = selected(basis, bones, frames, count);
        return from_vec(basis_scales(all), {frames, count, 3});
      },
      py::arg("basis"), py::arg("bones") = py::none(),
      "(frames, bones, 3) scales of basis[:, bones]: column lengths, negated on a negative determinant.");
  m.def(
      "frame_turns",
      [](const py::handle& basis, const py::handle& bones) {
        py::ssize_t frames, count;
        const Mat4List all = selected(basis, bones, frames, count);
        return from_vec(frame_turns(all, static_cast<int>(frames)), {frames - 1, count});
      },
      py::arg("basis"), py::arg("bones") = py::none(),
      "(frames - 1, bones) angle in radians each bone of basis[:, bones] turns from one frame to the next.");
}
