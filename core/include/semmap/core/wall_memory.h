// Structure memory for walls. RANSAC removes a wall only in the frames
// where it finds the plane and where the plane's pieces are wide enough
// (preprocess.h); in the others, strips of the wall stay with the objects in
// front of it (docs/MAP_QUALITY.md: the televisions). The memory keeps the
// walls earlier frames removed, and their band is taken out of every
// observation. It follows the scene: a wall that frames see through
// (measured depth well beyond it where it should be) is forgotten. Stored with the map (remembered(),
// restore()), so that a map goes on after a restart as it would have
// without. A wall is remembered with its height along it (WallPlane::heights),
// so a counter front found in one plane with a taller cabinet does not
// reach over what stands on the counter. Not thread-safe.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "semmap/core/frame.h"
#include "semmap/core/preprocess.h"
#include "semmap/core/status.h"
#include "semmap/core/types.h"

namespace semmap {

struct WallMemoryConfig {
  static constexpr bool kDefaultEnabled = true;
  // A wall is forgotten after this many frames in a row that see through
  // it (frames that do not see it do not count); one could be a bad pose.
  static constexpr int kDefaultSeenThroughFrames = 3;
  // Depth this far beyond the wall sees through it (depth noise plus a
  // wall's roughness; the visibility test's occlusion margin is as wide).
  static constexpr double kDefaultSeenThroughMarginM = 0.10;
  // Walls kept at most; the one found longest ago goes first. A building's
  // floor has hundreds.
  static constexpr int kDefaultMaxWalls = 1024;
  // A wall's points reach this many bands (its half thickness) behind it:
  // at 3 m the Kinect's depth noise (sigma 1.3 cm, Khoshelham and Elberink
  // 2012) is 3 sigma, twice the 2 cm band. See contactOf().
  static constexpr double kDefaultBehindBands = 2.0;

  bool enabled = kDefaultEnabled;
  int seen_through_frames = kDefaultSeenThroughFrames;
  double seen_through_margin_m = kDefaultSeenThroughMarginM;
  int max_walls = kDefaultMaxWalls;
  double behind_bands = kDefaultBehindBands;

  Status validate() const;
};

// One remembered wall and what decides its future.
struct RememberedWall {
  WallPlane plane;
  int times_found = 1;  // weight of the plane's running mean
  int seen_through_in_a_row = 0;
  std::uint64_t last_found = 0;  // the frame number that last found it
};

class WallMemory {
 public:
  // band_m: a wall's half thickness (the mapper gives RANSAC's inlier band,
  // mapper.preprocess.planes.distance_threshold_m); axis_tolerance_deg: how
  // far two planes' normals may differ and still be one wall (the planes'
  // axis tolerance). Disabled (config.enabled false), it neither learns nor
  // removes anything.
  WallMemory(WallMemoryConfig config, double band_m, double axis_tolerance_deg);

  // One frame: its walls continue the remembered walls they lie on (the
  // extent grows) or are remembered anew, and walls the frame sees through
  // count towards being forgotten. frame_number orders the frames.
  void update(const std::vector<WallPlane>& found, const Frame& frame, std::uint64_t frame_number);
  // Where each point lies against the remembered walls, seen from `eye`
  // (the camera's position): in a wall's band within its extent, just
  // behind a wall (up to behind_bands bands, where the line of sight
  // crosses the wall within its extent: depth noise, not an object seen
  // over the wall's top edge), or neither. The mapper takes a cluster with
  // at least half its points in one or the other for a strip of a wall that
  // this frame's RANSAC missed. Ordered from none to the closest contact
  // (contactOf keeps the closest over the walls).
  enum class Contact : std::uint8_t { kNone, kJustBehind, kInBand };
  std::vector<Contact> contactOf(const Cloud& points, const Eigen::Vector3f& eye) const;

  std::size_t size() const { return walls_.size(); }
  const WallPlane& wall(std::size_t i) const { return walls_[i].plane; }
  // The whole state, for storing it; restore() takes it back.
  const std::vector<RememberedWall>& remembered() const { return walls_; }
  void restore(std::vector<RememberedWall> walls) { walls_ = std::move(walls); }

 private:
  // The remembered wall `found` continues, or nullptr.
  RememberedWall* continuedBy(const WallPlane& found);
  enum class Sight { kNothing, kNotThrough, kThrough };
  Sight sightOf(const WallPlane& wall, const CameraProjection& camera, const DepthView& depth) const;
  void extend(RememberedWall& r, const WallPlane& found) const;
  // Whether the wall covers the point at along_m, z_m of its plane.
  bool covers(const WallPlane& w, double along_m, double z_m) const;
  Contact contactWith(const WallPlane& w, const Eigen::Vector3f& p, const Eigen::Vector3f& eye, double eye_front) const;
  static void addHeights(WallPlane& w, const WallPlane& from);

  WallMemoryConfig config_;
  double band_m_;
  double min_normal_dot_;
  std::vector<RememberedWall> walls_;
};

}  // namespace semmap
