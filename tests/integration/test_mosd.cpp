// Single-frame segmentation on real tabletop scenes (PCL's mOSD, 12 scenes in
// ../shared/data/mosd): each scene's organized cloud goes through
// preprocessing, clustering and box assignment with the ground-truth boxes as
// detections, and every object's footprint is compared with its ground truth.
#include <gtest/gtest.h>
#include <pcl/io/pcd_io.h>
#include <pcl/point_types.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "semmap/core/assignment.h"
#include "semmap/core/geometry2d.h"
#include "semmap/core/mapper.h"
#include "semmap/core/preprocess.h"
#include "semmap/core/segmentation.h"
#include "semmap/core/shapes.h"

namespace semmap {
namespace {

const std::string kMosdDir = SEMMAP_SHARED_DATA_DIR "/mosd";
// mOSD's table is the z = 0 plane of its gravity frame; lifting it to a
// typical table height makes it a support surface, as in a room map.
constexpr double kTableHeightM = 0.75;

struct SceneScore {
  std::string scene;
  std::vector<double> iou;  // per ground-truth object, 0 when it got no points
};

SceneScore scoreScene(const std::string& name) {
  SceneScore score{name, {}};
  std::ifstream in(kMosdDir + "/scenes/" + name + ".json");
  const auto gt = nlohmann::json::parse(in);
  pcl::PointCloud<pcl::PointXYZ> pcd;
  EXPECT_EQ(pcl::io::loadPCDFile(kMosdDir + "/scenes/" + name + ".pcd", pcd), 0);
  EXPECT_EQ(pcd.width, 640u);
  EXPECT_EQ(pcd.height, 480u);

  Frame frame;
  frame.intrinsics = {640, 480, 525.0, 525.0, 319.5, 239.5};
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) frame.T_map_camera(r, c) = gt["gravity_from_sensor"][r][c].get<double>();
  }
  frame.T_map_camera(2, 3) += kTableHeightM;
  OrganizedCloud cloud;
  for (const auto& p : pcd) cloud.points_camera.emplace_back(p.x, p.y, p.z);
  frame.geometry = std::move(cloud);
  for (const auto& o : gt["objects"]) {
    Detection d;
    d.label = o["label"].get<std::string>();
    d.score = 1.0f;
    d.box = {o["bbox"][0].get<double>(), o["bbox"][1].get<double>(), o["bbox"][2].get<double>(),
             o["bbox"][3].get<double>()};
    frame.detections.push_back(d);
  }
  EXPECT_TRUE(validateFrame(frame).ok());

  const MapperConfig config;
  auto pre = preprocess(frame, config.preprocess);
  EXPECT_TRUE(pre.ok());
  EXPECT_GT(pre->support_points.size(), 1000u) << name << ": the table top was not found";
  const Clusters clusters = findClusters(pre->object_points, config.clustering);
  const Clusters supports = findClusters(pre->support_points, config.clustering);
  const auto observations = assignDetections(frame, {&pre->object_points, &clusters}, {&pre->support_points, &supports},
                                             config.labels, config.assignment);
  score.iou.assign(gt["objects"].size(), 0.0);
  for (const Observation& obs : observations) {
    Polygon2 truth;
    for (const auto& p : gt["objects"][obs.detection_index]["footprint"]) {
      truth.push_back({p[0].get<double>(), p[1].get<double>()});
    }
    const ObjectShapes shapes = computeShapes(obs.points, kVoxelHullInsetPerLeaf * config.preprocess.voxel_leaf_m);
    score.iou[obs.detection_index] = intersectionOverUnion(shapes.footprint, truth);
  }
  return score;
}

TEST(Mosd, FootprintsMatchGroundTruth) {
  ASSERT_TRUE(std::filesystem::exists(kMosdDir + "/manifest.json"))
      << "mOSD scenes are expected at " << kMosdDir << " (a checkout with ../shared beside it)";
  const auto manifest = nlohmann::json::parse(std::ifstream(kMosdDir + "/manifest.json"));
  double sum = 0.0;
  int objects = 0, good = 0, missed = 0;
  for (const auto& [name, info] : manifest["scenes"].items()) {
    const SceneScore s = scoreScene(name);
    std::printf("%-8s", name.c_str());
    for (double iou : s.iou) {
      std::printf(" %.2f", iou);
      sum += iou;
      ++objects;
      good += iou >= 0.5 ? 1 : 0;
      missed += iou == 0.0 ? 1 : 0;
    }
    std::printf("\n");
  }
  const double mean = sum / objects;
  std::printf("mOSD: %d objects, mean footprint IoU %.3f, %d with IoU >= 0.5, %d without points\n", objects, mean, good,
              missed);
  EXPECT_EQ(objects, 33);
  // Regression floors, below the figures in the README: partly hidden and
  // very flat objects (a 2 cm voxel is a third of their height) score low.
  EXPECT_GE(mean, SEMMAP_MOSD_MIN_MEAN_IOU);
  EXPECT_GE(good, 28);
  EXPECT_LE(missed, 1);
}

}  // namespace
}  // namespace semmap
