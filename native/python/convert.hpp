// numpy <-> Eigen conversions for the bindings; shape errors name the argument (ValueError).
#pragma once
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>

#include "pinvik/types.hpp"

namespace pinvik::py_convert {

namespace py = pybind11;
using RowMat4 = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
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
