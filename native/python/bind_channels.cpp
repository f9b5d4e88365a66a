// pinvik_core.rotation_channels, basis_scales and frame_turns: baked bases as key values.
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>

#include "convert.hpp"
#include "pinvik/channels.hpp"

namespace py = pybind11;
using namespace pinvik;
using namespace pinvik::py_convert;

namespace {

// basis (frames, n, 4, 4) as BasisRows of `bones` (all when None), read in place: `a` keeps the
// (possibly converted) array alive while the rows are read.
BasisRows selected(const py::handle& basis, const py::handle& bones, FloatArray& a) {
  a = as_float_array(basis, "basis");
  require_shape(a, {-1, -1, 4, 4}, "basis", "(frames, bones, 4, 4)");
  BasisRows rows;
  rows.frames = static_cast<int>(a.shape(0));
  rows.stride = static_cast<int>(a.shape(1));
  rows.rows = a.data();
  if (rows.frames == 0) throw py::value_error("basis holds no frames");
  const py::ssize_t n = a.shape(1);
  if (bones.is_none()) {
    for (int b = 0; b < n; ++b) rows.bones.push_back(b);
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
      rows.bones.push_back(static_cast<int>(b));
    }
  }
  for (int f = 0; f < rows.frames; ++f)
    for (int b : rows.bones) {
      if (!Eigen::Map<const RowMat4>(rows.rows + 16 * (static_cast<size_t>(f) * rows.stride + b))
               .allFinite())
        throw py::value_error("basis[" + std::to_string(f) + ", " + std::to_string(b) + "] is not finite");
    }
  return rows;
}

}  // namespace

void bind_channels(py::module_& m) {
  m.def(
      "rotation_channels",
      [](const py::handle& basis, const py::handle& bones, const std::string& mode, const py::handle& previous) {
        FloatArray a;
        const BasisRows rows = selected(basis, bones, a);
        const py::ssize_t frames = rows.frames, count = rows.count();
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
        py::array_t<double> out({frames, count, C});
        double* o = out.mutable_data();
        rotation_channels(rows, how, before, o);  // the GIL held: basis is read in place, no thread may change it
        return out;
      },
      py::arg("basis"), py::arg("bones") = py::none(), py::arg("mode") = "QUATERNION", py::arg("previous") = py::none(),
      "(frames, bones, C) rotation channel values of basis[:, bones] in Blender's rotation `mode`, continuous "
      "across frames from `previous` (bones, C): quaternions sign-continuous, Euler angles unwrapped.");
  m.def(
      "basis_scales",
      [](const py::handle& basis, const py::handle& bones) {
        FloatArray a;
        const BasisRows rows = selected(basis, bones, a);
        py::array_t<double> out({py::ssize_t{rows.frames}, py::ssize_t{rows.count()}, py::ssize_t{3}});
        double* o = out.mutable_data();
        basis_scales(rows, o);  // the GIL held, as above
        return out;
      },
      py::arg("basis"), py::arg("bones") = py::none(),
      "(frames, bones, 3) scales of basis[:, bones]: column lengths, negated on a negative determinant.");
  m.def(
      "frame_turns",
      [](const py::handle& basis, const py::handle& bones) {
        FloatArray a;
        const BasisRows rows = selected(basis, bones, a);
        py::array_t<double> out({py::ssize_t{rows.frames - 1}, py::ssize_t{rows.count()}});
        double* o = out.mutable_data();
        frame_turns(rows, o);  // the GIL held, as above
        return out;
      },
      py::arg("basis"), py::arg("bones") = py::none(),
      "(frames - 1, bones) angle in radians each bone of basis[:, bones] turns from one frame to the next.");
}
