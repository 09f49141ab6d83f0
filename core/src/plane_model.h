// Private: PCL's axis-constrained plane models for RANSAC with a faster
// inlier count and selection, bit-identical to PCL's, and the random subset
// RANSAC scores on. Included by preprocess.cpp and the unit test that checks
// them.
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/sac_model_parallel_plane.h>
#include <pcl/sample_consensus/sac_model_perpendicular_plane.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <memory>
#include <random>
#include <type_traits>
#include <utility>
#include <vector>

namespace semmap {

// A PCL axis-constrained plane model (Base) whose inlier count and inlier
// selection run over a contiguous copy of its points, x, y and z in
// separate arrays: loops the compiler vectorises. PCL's own (built for
// baseline x86-64) load every point through its index, one at a time: with
// up to 1000 RANSAC hypotheses a plane, most of the plane stage's time. The
// results are PCL's to the bit: the same validity test, the distance in the
// order of Eigen's 4-vector dot product ((a x + c z) + (b y + d)) and the
// same comparison with the double threshold. The sample check decides as
// PCL's does (see isSampleGood); the random draws, model coefficients and
// least-squares refinement stay PCL's.
template <typename Base>
class ContiguousPlaneModel final : public Base {
 public:
  // random = false: PCL seeds its sample draws with a fixed seed, so the
  // same frame always gives the same planes and the map is deterministic.
  ContiguousPlaneModel(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, pcl::IndicesPtr indices)
      : Base(cloud, false) {
    useIndices(std::move(indices));
  }

  // PCL's setIndices (not virtual) plus the contiguous copy; use this one.
  void useIndices(pcl::IndicesPtr indices) {
    this->setIndices(indices);
    copied_ = std::move(indices);
    x_.clear();
    y_.clear();
    z_.clear();
    x_.reserve(copied_->size());
    y_.reserve(copied_->size());
    z_.reserve(copied_->size());
    for (int i : *copied_) {
      const pcl::PointXYZ& p = (*this->input_)[static_cast<std::size_t>(i)];
      x_.push_back(p.x);
      y_.push_back(p.y);
      z_.push_back(p.z);
    }
  }

  // PCL's sample check (the three points span a triangle: the norm of
  // (p1 - p0) x (p2 - p0) at least float's dummy precision), without
  // Eigen's stableNorm where the cross product's norm, taken in double, is
  // clearly on one side of the limit: stableNorm differs from it by a few
  // float roundings. RANSAC checks every hypothesis' sample: stableNorm,
  // twice per hypothesis with the model's coefficients, was its largest
  // step after the inlier count.
  bool isSampleGood(const pcl::Indices& samples) const override {
    if (samples.size() != 3) return false;  // as PCL's (which also prints an error)
    const pcl::PointCloud<pcl::PointXYZ>& cloud = *this->input_;
    const Eigen::Vector3f p0 = cloud[static_cast<std::size_t>(samples[0])].getVector3fMap();
    const Eigen::Vector3f p1 = cloud[static_cast<std::size_t>(samples[1])].getVector3fMap();
    const Eigen::Vector3f p2 = cloud[static_cast<std::size_t>(samples[2])].getVector3fMap();
    const Eigen::Vector3f cross = (p1 - p0).cross(p2 - p0);
    const float limit = Eigen::NumTraits<float>::dummy_precision();
    const double norm = cross.cast<double>().norm();
    if (norm > 1.001 * limit) return true;
    if (norm < 0.999 * limit) return false;
    return !(cross.stableNorm() < limit);  // PCL's test, near the limit
  }

  // PCL's validity test, which for a horizontal plane takes the acos of the
  // normal's angle to the axis; most of RANSAC's hypotheses are tilted far
  // beyond the tolerance, and those are refused from the angle's cosine
  // (10^-6 off the limit: PCL's float normalization is off by ~10^-7).
  // Only a no: PCL's other checks can only refuse too.
  bool isModelValid(const Eigen::VectorXf& coefficients) const override {
    if constexpr (std::is_same_v<Base, pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ>>) {
      if (coefficients.size() == 4 && this->eps_angle_ > 0.0) {
        const Eigen::Vector3d normal = coefficients.head<3>().template cast<double>();
        const Eigen::Vector3d axis = this->axis_.template cast<double>();
        const double cos_angle = std::abs(normal.dot(axis)) / (normal.norm() * axis.norm());  // NaN: not refused here
        if (cos_angle < std::cos(this->eps_angle_) - 1e-6) return false;
      }
    }
    return Base::isModelValid(coefficients);
  }

