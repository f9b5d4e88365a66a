// The one PYBIND11_MODULE: pinvik_core, the native IK solver for Python.
#include <pybind11/pybind11.h>

namespace py = pybind11;

void bind_skeleton(py::module_& m);
void bind_solver(py::module_& m);
void bind_channels(py::module_& m);

PYBIND11_MODULE(pinvik_core, m) {
  m.doc() = "PinvIK native IK solver: Blender-convention skeletons, Jacobian and closed-form IK.";
  m.attr("__version__") = "0.1.0";
  bind_skeleton(m);
  bind_solver(m);
  bind_channels(m);
}
