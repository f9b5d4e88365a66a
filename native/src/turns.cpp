#include "pinvik/turns.hpp"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "pinvik/rotation.hpp"
#include "validate.hpp"

namespace pinvik {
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

TurnMeter::TurnMeter(const Skeleton& skel, std::vector<int> bones, std::vector<int> anchors)
    : bones_(std::move(bones)), anchors_(std::move(anchors)) {
  const int n = skel.bone_count();
  detail::require(anchors_.size() == bones_.size(), "anchors must hold one bone (or -1) per bone");
  for (size_t i = 0; i < bones_.size(); ++i) {
    detail::require(bones_[i] >= 0 && bones_[i] < n, "bones[" + std::to_string(i) + "] = " +
                                                         std::to_string(bones_[i]) + " is not a bone of the skeleton");
    detail::require(anchors_[i] >= -1 && anchors_[i] < n, "anchors[" + std::to_string(i) + "] = " +
                                                              std::to_string(anchors_[i]) + " is neither -1 nor a bone");
  }
  std::vector<char> is_measured(n, 0);
  for (size_t i = 0; i < bones_.size(); ++i)
    for (int b : {bones_[i], anchors_[i]})
      if (b >= 0 && !is_measured[b]) is_measured[b] = 1, measured_.push_back(b);
  std::vector<char> above(n, 0);
  for (int b : measured_)
    for (; b >= 0 && !above[b]; b = skel.parent(b)) above[b] = 1;
  for (int b = 0; b < n; ++b)  // parents come before their children
    if (above[b]) posed_.push_back(b);
  rotation_.resize(n);
  before_.resize(bones_.size());
  now_.resize(bones_.size());
}

void TurnMeter::next(const Mat4List& pose, double* out) {
  for (int b : measured_) rotation_[b] = rotation_of(pose[b]);  // an anchor shared by bones once
  for (size_t i = 0; i < bones_.size(); ++i) {
    const Mat3& own = rotation_[bones_[i]];
    now_[i] = anchors_[i] >= 0 ? Mat3(rotation_[anchors_[i]].transpose() * own) : own;
    // trace(before^T now) = 1 + 2 cos(angle)
    out[i] = first_ ? 0.0 : std::acos(std::clamp((before_[i].cwiseProduct(now_[i]).sum() - 1.0) / 2.0, -1.0, 1.0));
  }
  std::swap(before_, now_);
  first_ = false;
}

std::vector<double> anchored_turns(const Skeleton& skel, const Mat4List& basis, int frames,
                                   const std::vector<int>& bones, const std::vector<int>& anchors) {
  const int n = skel.bone_count();
  detail::require(frames > 0 && basis.size() == static_cast<size_t>(frames) * n,
                  "basis must hold frames x " + std::to_string(n) + " matrices");
  TurnMeter meter(skel, bones, anchors);
  const size_t m = bones.size();
  std::vector<double> out(static_cast<size_t>(frames - 1) * m), first(m);
  Mat4List pose(n, Mat4::Identity());
  for (int f = 0; f < frames; ++f) {
    const Mat4* frame = basis.data() + static_cast<size_t>(f) * n;
    for (int b : meter.posed()) {
      detail::require_affine(frame[b], [&] { return "basis[" + std::to_string(f) + ", " + std::to_string(b) + "]"; });
      const int p = skel.parent(b);
      pose[b] = skel.compose(b, p < 0 ? nullptr : &pose[p], frame[b]);
      detail::require(pose[b].cwiseAbs().maxCoeff() <= detail::kMaxPose, [&] {
        return "basis[" + std::to_string(f) + "] gives bone " + std::to_string(b) +
               " a pose beyond 1e15 in magnitude (the scales multiply down the chain)";
      });
    }
    meter.next(pose, f == 0 ? first.data() : out.data() + static_cast<size_t>(f - 1) * m);
  }
  return out;
}

}  // namespace pinvik
