// numpy <-> Eigen conversions for the bindings; shape errors name the argument (ValueError).
#pragma once
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <algorithm>
#include <string>
#include <vector>

#include "pinvik/types.hpp"

namespace pinvik::py_convert {

namespace py = pybind11;
using FloatArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

inline FloatArray as_float_array(const py::handle& obj, const std::string& name) {
  if (obj.is_none()) throw py::value_error(name + " is None: expected a float64 array");
  py::array raw = py::array::ensure(obj);
  if (!raw) throw py::value_error(name + " must be an array of numbers");
  if (raw.dtype().kind() == 'O' || raw.dtype().kind() == 'U' || raw.dtype().kind() == 'S')
    throw py::value_error(name + " must be an array of numbers, not dtype " + std::string(py::str(raw.dtype())));
  return FloatArray::ensure(raw);
}

inline std::string shape_of(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) s += (i ? ", " : "") + std::to_string(a.shape(i));
  return s + (a.ndim() == 1 ? ",)" : ")");
}

// `obj` as memory to write a float64 array of `shape` into, in place: an ndarray of that shape,
// float64 (by equivalence: an unpickled array has its own dtype object) in native byte order,
// C-contiguous, aligned and writeable; refused otherwise, saying which it is not.
inline double* writable_float_array(const py::handle& obj, const std::string& name,
                                    const std::vector<py::ssize_t>& shape) {
  std::string want = "a writeable, aligned, C-contiguous float64 array of shape (";
  for (size_t i = 0; i < shape.size(); ++i) want += (i ? ", " : "") + std::to_string(shape[i]);
  want += ")";
  if (!py::isinstance<py::array>(obj)) throw py::value_error(name + " must be " + want);
  py::array a = py::reinterpret_borrow<py::array>(obj);
  const bool aligned = a.flags() & py::detail::npy_api::NPY_ARRAY_ALIGNED_;
  const bool c_order = a.flags() & py::array::c_style;
  const bool same_shape = a.ndim() == static_cast<py::ssize_t>(shape.size()) &&
                          std::equal(shape.begin(), shape.end(), a.shape());
  if (!(py::isinstance<py::array_t<double>>(obj) && aligned && c_order && a.writeable() && same_shape))
    throw py::value_error(name + " must be " + want + ", got " + std::string(py::str(a.dtype())) + " of shape " +
                          shape_of(a) + (a.writeable() ? "" : ", read-only") + (aligned ? "" : ", unaligned") +
                          (c_order ? "" : ", not C-contiguous"));
  return static_cast<double*>(a.mutable_data());
}

// Requires a.shape == shape, where -1 matches any size; returns the sizes.
inline void require_shape(const py::array& a, std::initializer_list<py::ssize_t> shape, const std::string& name,
                          const std::string& wanted) {
  bool ok = a.ndim() == static_cast<py::ssize_t>(shape.size());
  py::ssize_t i = 0;
  for (auto s : shape) {
    ok = ok && (s < 0 || a.shape(i) == s);
    ++i;
  }
  if (!ok) throw py::value_error(name + " must have shape " + wanted + ", got " + shape_of(a));
}

inline Mat4List to_mat4_list(const py::handle& obj, const std::string& name, py::ssize_t n) {
  FloatArray a = as_float_array(obj, name);
  require_shape(a, {n, 4, 4}, name, n < 0 ? "(n, 4, 4)" : "(" + std::to_string(n) + ", 4, 4)");
  Mat4List out(a.shape(0));
  const double* p = a.data();
  for (size_t i = 0; i < out.size(); ++i) out[i] = Eigen::Map<const RowMat4>(p + 16 * i);
  return out;
}

inline py::array_t<double> from_mat4_list(const Mat4List& m, std::vector<py::ssize_t> shape) {
  shape.push_back(4);
  shape.push_back(4);
  py::array_t<double> out(shape);
  double* p = out.mutable_data();
  for (size_t i = 0; i < m.size(); ++i) Eigen::Map<RowMat4>(p + 16 * i) = m[i];
  return out;
}

inline Vec3 to_vec3(const py::handle& obj, const std::string& name) {
  FloatArray a = as_float_array(obj, name);
  require_shape(a, {3}, name, "(3,)");
  return Vec3(a.data()[0], a.data()[1], a.data()[2]);
}

inline Mat3 to_mat3(const py::handle& obj, const std::string& name) {
  FloatArray a = as_float_array(obj, name);
  require_shape(a, {3, 3}, name, "(3, 3)");
  return Eigen::Map<const RowMat3>(a.data());
}

inline py::array_t<double> from_vec(const std::vector<double>& v, std::vector<py::ssize_t> shape) {
  py::array_t<double> out(shape);
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}

}  // namespace pinvik::py_convert