  std::size_t countWithinDistance(const Eigen::VectorXf& coefficients, double threshold) const override {
    if (this->indices_ != copied_) return Base::countWithinDistance(coefficients, threshold);  // set elsewhere
    if (!this->isModelValid(coefficients)) return 0;
    const std::vector<float>& distances = absoluteDistances(coefficients);
    const float limit = largestFloatBelow(threshold);
    std::uint32_t count = 0;  // 32-bit lanes vectorise; at most n points
    for (float d : distances) count += d <= limit ? 1u : 0u;
    return count;
  }

  void selectWithinDistance(const Eigen::VectorXf& coefficients, double threshold, pcl::Indices& inliers) override {
    if (this->indices_ != copied_) return Base::selectWithinDistance(coefficients, threshold, inliers);
    if (!this->isModelValid(coefficients)) {
      inliers.clear();
      return;
    }
    const std::vector<float>& distances = absoluteDistances(coefficients);
    const float limit = largestFloatBelow(threshold);
    inliers.resize(distances.size());
    this->error_sqr_dists_.resize(distances.size());
    std::size_t n = 0;
    for (std::size_t i = 0; i < distances.size(); ++i) {  // branch-free compaction
      inliers[n] = (*copied_)[i];
      this->error_sqr_dists_[n] = static_cast<double>(distances[i]);  // what PCL stores there
      n += distances[i] <= limit ? 1 : 0;
    }
    inliers.resize(n);
    this->error_sqr_dists_.resize(n);
  }

 private:
  // |d| < threshold (double) for a float d is |d| <= this float.
  static float largestFloatBelow(double threshold) {
    float t = static_cast<float>(threshold);
    if (static_cast<double>(t) >= threshold) t = std::nextafter(t, 0.0f);
    return t;
  }

  // |distance| of every point to the plane, in a buffer reused per call.
  const std::vector<float>& absoluteDistances(const Eigen::VectorXf& coefficients) const {
    const float a = coefficients[0], b = coefficients[1], c = coefficients[2], d = coefficients[3];
    const std::size_t n = x_.size();
    distances_.resize(n);
    const float* x = x_.data();
    const float* y = y_.data();
    const float* z = z_.data();
    float* out = distances_.data();
    for (std::size_t i = 0; i < n; ++i) out[i] = std::abs((a * x[i] + c * z[i]) + (b * y[i] + d));
    return distances_;
  }

  pcl::IndicesPtr copied_;  // the indices x_, y_, z_ were copied from
  std::vector<float> x_, y_, z_;
  mutable std::vector<float> distances_;  // scratch of the const count
};

// `count` of `values` (fewer than there are), every subset equally likely,
// in their order. Floyd's algorithm draws `count` positions (one random
// number each), marked in a bitmap and read back in order: std::sample's
// selection sampling draws one per value, and the values are the plane's
// candidates, often ten times the sample.
inline std::vector<int> sampleInOrder(const std::vector<int>& values, std::size_t count, std::mt19937& rng) {
  const std::size_t n = values.size();
  std::vector<std::uint64_t> taken((n + 63) / 64, 0);
  auto take = [&](std::size_t i) {  // false if already taken
    const std::uint64_t bit = std::uint64_t{1} << (i % 64);
    const bool fresh = (taken[i / 64] & bit) == 0;
    taken[i / 64] |= bit;
    return fresh;
  };
  for (std::size_t j = n - count; j < n; ++j) {
    if (!take(std::uniform_int_distribution<std::size_t>(0, j)(rng))) take(j);
  }
  std::vector<int> out;
  out.reserve(count);
  for (std::size_t w = 0; w < taken.size(); ++w) {
    for (std::uint64_t bits = taken[w]; bits != 0; bits &= bits - 1) {
      out.push_back(values[w * 64 + static_cast<std::size_t>(std::countr_zero(bits))]);
    }
  }
  return out;
}

using ContiguousPerpendicularPlane =
    ContiguousPlaneModel<pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ>>;
using ContiguousParallelPlane = ContiguousPlaneModel<pcl::SampleConsensusModelParallelPlane<pcl::PointXYZ>>;

}  // namespace semmap
