// How far bones turn from one frame to the next, in the space of what their chains hang from: what a
// bake's pop count measures (the turn an animator sees, not the one a bone makes in its own basis).
#pragma once
#include <vector>

#include "pinvik/skeleton.hpp"

namespace pinvik {

// Measures, pose after pose, the angle (radians, [0, pi]) each of `bones` turns in the space of its
// anchor (anchors[i]: a bone, or -1 for the armature). Validates the bones and anchors, naming them.
class TurnMeter {
 public:
  TurnMeter(const Skeleton& skel, std::vector<int> bones, std::vector<int> anchors);
  int size() const { return static_cast<int>(bones_.size()); }
  // The bones whose pose next() reads: the bones and anchors, each once.
  const std::vector<int>& measured() const { return measured_; }
  // Those and every bone above them, parents first: what FK must pose for next().
  const std::vector<int>& posed() const { return posed_; }
  // Reads the poses (armature space, one per skeleton bone; only measured() ones are read) and writes
  // into out[0, size()) each bone's turn since the last call, 0 on the first.
  void next(const Mat4List& pose, double* out);

 private:
  std::vector<int> bones_, anchors_, measured_, posed_;
  std::vector<Mat3> rotation_, before_, now_;
  bool first_ = true;
};

// (frames - 1) x bones.size(): TurnMeter over the poses FK gives of `basis` (frames x the skeleton's
// bones, frame-major). Validates the bones, anchors and bases, naming them.
std::vector<double> anchored_turns(const Skeleton& skel, const Mat4List& basis, int frames,
                                   const std::vector<int>& bones, const std::vector<int>& anchors);

}  // namespace pinvik
