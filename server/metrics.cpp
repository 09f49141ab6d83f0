#include "metrics.h"

#include <algorithm>
#include <charconv>
#include <limits>

namespace semmap::server {
namespace {

// A frame stage takes from tens of microseconds (likelihood) to about a
// second (a large frame on a slow machine).
const std::vector<double> kFrameBucketsS = {0.0001, 0.00025, 0.0005, 0.001, 0.0025, 0.005, 0.01,
                                            0.025,  0.05,    0.1,    0.25,  0.5,    1.0,  2.5};
// A query takes from microseconds (one object by id) to tens of
// milliseconds (a large map's full listing).
const std::vector<double> kQueryBucketsS = {0.00001, 0.000025, 0.00005, 0.0001, 0.00025, 0.0005, 0.001,
                                            0.0025,  0.005,    0.01,    0.025,  0.05,    0.1,    0.5};

std::string number(double v) {
  if (v == std::numeric_limits<double>::infinity()) return "+Inf";
  char text[32];
  const auto [end, error] = std::to_chars(text, text + sizeof text, v);  // shortest that reads back as v
  return std::string(text, error == std::errc() ? end : text);
}

// Label values are map names ([A-Za-z0-9_.-]) and fixed words, but escape
// anyway: the format requires it for \, " and newlines.
std::string escape(std::string_view value) {
  std::string out;
  for (char c : value) {
    if (c == '\\' || c == '"') out += '\\';
    if (c == '\n') {
      out += "\\n";
      continue;
    }
    out += c;
  }
  return out;
}

void header(std::string& out, const char* name, const char* type, const char* help) {
  out += "# HELP ";
  out += name;
  out += ' ';
  out += help;
  out += "\n# TYPE ";
  out += name;
  out += ' ';
  out += type;
  out += '\n';
}

}  // namespace

Histogram::Histogram(std::vector<double> upper_bounds_s)
    : upper_bounds_(std::move(upper_bounds_s)), counts_(upper_bounds_.size() + 1, 0) {}

void Histogram::observe(double seconds) {
  const auto bucket = std::lower_bound(upper_bounds_.begin(), upper_bounds_.end(), seconds) - upper_bounds_.begin();
  ++counts_[static_cast<std::size_t>(bucket)];
  sum_ += seconds;
  ++count_;
}

void Histogram::render(const std::string& name, const std::string& labels, std::string& out) const {
  const std::string sep = labels.empty() ? "" : ",";
  std::uint64_t cumulative = 0;
  for (std::size_t i = 0; i <= upper_bounds_.size(); ++i) {
    cumulative += counts_[i];
    const double bound = i < upper_bounds_.size() ? upper_bounds_[i] : std::numeric_limits<double>::infinity();
    out += name + "_bucket{" + labels + sep + "le=\"" + number(bound) + "\"} " + std::to_string(cumulative) + "\n";
  }
  const std::string braces = labels.empty() ? "" : "{" + labels + "}";
  out += name + "_sum" + braces + " " + number(sum_) + "\n";
  out += name + "_count" + braces + " " + std::to_string(count_) + "\n";
}

Metrics::Metrics() : frame_stages_(std::size(kFrameStages), Histogram(kFrameBucketsS)) {}

void Metrics::observeFrame(const std::vector<double>& stage_ms) {
  MutexLock lock(mutex_);
  for (std::size_t i = 0; i < std::min(stage_ms.size(), frame_stages_.size()); ++i) {
    frame_stages_[i].observe(stage_ms[i] / 1000.0);
  }
}

void Metrics::observeQuery(std::string_view method, std::string_view transport, double seconds) {
  MutexLock lock(mutex_);
  auto [it, added] = queries_.try_emplace({std::string(method), std::string(transport)}, kQueryBucketsS);
  it->second.observe(seconds);
}

void Metrics::countHttpResponse(int status) {
  MutexLock lock(mutex_);
  ++http_responses_[status];
}

void Metrics::streamOpened(std::string_view transport) {
  MutexLock lock(mutex_);
  ++open_streams_[std::string(transport)];
}

void Metrics::streamClosed(std::string_view transport) {
  MutexLock lock(mutex_);
  --open_streams_[std::string(transport)];
}

std::string Metrics::render(const std::vector<std::pair<std::string, MapStats>>& maps) const {
  std::string out;
  const auto per_map = [&](const char* name, const char* type, const char* help, auto value) {
    header(out, name, type, help);
    for (const auto& [map, stats] : maps) {
      out += std::string(name) + "{map=\"" + escape(map) + "\"} " + std::to_string(value(stats)) + "\n";
    }
  };
  per_map("semmap_frames_applied_total", "counter", "Frames applied to the map.",
          [](const MapStats& s) { return s.frames_applied; });
  per_map("semmap_frames_rejected_total", "counter", "Frames refused by the map (bad input, a robot beyond server.max_robots_per_map, or a commit that failed).",
          [](const MapStats& s) { return s.frames_rejected; });
  per_map("semmap_frames_dropped_total", "counter",
          "Frames refused because the map's queue was full (server.queue_full_policy drop_oldest or reject).",
          [](const MapStats& s) { return s.frames_dropped; });
  per_map("semmap_objects", "gauge", "Objects in the map.", [](const MapStats& s) { return s.object_count; });
  per_map("semmap_queue_depth", "gauge", "Frames waiting for the map's writer.",
          [](const MapStats& s) { return s.queue_depth; });
  per_map("semmap_map_version", "gauge", "The map's version (bumped by every frame that changed it).",
          [](const MapStats& s) { return s.map_version; });
  per_map("semmap_watch_history_events", "gauge",
          "Change events held for watchers to resume from (at most about server.watch_history_events).",
          [](const MapStats& s) { return s.history_events; });

  MutexLock lock(mutex_);
  header(out, "semmap_frame_stage_seconds", "histogram", "Time per frame and pipeline stage.");
  for (std::size_t i = 0; i < frame_stages_.size(); ++i) {
    frame_stages_[i].render("semmap_frame_stage_seconds", "stage=\"" + std::string(kFrameStages[i]) + "\"", out);
  }
  header(out, "semmap_query_seconds", "histogram", "Time to answer a query, by method and transport.");
  for (const auto& [key, histogram] : queries_) {
    histogram.render("semmap_query_seconds",
                     "method=\"" + escape(key.first) + "\",transport=\"" + escape(key.second) + "\"", out);
  }
  header(out, "semmap_http_requests_total", "counter", "HTTP responses, by status code.");
  for (const auto& [code, count] : http_responses_) {
    out += "semmap_http_requests_total{code=\"" + std::to_string(code) + "\"} " + std::to_string(count) + "\n";
  }
  header(out, "semmap_event_streams", "gauge", "Open change-event streams (gRPC Watch, HTTP Server-Sent Events).");
  for (const char* transport : {"grpc", "http"}) {
    const auto it = open_streams_.find(transport);
    out += std::string("semmap_event_streams{transport=\"") + transport + "\"} " +
           std::to_string(it == open_streams_.end() ? 0 : it->second) + "\n";
  }
  return out;
}

}  // namespace semmap::server
