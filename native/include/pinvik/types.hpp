// Shared Eigen aliases so every header speaks the same types.
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstring>
#include <vector>

namespace pinvik {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Mat4 = Eigen::Matrix4d;
using Quat = Eigen::Quaterniond;
using VecX = Eigen::VectorXd;
using MatX = Eigen::MatrixXd;
using Mat4List = std::vector<Mat4, Eigen::aligned_allocator<Mat4>>;
// numpy's (C-ordered) layout of a matrix, for reading or writing arrays in place.
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
using RowMat4 = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;

// Bit-for-bit equality: a few vector compares where == tests sixteen doubles one by one. Stricter than
// == only for signed zeros, which tell the caller to recompute what it would otherwise keep.
inline bool same_bits(const Mat4& a, const Mat4& b) { return std::memcmp(a.data(), b.data(), sizeof(Mat4)) == 0; }

}  // namespace pinvik
