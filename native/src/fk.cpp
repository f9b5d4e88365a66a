#include "pinvik/fk.hpp"

#include "validate.hpp"

namespace pinvik {

void check_basis(const Skeleton& skel, const Mat4List& basis, const char* name) {
  detail::require(static_cast<int>(basis.size()) == skel.bone_count(),
                  std::string(name) + " has " + std::to_string(basis.size()) + " matrices, the skeleton has " +
                      std::to_string(skel.bone_count()) + " bones");
  for (int i = 0; i < skel.bone_count(); ++i) detail::require_affine(basis[i], [&] { return detail::at(name, i); });
}

void forward_kinematics(const Skeleton& skel, const Mat4List& basis, Mat4List& pose) {
  const int n = skel.bone_count();
  pose.resize(n);
  for (int i = 0; i < n; ++i) {
    const int p = skel.parent(i);
    if (skel.all_full()) pose[i].noalias() = (p < 0 ? skel.offset(i) : Mat4(pose[p] * skel.offset(i))) * basis[i];
    else pose[i] = skel.compose(i, p < 0 ? nullptr : &pose[p], basis[i]);
  }
}

Mat4List forward_kinematics(const Skeleton& skel, const Mat4List& basis) {
  check_basis(skel, basis, "basis");
  Mat4List pose;
  forward_kinematics(skel, basis, pose);
  return pose;
}

}  // namespace pinvik
