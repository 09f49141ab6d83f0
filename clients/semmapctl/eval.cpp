#include "eval.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace semmap::tools {
namespace {

MeanStd meanStd(const std::vector<double>& v) {
  MeanStd s;
  if (v.empty()) return s;
  for (double x : v) s.mean += x;
  s.mean /= static_cast<double>(v.size());
  double var = 0.0;
  for (double x : v) var += (x - s.mean) * (x - s.mean);
  s.std = std::sqrt(var / static_cast<double>(v.size()));
  return s;
}

double centreDistance(const Point2& a, const Point2& b) { return std::hypot(a.x - b.x, a.y - b.y); }

nlohmann::json scoresJson(const ShapeScores& s) {
  auto ms = [](const MeanStd& m) { return nlohmann::json{{"mean", m.mean}, {"std", m.std}}; };
  return {{"iou", ms(s.iou)}, {"hausdorff_m", ms(s.hausdorff_m)}, {"com_m", ms(s.com_m)}};
}

}  // namespace

StatusOr<std::vector<GroundTruthObject>> readGroundTruth(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Status::NotFound("cannot open ground truth " + path);
  std::vector<GroundTruthObject> out;
  try {
    const auto j = nlohmann::json::parse(in);
    for (const auto& o : j.at("objects")) {
      GroundTruthObject g;
      g.id = o.at("id").get<std::string>();
      g.label = o.at("label").get<std::string>();
      g.difficult = o.value("difficult", false);
      for (const auto& p : o.at("footprint")) g.footprint.push_back({p.at(0).get<double>(), p.at(1).get<double>()});
      out.push_back(std::move(g));
    }
  } catch (const nlohmann::json::exception& e) {
    return Status::InvalidArgument(path + ": not a ground-truth file: " + e.what());
  }
  return out;
}

namespace {

struct ShapeSamples {
  std::vector<double> piou, phd, pcom, oiou, ohd, ocom;
  void add(const EvalMatch& e) {
    piou.push_back(e.polygon_iou);
    phd.push_back(e.polygon_hausdorff_m);
    pcom.push_back(e.polygon_com_m);
    oiou.push_back(e.obb_iou);
    ohd.push_back(e.obb_hausdorff_m);
    ocom.push_back(e.obb_com_m);
  }
  ShapeScores polygon() const { return {meanStd(piou), meanStd(phd), meanStd(pcom)}; }
  ShapeScores obb() const { return {meanStd(oiou), meanStd(ohd), meanStd(ocom)}; }
};

EvalMatch scorePair(const GroundTruthObject& gt, const storage::MapFeature& m, double match_iou) {
  EvalMatch e;
  e.gt_id = gt.id;
  e.map_id = m.id;
  e.label = m.label;
  e.polygon_iou = intersectionOverUnion(gt.footprint, m.footprint);
  e.tp = e.polygon_iou > match_iou;
  e.polygon_hausdorff_m = hausdorffDistance(gt.footprint, m.footprint);
  e.polygon_com_m = centreDistance(polygonCentroid(gt.footprint), polygonCentroid(m.footprint));
  const OrientedBox2 gt_obb = minAreaRectangle(convexHull(gt.footprint));
  e.obb_iou = intersectionOverUnion(gt_obb.polygon(), m.obb.polygon());
  e.obb_hausdorff_m = hausdorffDistance(gt_obb.polygon(), m.obb.polygon());
  e.obb_com_m = centreDistance(gt_obb.center, m.obb.center);
  return e;
}

// Greedy one-to-one matching by decreasing IoU over the same-label pairs
// with IoU > pair_iou: the map object matched to each ground-truth object,
// or -1. Pairs above match_iou come first, so the true positives are the
// same as a matching over those pairs alone.
std::vector<int> matchGreedily(const std::vector<GroundTruthObject>& gt, const std::vector<storage::MapFeature>& map,
                               const LabelPolicy& labels, double pair_iou) {
  struct Candidate {
    double iou;
    std::size_t g, m;
  };
  std::vector<Candidate> candidates;
  for (std::size_t g = 0; g < gt.size(); ++g) {
    for (std::size_t m = 0; m < map.size(); ++m) {
      if (!labels.canAssociate(gt[g].label, map[m].label)) continue;
      const double iou = intersectionOverUnion(gt[g].footprint, map[m].footprint);
      if (iou > pair_iou) candidates.push_back({iou, g, m});
    }
  }
  std::sort(candidates.begin(), candidates.end(), [](const Candidate& a, const Candidate& b) {
    if (a.iou != b.iou) return a.iou > b.iou;
    return a.g != b.g ? a.g < b.g : a.m < b.m;
  });
  std::vector<int> match_of_gt(gt.size(), -1);
  std::vector<bool> map_used(map.size(), false);
  for (const Candidate& c : candidates) {
    if (match_of_gt[c.g] >= 0 || map_used[c.m]) continue;
    match_of_gt[c.g] = static_cast<int>(c.m);
    map_used[c.m] = true;
  }
  return match_of_gt;
}

}  // namespace

