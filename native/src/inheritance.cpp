// Blender's parent transform per inheritance mode, in double precision (Blender works in float).
#include "pinvik/inheritance.hpp"

#include <cmath>
#include <limits>

namespace pinvik {

namespace {

Vec3 column_lengths(const Mat3& m) { return Vec3(m.col(0).norm(), m.col(1).norm(), m.col(2).norm()); }

// mat4_to_size_fix_shear: the column lengths, evened out to the matrix's volume.
Vec3 sizes_fixing_shear(const Mat3& m) {
  Vec3 s = column_lengths(m);
  const double volume = s.prod();
  if (volume != 0.0) s *= std::cbrt(std::abs(m.determinant() / volume));
  return s;
}

Mat3 unit_columns(const Mat3& m, Vec3* lengths = nullptr) {
  Mat3 out = m;
  for (int c = 0; c < 3; ++c) {
    const double n = m.col(c).norm();
    if (n != 0.0) out.col(c) /= n;
    if (lengths) (*lengths)[c] = n;
  }
  return out;
}

}  // namespace

Mat3 orthogonalize_stable_y(const Mat3& m, bool normalize) {
  Vec3 y = m.col(1), x = m.col(0), z = m.col(2);
  const double yy = y.squaredNorm();
  if (yy > 0.0) {  // the secondary axes projected onto Y's normal plane (the determinant is kept)
    x -= y * (x.dot(y) / yy);
    z -= y * (z.dot(y) / yy);
    if (normalize) y /= std::sqrt(yy);
  }
  const double lx = x.norm(), lz = z.norm();
  Vec3 nx = lx > 0.0 ? Vec3(x / lx) : x, nz = lz > 0.0 ? Vec3(z / lz) : z;
  const double cos_angle = nx.dot(nz);
  const double abs_cos = std::abs(cos_angle);
  // Blender corrects only a significant, non-degenerate shear (its thresholds, in float).
  if (abs_cos > 1e-4 && abs_cos < 1.0 - std::numeric_limits<float>::epsilon()) {
    const double angle = std::acos(cos_angle);
    const double target = angle + (M_PI_2 - angle) / 2;  // both axes turn by half the correction
    nx -= nz * cos_angle;
    nx *= std::sin(target) / nx.norm();
    nx += nz * std::cos(target);
    nz = nx.cross(nz).cross(nx).normalized();
    if (!normalize) {  // area and proportion kept
      const double f = std::sqrt(std::sin(angle));
      x = nx * (lx * f);
      z = nz * (lz * f);
    }
  }
  if (normalize) x = nx, z = nz;
  Mat3 out;
  out << x, y, z;
  return out;
}

ParentFrame parent_frame(const Inheritance& how, const Mat4& offset, const Mat4* parent_rest, const Mat4* parent_pose) {
  ParentFrame f;
  if (!parent_pose) {  // a root
    f.rotscale = offset;
    if (how.local_location) f.loc = offset;
    else f.loc.block<3, 1>(0, 3) = offset.block<3, 1>(0, 3);
    return f;
  }
  const Mat4& P = *parent_pose;
  const Mat3 P3 = P.topLeftCorner<3, 3>();
  const bool full = how.rotation && how.scale == InheritScale::Full;
  if (full) {
    f.rotscale = P * offset;
  } else {
    Mat4 t;
    if (how.rotation) {
      t = P;
      switch (how.scale) {
        case InheritScale::None:
        case InheritScale::Average: t.topLeftCorner<3, 3>() = orthogonalize_stable_y(P3, true); break;
        case InheritScale::Aligned:
          t.topLeftCorner<3, 3>() = unit_columns(orthogonalize_stable_y(P3, false), &f.post_scale);
          break;
        case InheritScale::NoneLegacy: t.topLeftCorner<3, 3>() = unit_columns(P3); break;
        case InheritScale::Full:
        case InheritScale::FixShear: break;
      }
    } else {  // the parent's rest orientation, at most its pose's scale
      t = *parent_rest;
      switch (how.scale) {
        case InheritScale::Full: t.topLeftCorner<3, 3>() *= column_lengths(P3).asDiagonal(); break;
        case InheritScale::FixShear: t.topLeftCorner<3, 3>() *= sizes_fixing_shear(P3).asDiagonal(); break;
        case InheritScale::Aligned: f.post_scale = sizes_fixing_shear(P3); break;
        default: break;
      }
    }
    if (how.scale == InheritScale::Average) t.topLeftCorner<3, 3>() *= std::cbrt(std::abs(P3.determinant()));
    f.rotscale = t * offset;
    if (how.scale == InheritScale::FixShear)
      f.rotscale.topLeftCorner<3, 3>() = orthogonalize_stable_y(f.rotscale.topLeftCorner<3, 3>(), false);
  }
  if (!how.local_location) {  // the location in the parent's pose axes, from the bone's head
    f.loc.topLeftCorner<3, 3>() = P3;
    f.loc.block<3, 1>(0, 3) = (P * offset).block<3, 1>(0, 3);
  } else if (!full) {
    f.loc = P * offset;
  } else {
    f.loc = f.rotscale;
  }
  return f;
}

Mat4 apply_frame(const ParentFrame& f, const Mat4& basis) {
  Mat4 out = f.rotscale * basis;
  out.block<3, 1>(0, 3) = f.loc.topLeftCorner<3, 3>() * basis.block<3, 1>(0, 3) + f.loc.block<3, 1>(0, 3);
  out.topLeftCorner<3, 3>() *= f.post_scale.asDiagonal();
  return out;
}

Mat4 basis_in_frame(const ParentFrame& f, const Mat4& pose) {
  Mat4 out = Mat4::Identity();
  const Mat3 A = f.rotscale.topLeftCorner<3, 3>();
  out.topLeftCorner<3, 3>() = A.inverse() * pose.topLeftCorner<3, 3>() * f.post_scale.cwiseInverse().asDiagonal();
  out.block<3, 1>(0, 3) = f.loc.topLeftCorner<3, 3>().inverse() * (pose.block<3, 1>(0, 3) - f.loc.block<3, 1>(0, 3));
  return out;
}

}  // namespace pinvik
