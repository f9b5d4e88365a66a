#include "pinvik/fk.hpp"

#include <algorithm>
#include <cmath>

#include "pinvik/rotation.hpp"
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

namespace {

// A pose's rotation: the pose over its scale when it is a rotation times a near-uniform scale, else the
// nearest rotation, since a parent's non-uniform scale shears a pose and its columns are then no
// rotation. Near-uniform is within 1e-4: float32 rest data is 1e-7 off per bone and more down a long
// chain (the cat's ear and fingers went to the nearest-rotation path, 12% of the count's time), and
// so little changes a turn between frames by a small fraction of it, far below a pop's 0.5 rad.
Mat3 rotation_of(const Mat4& pose) {
  const Mat3 A = pose.topLeftCorner<3, 3>();
  double c2;
  if (!(off_similarity(A, c2) <= 1e-4 * c2 && c2 > 1e-300)) return orthonormalize(A);
  return A * ((A.determinant() < 0 ? -1.0 : 1.0) / std::sqrt(c2));
}

}  // namespace

std::vector<double> anchored_turns(const Skeleton& skel, const Mat4List& basis, int frames,
                                   const std::vector<int>& bones, const std::vector<int>& anchors) {
  const int n = skel.bone_count();
  detail::require(frames > 0 && basis.size() == static_cast<size_t>(frames) * n,
                  "basis must hold frames x " + std::to_string(n) + " matrices");
  detail::require(anchors.size() == bones.size(), "anchors must hold one bone (or -1) per bone");
  for (size_t i = 0; i < bones.size(); ++i) {
    detail::require(bones[i] >= 0 && bones[i] < n, "bones[" + std::to_string(i) + "] = " + std::to_string(bones[i]) +
                                                       " is not a bone of the skeleton");
    detail::require(anchors[i] >= -1 && anchors[i] < n, "anchors[" + std::to_string(i) + "] = " +
                                                            std::to_string(anchors[i]) + " is neither -1 nor a bone");
  }
  const size_t m = bones.size();
  // Only the bones and anchors, and what is above them, need a pose: parents before children.
  std::vector<char> needed(n, 0);
  for (size_t i = 0; i < m; ++i)
    for (int b : {bones[i], anchors[i]})
      for (; b >= 0 && !needed[b]; b = skel.parent(b)) needed[b] = 1;
  std::vector<int> order, measured;  // measured: the bones and anchors, each once
  std::vector<char> is_measured(n, 0);
  for (size_t i = 0; i < m; ++i)
    for (int b : {bones[i], anchors[i]})
      if (b >= 0 && !is_measured[b]) is_measured[b] = 1, measured.push_back(b);
  for (int b = 0; b < n; ++b)
    if (needed[b]) order.push_back(b);
  std::vector<double> out(static_cast<size_t>(frames - 1) * m);
  std::vector<Mat3> before(m), now(m), rotation(n);
  Mat4List pose(n, Mat4::Identity());
  for (int f = 0; f < frames; ++f) {
    const Mat4* frame = basis.data() + static_cast<size_t>(f) * n;
    for (int b : order) {
      detail::require_affine(frame[b], [&] { return "basis[" + std::to_string(f) + ", " + std::to_string(b) + "]"; });
      const int p = skel.parent(b);
      pose[b] = skel.compose(b, p < 0 ? nullptr : &pose[p], frame[b]);
      detail::require(pose[b].cwiseAbs().maxCoeff() <= detail::kMaxPose, [&] {
        return "basis[" + std::to_string(f) + "] gives bone " + std::to_string(b) +
               " a pose beyond 1e15 in magnitude (the scales multiply down the chain)";
      });
    }
    for (int b : measured) rotation[b] = rotation_of(pose[b]);  // an anchor shared by bones once
    for (size_t i = 0; i < m; ++i) {
      now[i] = anchors[i] >= 0 ? Mat3(rotation[anchors[i]].transpose() * rotation[bones[i]]) : rotation[bones[i]];
      if (f == 0) continue;
      const double trace = before[i].cwiseProduct(now[i]).sum();  // trace(before^T now) = 1 + 2 cos(angle)
      out[static_cast<size_t>(f - 1) * m + i] = std::acos(std::clamp((trace - 1.0) / 2.0, -1.0, 1.0));
    }
    std::swap(before, now);
  }
  return out;
}

}  // namespace pinvik
