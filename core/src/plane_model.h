// Private: PCL's axis-constrained plane models for RANSAC with a faster
// inlier count, bit-identical to PCL's. Included by preprocess.cpp and the
// unit test that checks the count against PCL's.
#pragma once

#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/sample_consensus/sac_model_parallel_plane.h>
#include <pcl/sample_consensus/sac_model_perpendicular_plane.h>

#include <cmath>
#include <cstdint>
#include <memory>
#include <utility>
#include <vector>

namespace semmap {

// A PCL axis-constrained plane model (Base) whose RANSAC inlier count runs
// over a contiguous copy of the scored points, x, y and z in separate
// arrays, a loop the compiler vectorises. PCL's own count (built for
// baseline x86-64) loads every point through its index, one at a time, and
// was most of the plane stage's time. The count is PCL's to the bit: the
// same validity test, the distance in the order of Eigen's 4-vector dot
// product ((a x + c z) + (b y + d)) and the same comparison with the double
// threshold. The random draws, sample checks, refinement and inlier
// selection stay PCL's.
template <typename Base>
class ContiguousCountPlaneModel final : public Base {
 public:
  // random = false: PCL seeds its sample draws with a fixed seed, so the
  // same frame always gives the same planes and the map is deterministic.
  ContiguousCountPlaneModel(const pcl::PointCloud<pcl::PointXYZ>::ConstPtr& cloud, pcl::IndicesPtr scored) : Base(cloud, false) {
    this->setIndices(scored);
    scored_ = std::move(scored);
    x_.reserve(scored_->size());
    y_.reserve(scored_->size());
    z_.reserve(scored_->size());
    for (int i : *scored_) {
      const pcl::PointXYZ& p = (*cloud)[static_cast<std::size_t>(i)];
      x_.push_back(p.x);
      y_.push_back(p.y);
      z_.push_back(p.z);
    }
  }

  std::size_t countWithinDistance(const Eigen::VectorXf& coefficients, double threshold) const override {
    // After setIndices to other points (the refinement), PCL's own count.
    if (this->indices_ != scored_) return Base::countWithinDistance(coefficients, threshold);
    if (!this->isModelValid(coefficients)) return 0;
    return countBelow(coefficients, largestFloatBelow(threshold));
  }

 private:
  // |d| < threshold (double) for a float d is |d| <= this float.
  static float largestFloatBelow(double threshold) {
    float t = static_cast<float>(threshold);
    if (static_cast<double>(t) >= threshold) t = std::nextafter(t, 0.0f);
    return t;
  }

  std::size_t countBelow(const Eigen::VectorXf& coefficients, float limit) const {
    const float a = coefficients[0], b = coefficients[1], c = coefficients[2], d = coefficients[3];
    const float* x = x_.data();
    const float* y = y_.data();
    const float* z = z_.data();
    const std::size_t n = x_.size();
    std::uint32_t count = 0;  // 32-bit lanes vectorise; at most n points
    for (std::size_t i = 0; i < n; ++i) {
      const float distance = (a * x[i] + c * z[i]) + (b * y[i] + d);
      count += std::abs(distance) <= limit ? 1u : 0u;
    }
    return count;
  }

  pcl::IndicesPtr scored_;
  std::vector<float> x_, y_, z_;
};

using ContiguousCountPerpendicularPlane =
    ContiguousCountPlaneModel<pcl::SampleConsensusModelPerpendicularPlane<pcl::PointXYZ>>;
using ContiguousCountParallelPlane = ContiguousCountPlaneModel<pcl::SampleConsensusModelParallelPlane<pcl::PointXYZ>>;

}  // namespace semmap
