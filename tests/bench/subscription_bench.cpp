#include "subscription_bench.h"

#include <chrono>
#include <memory>
#include <sstream>

#include "dataset.h"
#include "semmap/core/mapper.h"
#include "semmap/core/standing_query.h"
#include "synthetic_map.h"

namespace semmap::bench {
namespace {

using Clock = std::chrono::steady_clock;

constexpr double kRegionRadiusM = 1.5;  // a work area: "anything new at the counter"
constexpr double kNearWithinM = 0.5;    // "a chair within half a metre of the table"

// The i-th of the planner-like subscriptions: a region, "on" and "near"
// query in turn, over the synthetic classes, around the scene's centre.
Relation relationNumber(std::size_t i, Point2 centre) {
  const std::vector<std::string>& terms = syntheticQueryTerms();
  Relation r;
  r.subject.labels = {terms[i % terms.size()]};
  switch (i % 3) {
    case 0: {
      r.kind = Relation::Kind::kMatches;
      r.subject.region = CircleRegion{{centre.x + 0.1 * static_cast<double>(i % 7), centre.y}, kRegionRadiusM};
      r.subject.region_test = RegionTest::kIntersects;
      break;
    }
    case 1:
      r.kind = Relation::Kind::kOn;
      r.reference.labels = {"table"};
      break;
    default:
      r.kind = Relation::Kind::kNear;
      r.reference.labels = {terms[(i + 3) % terms.size()]};
      r.within_m = kNearWithinM;
      break;
  }
  return r;
}

// The changed objects of a frame's change set.
std::vector<ObjectId> changedIds(const ChangeSet& changes) {
  std::vector<ObjectId> ids;
  for (const auto* list : {&changes.created, &changes.updated, &changes.removed}) {
    for (const ObjectChange& c : *list) ids.push_back(c.id);
  }
  return ids;
}

}  // namespace

StatusOr<BenchReport> runSubscriptionBench(const SubscriptionBenchOptions& options) {
  SEMMAP_ASSIGN_OR_RETURN(const tools::Dataset dataset, tools::loadDataset(options.data_dir));
  const std::size_t frames =
      options.max_frames ? std::min(options.max_frames, dataset.frames.size()) : dataset.frames.size();
  if (frames == 0) return Status::InvalidArgument("the dataset has no frames");
  // The synthetic floor is centred on the first camera's position, so the
  // frames see (and change) some of its objects as well as their own.
  SEMMAP_ASSIGN_OR_RETURN(const Frame first, tools::loadFrameWithoutDepth(dataset, 0));
  const Point2 centre{first.T_map_camera(0, 3), first.T_map_camera(1, 3)};
  SyntheticMapOptions synthetic;
  synthetic.objects = options.objects;
  synthetic.with_clouds = true;
  const double side = syntheticFloorSideM(synthetic);
  synthetic.origin_x = centre.x - 0.5 * side;
  synthetic.origin_y = centre.y - 0.5 * side;
  const ObjectMap objects = buildSyntheticMap(synthetic);

  const MapperConfig config;  // semmapd's defaults
  SEMMAP_ASSIGN_OR_RETURN(Mapper mapper, Mapper::restore(config, objects, 0, 0, {}));
  std::vector<StandingQuery> queries;
  for (std::size_t i = 0; i < options.subscriptions; ++i) {
    SEMMAP_ASSIGN_OR_RETURN(StandingQuery q, StandingQuery::create(relationNumber(i, centre), config.labels));
    q.start(mapper.objects());
    queries.push_back(std::move(q));
  }

  // As the map's writer does: the frame, then every subscription on its
  // change set and the map it left.
  std::vector<double> frame_ms, subscriptions_ms, total_ms;
  std::size_t transitions = 0;
  for (std::size_t i = 0; i < frames; ++i) {
    SEMMAP_ASSIGN_OR_RETURN(Frame frame, tools::loadFrame(dataset, i));
    frame.robot_id = "bench";
    const auto started = Clock::now();
    SEMMAP_ASSIGN_OR_RETURN(const FrameResult result, mapper.apply(frame));
    const auto applied = Clock::now();
    if (!result.changes.empty()) {
      const std::vector<ObjectId> changed = changedIds(result.changes);
      PairGeometry geometry;
      for (StandingQuery& q : queries) transitions += q.apply(changed, mapper.objects(), &geometry).size();
    }
    const auto evaluated = Clock::now();
    frame_ms.push_back(msBetween(started, applied));
    subscriptions_ms.push_back(msBetween(applied, evaluated));
    total_ms.push_back(msBetween(started, evaluated));
  }
  const LatencySummary a = summarize(frame_ms), b = summarize(total_ms), s = summarize(subscriptions_ms);

  BenchReport report;
  report.json = {{"benchmark", "subscriptions"},
                 {"dataset", options.data_dir},
                 {"frames", frames},
                 {"objects", objects.size()},
                 {"subscriptions", options.subscriptions},
                 {"frame_ms", toJson(a)},
                 {"with_subscriptions_ms", toJson(b)},
                 {"subscriptions_ms", toJson(s)},
                 {"ratio_median", a.median > 0 ? b.median / a.median : 0.0},
                 {"transitions", transitions}};
  std::ostringstream t;
  t << "subscriptions: " << frames << " frames of " << options.data_dir << " into a map of " << objects.size()
    << " objects\n";
  t << "  frame:                 median " << a.median << " ms, p95 " << a.p95 << " ms\n";
  t << "  frame + " << options.subscriptions << " subscriptions: median " << b.median << " ms, p95 " << b.p95
    << " ms  (median x" << (a.median > 0 ? b.median / a.median : 0.0) << ")\n";
  t << "  the subscriptions alone: median " << s.median << " ms, p95 " << s.p95 << " ms\n";
  t << "  transitions: " << transitions << "\n";
  report.table = t.str();
  return report;
}

}  // namespace semmap::bench
