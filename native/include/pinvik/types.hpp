// Shared Eigen aliases so every header speaks the same types.
#pragma once
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <vector>

namespace pinvik {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Mat4 = Eigen::Matrix4d;
using Quat = Eigen::Quaterniond;
using VecX = Eigen::VectorXd;
using MatX = Eigen::MatrixXd;
using Mat4List = std::vector<Mat4, Eigen::aligned_allocator<Mat4>>;

}  // namespace pinvik
