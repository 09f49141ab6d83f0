#include "semmap/core/wall_memory.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "semmap/core/visibility.h"

namespace semmap {
namespace {

// The weight a plane's running mean gives its past at most, so that it can
// follow a wall whose first sightings were tilted.
constexpr int kMaxPlaneWeight = 20;
// Samples per side of the grid on which a frame tests a wall.
constexpr int kSamplesPerSide = 8;

Eigen::Vector2d alongOf(const WallPlane& w) { return {-w.normal.y(), w.normal.x()}; }

Eigen::Vector2d pointOf(const WallPlane& w, double along_m) { return w.normal * w.offset_m + alongOf(w) * along_m; }

// `found` described with its normal on the side of w's (RANSAC's sign is
// arbitrary).
WallPlane facing(const WallPlane& w, WallPlane found) {
  if (w.normal.dot(found.normal) >= 0.0) return found;
  found.normal = -found.normal;
  found.offset_m = -found.offset_m;
  std::swap(found.along_min_m, found.along_max_m);
  found.along_min_m = -found.along_min_m;
  found.along_max_m = -found.along_max_m;
  return found;
}

}  // namespace

Status WallMemoryConfig::validate() const {
  if (seen_through_frames < 1) return Status::InvalidArgument("walls: seen_through_frames must be >= 1");
  if (!(seen_through_margin_m > 0.0) || !std::isfinite(seen_through_margin_m)) {
    return Status::InvalidArgument("walls: seen_through_margin_m must be > 0");
  }
  if (max_walls < 1) return Status::InvalidArgument("walls: max_walls must be >= 1");
  if (!(behind_bands >= 0.0) || !std::isfinite(behind_bands)) {
    return Status::InvalidArgument("walls: behind_bands must be >= 0");
  }
  return Status::Ok();
}

WallMemory::WallMemory(WallMemoryConfig config, double band_m, double axis_tolerance_deg)
    : config_(config), band_m_(band_m), min_normal_dot_(std::cos(axis_tolerance_deg * M_PI / 180.0)) {}

RememberedWall* WallMemory::continuedBy(const WallPlane& found) {
  for (RememberedWall& r : walls_) {
    const WallPlane& w = r.plane;
    const WallPlane f = facing(w, found);
    if (w.normal.dot(f.normal) < min_normal_dot_) continue;
    const Eigen::Vector2d a = pointOf(f, f.along_min_m), b = pointOf(f, f.along_max_m);
    // The found wall lies on the remembered plane along all of its extent:
    // a long wall fitted with a slightly different tilt in another frame is
    // kept as a wall of its own rather than bent into this one.
    if (std::abs(w.normal.dot(a) - w.offset_m) > band_m_ || std::abs(w.normal.dot(b) - w.offset_m) > band_m_) continue;
    const double s1 = alongOf(w).dot(a), s2 = alongOf(w).dot(b);
    if (std::min(s1, s2) > w.along_max_m + band_m_ || std::max(s1, s2) < w.along_min_m - band_m_) continue;
    if (f.z_min_m > w.z_max_m + band_m_ || f.z_max_m < w.z_min_m - band_m_) continue;
    return &r;
  }
  return nullptr;
}

// Through the wall when a majority of its samples in view measure depth well
// beyond it; nothing when none is in view. The samples cover its extent, not
// only its heights: the two screens, found as one wall 10-20 cm in front of
// the TV wall in a few frames, are seen through beside them and forgotten.
WallMemory::Sight WallMemory::sightOf(const WallPlane& wall, const CameraProjection& camera,
                                      const DepthView& depth) const {
  int in_view = 0, beyond = 0;
  for (int i = 0; i < kSamplesPerSide; ++i) {
    const double s = wall.along_min_m + (wall.along_max_m - wall.along_min_m) * (i + 0.5) / kSamplesPerSide;
    const Eigen::Vector2d xy = pointOf(wall, s);
    for (int j = 0; j < kSamplesPerSide; ++j) {
      const double z = wall.z_min_m + (wall.z_max_m - wall.z_min_m) * (j + 0.5) / kSamplesPerSide;
      const std::optional<DepthAtPoint> d =
          depthAtPoint(camera, depth,
                       Eigen::Vector3f(static_cast<float>(xy.x()), static_cast<float>(xy.y()), static_cast<float>(z)));
      if (!d) continue;
      ++in_view;
      beyond += d->measured_m > d->point_m + config_.seen_through_margin_m ? 1 : 0;
    }
  }
  if (in_view == 0) return Sight::kNothing;
  return 2 * beyond > in_view ? Sight::kThrough : Sight::kNotThrough;
}

// The remembered wall and `found` (on its plane) as one: the plane moves by
// a running mean through both walls' centres, and the extent is that of all
// four ends on the new plane's axis.
void WallMemory::extend(RememberedWall& r, const WallPlane& found) const {
  WallPlane& w = r.plane;
  const WallPlane before = w;
  const WallPlane g = facing(w, found);
  const Eigen::Vector2d ends[] = {pointOf(w, w.along_min_m), pointOf(w, w.along_max_m), pointOf(g, g.along_min_m),
                                  pointOf(g, g.along_max_m)};
  const double weight = std::min(r.times_found, kMaxPlaneWeight);
  w.normal = (w.normal * weight + g.normal).normalized();
  w.offset_m =
      (weight * w.normal.dot(0.5 * (ends[0] + ends[1])) + w.normal.dot(0.5 * (ends[2] + ends[3]))) / (weight + 1.0);
  w.along_min_m = std::numeric_limits<double>::infinity();
  w.along_max_m = -std::numeric_limits<double>::infinity();
  for (const Eigen::Vector2d& e : ends) {
    w.along_min_m = std::min(w.along_min_m, alongOf(w).dot(e));
    w.along_max_m = std::max(w.along_max_m, alongOf(w).dot(e));
  }
  w.z_min_m = std::min(w.z_min_m, g.z_min_m);
  w.z_max_m = std::max(w.z_max_m, g.z_max_m);
  // A wall without heights (stored before them) has none to add to: it
  // stays as tall as its extent.
  if (w.heights.empty()) return;
  // The turned plane's axis measures along from another point: its own and
  // the found wall's stretches are filed anew by where their middles are.
  w.heights.clear();
  addHeights(w, before);
  addHeights(w, found);
}

// Each of the stretches of `from` joins the one of w's that holds its middle.
void WallMemory::addHeights(WallPlane& w, const WallPlane& from) {
  for (const auto& [stretch, range] : from.heights) {
    const Eigen::Vector2d middle = pointOf(from, (stretch + 0.5) * WallPlane::kHeightStretchM);
    auto [it, added] = w.heights.try_emplace(heightStretchOf(alongOf(w).dot(middle)), range);
    if (added) continue;
    it->second.z_min_m = std::min(it->second.z_min_m, range.z_min_m);
    it->second.z_max_m = std::max(it->second.z_max_m, range.z_max_m);
  }
}

void WallMemory::update(const std::vector<WallPlane>& found, const Frame& frame, std::uint64_t frame_number) {
  if (!config_.enabled) return;
  const CameraProjection camera(frame);
  const DepthView depth(frame);
  for (RememberedWall& r : walls_) {
    // A frame that does not see the wall tells nothing (another robot's).
    const Sight sight = sightOf(r.plane, camera, depth);
    if (sight != Sight::kNothing) r.seen_through_in_a_row = sight == Sight::kThrough ? r.seen_through_in_a_row + 1 : 0;
  }
  for (const WallPlane& f : found) {
    RememberedWall* r = continuedBy(f);
    if (!r) {
      walls_.push_back({f, 1, 0, frame_number});
      continue;
    }
    extend(*r, f);
    ++r->times_found;
    r->seen_through_in_a_row = 0;
    r->last_found = frame_number;
  }
  std::erase_if(walls_,
                [&](const RememberedWall& r) { return r.seen_through_in_a_row >= config_.seen_through_frames; });
  if (walls_.size() > static_cast<std::size_t>(config_.max_walls)) {
    std::stable_sort(walls_.begin(), walls_.end(),
                     [](const RememberedWall& a, const RememberedWall& b) { return a.last_found > b.last_found; });
    walls_.resize(static_cast<std::size_t>(config_.max_walls));
  }
}

bool WallMemory::covers(const WallPlane& w, double along_m, double z_m) const {
  if (along_m < w.along_min_m - band_m_ || along_m > w.along_max_m + band_m_) return false;
  auto within = [&](const HeightRange& h) { return z_m >= h.z_min_m - band_m_ && z_m <= h.z_max_m + band_m_; };
  if (w.heights.empty()) return within({w.z_min_m, w.z_max_m});
  // The band reaches into the stretches beside, as it does past the ends.
  for (const double a : {along_m - band_m_, along_m, along_m + band_m_}) {
    const auto it = w.heights.find(heightStretchOf(a));
    if (it != w.heights.end() && within(it->second)) return true;
  }
  return false;
}

// `eye_front`: the eye's signed distance from w's plane. Only behind the wall
// (seen from the eye) are points the wall's beyond its band: in front of a
// wall stand objects (a screen 5 cm before it), behind it only the wall's own
// depth noise can be seen.
WallMemory::Contact WallMemory::contactWith(const WallPlane& w, const Eigen::Vector3f& p, const Eigen::Vector3f& eye,
                                            double eye_front) const {
  const Eigen::Vector2d xy = p.head<2>().cast<double>();
  const double front = (w.normal.dot(xy) - w.offset_m) * (eye_front >= 0.0 ? 1.0 : -1.0);  // > 0 on the eye's side
  if (std::abs(front) <= band_m_) return covers(w, alongOf(w).dot(xy), p.z()) ? Contact::kInBand : Contact::kNone;
  // An eye in the band (a remembered door walked through) has no behind.
  if (front > 0.0 || front < -config_.behind_bands * band_m_ || std::abs(eye_front) <= band_m_) return Contact::kNone;
  // Where the line of sight to p crosses the plane.
  const double t = std::abs(eye_front) / (std::abs(eye_front) - front);
  const Eigen::Vector3d crossing = eye.cast<double>() + t * (p - eye).cast<double>();
  return covers(w, alongOf(w).dot(crossing.head<2>()), crossing.z()) ? Contact::kJustBehind : Contact::kNone;
}

std::vector<WallMemory::Contact> WallMemory::contactOf(const Cloud& points, const Eigen::Vector3f& eye) const {
  std::vector<Contact> contact(points.size(), Contact::kNone);
  if (!config_.enabled || walls_.empty() || points.empty()) return contact;
  Eigen::AlignedBox2d box;
  for (const Eigen::Vector3f& p : points) box.extend(p.head<2>().cast<double>());
  std::vector<const WallPlane*> near;
  const double reach = std::max(1.0, config_.behind_bands) * band_m_;
  for (const RememberedWall& r : walls_) {
    Eigen::AlignedBox2d wall_box;
    wall_box.extend(pointOf(r.plane, r.plane.along_min_m));
    wall_box.extend(pointOf(r.plane, r.plane.along_max_m));
    const Eigen::Vector2d margin(reach, reach);
    wall_box.extend(wall_box.min() - margin).extend(wall_box.max() + margin);
    if (wall_box.intersects(box)) near.push_back(&r.plane);
  }
  std::vector<double> eye_front;
  for (const WallPlane* w : near) eye_front.push_back(w->normal.dot(eye.head<2>().cast<double>()) - w->offset_m);
  for (std::size_t i = 0; i < points.size(); ++i) {
    for (std::size_t k = 0; k < near.size() && contact[i] != Contact::kInBand; ++k) {
      contact[i] = std::max(contact[i], contactWith(*near[k], points[i], eye, eye_front[k]));
    }
  }
  return contact;
}

}  // namespace semmap