EvalResult evaluate(const std::vector<GroundTruthObject>& gt, const std::vector<storage::MapFeature>& map,
                    const LabelPolicy& labels, const EvalConfig& config) {
  const std::vector<int> match_of_gt = matchGreedily(gt, map, labels, config.pair_iou);
  EvalResult r;
  r.gt = static_cast<int>(gt.size());
  ShapeSamples all, tp;
  for (std::size_t g = 0; g < gt.size(); ++g) {
    if (match_of_gt[g] >= 0) {
      EvalMatch e = scorePair(gt[g], map[static_cast<std::size_t>(match_of_gt[g])], config.match_iou);
      all.add(e);
      if (e.tp) tp.add(e);
      r.tp += e.tp ? 1 : 0;
      if (!e.tp) r.missed_gt.push_back(gt[g].id);
      r.matches.push_back(std::move(e));
    } else {
      r.missed_gt.push_back(gt[g].id);
    }
  }
  r.fp = static_cast<int>(map.size()) - r.tp;
  r.polygon = all.polygon();
  r.obb = all.obb();
  r.polygon_tp = tp.polygon();
  r.obb_tp = tp.obb();
  return r;
}

nlohmann::json evalToJson(const EvalResult& r) {
  nlohmann::json matches = nlohmann::json::array();
  for (const EvalMatch& m : r.matches) {
    matches.push_back(
        {{"gt", m.gt_id},
         {"map", m.map_id},
         {"label", m.label},
         {"tp", m.tp},
         {"polygon", {{"iou", m.polygon_iou}, {"hausdorff_m", m.polygon_hausdorff_m}, {"com_m", m.polygon_com_m}}},
         {"obb", {{"iou", m.obb_iou}, {"hausdorff_m", m.obb_hausdorff_m}, {"com_m", m.obb_com_m}}}});
  }
  return {{"gt", r.gt},
          {"tp", r.tp},
          {"fp", r.fp},
          {"pairs", r.matches.size()},
          {"polygon", scoresJson(r.polygon)},
          {"obb", scoresJson(r.obb)},
          {"polygon_tp", scoresJson(r.polygon_tp)},
          {"obb_tp", scoresJson(r.obb_tp)},
          {"matches", matches},
          {"missed", r.missed_gt}};
}

std::string evalToTable(const EvalResult& r) {
  std::ostringstream out;
  char line[160];
  std::snprintf(line, sizeof line, "TP %d / %d ground-truth objects, FP %d; %zu matched same-label pairs\n\n", r.tp,
                r.gt, r.fp, r.matches.size());
  out << line;
  out << "over        | IoU mean +- std | Hausdorff m mean +- std | CoM m mean +- std\n";
  out << "------------|-----------------|-------------------------|------------------\n";
  auto row = [&](const char* name, const ShapeScores& s) {
    std::snprintf(line, sizeof line, "%-11s | %.3f +- %.3f   | %.3f +- %.3f           | %.3f +- %.3f\n", name,
                  s.iou.mean, s.iou.std, s.hausdorff_m.mean, s.hausdorff_m.std, s.com_m.mean, s.com_m.std);
    out << line;
  };
  row("polygon", r.polygon);
  row("obb", r.obb);
  row("polygon TP", r.polygon_tp);
  row("obb TP", r.obb_tp);
  out << "\n(polygon, obb: all matched pairs, the headline; TP: true positives only)\n";
  out << "\nper object (polygon IoU / Hausdorff m / CoM m):\n";
  for (const EvalMatch& m : r.matches) {
    std::snprintf(line, sizeof line, "  %-12s -> map %-6s %-18s %.3f / %.3f / %.3f%s\n", m.gt_id.c_str(),
                  m.map_id.c_str(), m.label.c_str(), m.polygon_iou, m.polygon_hausdorff_m, m.polygon_com_m,
                  m.tp ? "" : "  (not a TP)");
    out << line;
  }
  for (const std::string& id : r.missed_gt) {
    const bool paired =
        std::any_of(r.matches.begin(), r.matches.end(), [&](const EvalMatch& m) { return m.gt_id == id; });
    if (!paired) out << "  " << id << " -> no match\n";
  }
  return out.str();
}

}  // namespace semmap::tools
