#include "query_bench.h"

#include <chrono>
#include <csignal>
#include <functional>
#include <mutex>
#include <random>
#include <sstream>
#include <thread>

#include <grpcpp/grpcpp.h>
#include <sys/resource.h>
#include <unistd.h>

#include <fstream>

#include "semmap/client/client.h"
#include "semmap/core/queries.h"
#include "semmap/v1/maps.grpc.pb.h"
#include "semmap/v1/query.grpc.pb.h"
#include "server_process.h"
#include "synthetic_map.h"

namespace semmap::bench {
namespace {

using Clock = std::chrono::steady_clock;

constexpr const char* kMapName = "bench";
constexpr double kNearWithinM = 1.0;          // "cups within a metre of the coffee machine"
constexpr std::uint32_t kNearestK = 3;        // "the three nearest chairs"
constexpr double kRegionRadiusM = 2.0;        // a room-sized circle: ~25 objects at 2 per m^2
constexpr std::size_t kInputCount = 4096;     // distinct random inputs, cycled
constexpr int kWarmupQueries = 20;            // first calls fill caches; not recorded
constexpr std::size_t kMaxQueries = 200'000;  // per kind: enough samples for a p99
constexpr std::uint64_t kInputSeed = 7;
constexpr double kServerWaitS = 30.0;
constexpr auto kCallTimeout = std::chrono::seconds(30);  // as semmap::client's default

// One query's random inputs; each kind uses the fields it needs.
struct QueryInput {
  Point2 point;
  std::string term;
  ObjectId reference;
};

std::vector<QueryInput> makeInputs(std::size_t objects, double side_m) {
  std::mt19937_64 rng(kInputSeed);
  std::uniform_real_distribution<double> coordinate(0.0, side_m);
  std::uniform_int_distribution<std::size_t> term(0, syntheticQueryTerms().size() - 1);
  std::uniform_int_distribution<std::uint64_t> id(1, objects);  // synthetic ids are 1..N
  std::vector<QueryInput> inputs(kInputCount);
  for (QueryInput& in : inputs) {
    in.point = {coordinate(rng), coordinate(rng)};
    in.term = syntheticQueryTerms()[term(rng)];
    in.reference = ObjectId{id(rng)};
  }
  return inputs;
}

ObjectFilter labelFilterOf(const std::string& term) {
  ObjectFilter f;
  f.labels = {term};
  return f;
}

struct KindResult {
  LatencySummary latency;
  double mean_results = 0.0;
};

// Runs `query(input)` (returning its result count) for `seconds` over the
// inputs in turn, one call at a time, timing each call.
template <typename Query>
StatusOr<KindResult> measure(const std::vector<QueryInput>& inputs, double seconds, Query&& query) {
  for (int i = 0; i < kWarmupQueries; ++i) {
    StatusOr<std::size_t> r = query(inputs[static_cast<std::size_t>(i) % inputs.size()]);
    if (!r.ok()) return r.status();
  }
  std::vector<double> samples;
  std::size_t results = 0;
  const auto deadline =
      Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  for (std::size_t i = 0; samples.size() < kMaxQueries; ++i) {
    const QueryInput& in = inputs[i % inputs.size()];
    const auto start = Clock::now();
    if (start >= deadline) break;
    StatusOr<std::size_t> r = query(in);
    samples.push_back(msBetween(start, Clock::now()));
    if (!r.ok()) return r.status();
    results += *r;
  }
  KindResult k;
  k.mean_results = samples.empty() ? 0.0 : static_cast<double>(results) / static_cast<double>(samples.size());
  k.latency = summarize(std::move(samples));
  return k;
}

nlohmann::json kindJson(const KindResult& k) {
  nlohmann::json j = toJson(k.latency);
  j["mean_results"] = k.mean_results;
  return j;
}

// CPU seconds (user + system) a process has used so far: this process from
// getrusage, another from /proc/PID/stat (in clock ticks); -1 if unreadable.
double cpuSecondsOfSelf() {
  rusage usage{};
  if (getrusage(RUSAGE_SELF, &usage) != 0) return -1.0;
  auto seconds = [](const timeval& t) { return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_usec) * 1e-6; };
  return seconds(usage.ru_utime) + seconds(usage.ru_stime);
}

double cpuSecondsOf(pid_t pid) {
  std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
  std::string line;
  if (!std::getline(stat, line)) return -1.0;
  // Fields after the command name (which may hold spaces, in parentheses):
  // state is field 3, utime and stime fields 14 and 15.
  const std::size_t after_name = line.rfind(')');
  if (after_name == std::string::npos) return -1.0;
  std::istringstream fields(line.substr(after_name + 1));
  std::string skipped;
  for (int field = 3; field < 14; ++field) fields >> skipped;
  double utime = 0.0, stime = 0.0;
  if (!(fields >> utime >> stime)) return -1.0;
  return (utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
}

struct GrpcResult {
  double qps = 0.0;
  std::size_t errors = 0;
  std::string first_error;
  LatencySummary latency;
  // CPU time per answered call, in microseconds, of the semmapd child and
  // of this process's client threads (-1 when it could not be read): with
  // both on the same cores, what each side costs of the throughput.
  double server_cpu_us_per_call = -1.0, client_cpu_us_per_call = -1.0;
};

// `clients` threads, each with its own channel (its own connection) and
// completion queue, each keeping `in_flight` calls in flight for `seconds`:
// a call's reply starts the next, as many independent callers would. (One
// blocking call per thread measures the client's thread switches more than
// the server: on 2 cores that capped the server at a third of this.)
// `start` begins one asynchronous call.
template <typename Service, typename Request, typename Response, typename Start>
GrpcResult measureGrpc(const test_support::ServerProcess& server, const std::vector<Request>& requests,
                       std::size_t clients, std::size_t in_flight, double seconds, Start&& start) {
  const std::string& address = server.address();
  struct Call {
    grpc::ClientContext context;
    Response response;
    grpc::Status status;
    Clock::time_point started;
    std::unique_ptr<grpc::ClientAsyncResponseReader<Response>> reader;
  };
  std::mutex mutex;  // guards the merged results below
  std::vector<double> all_samples;
  std::size_t errors = 0;
  std::string first_error;
  const auto started = Clock::now() + std::chrono::milliseconds(200);  // after every thread has connected
  const auto deadline = started + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
  Clock::time_point last_reply = started;  // calls started before the deadline finish after it
  std::vector<std::thread> threads;
  for (std::size_t t = 0; t < clients; ++t) {
    threads.emplace_back([&, t] {
      grpc::ChannelArguments args;
      args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);  // a connection of its own
      const auto channel = grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
      const auto stub = Service::NewStub(channel);
      std::vector<double> samples;
      std::size_t my_errors = 0;
      std::string my_first_error;  // of a call, or the connection
      const auto wait = std::chrono::duration_cast<std::chrono::system_clock::duration>(
          std::chrono::duration<double>(kServerWaitS));
      const bool connected = channel->WaitForConnected(std::chrono::system_clock::now() + wait);
      if (!connected) my_first_error = "could not connect to " + address;
      grpc::CompletionQueue queue;
      std::size_t next = t, pending = 0;
      auto begin = [&] {
        auto* call = new Call;
        call->started = Clock::now();
        call->context.set_deadline(std::chrono::system_clock::now() + kCallTimeout);
        call->reader = start(*stub, &call->context, requests[next % requests.size()], &queue);
        call->reader->Finish(&call->response, &call->status, call);
        next += clients;
        ++pending;
      };
      std::this_thread::sleep_until(started);
      if (connected) {
        for (std::size_t i = 0; i < in_flight; ++i) begin();
      }
      void* tag;
      bool ok;
      Clock::time_point my_last_reply = started;
      while (pending > 0 && queue.Next(&tag, &ok)) {
        std::unique_ptr<Call> call(static_cast<Call*>(tag));
        --pending;
        my_last_reply = Clock::now();
        samples.push_back(msBetween(call->started, my_last_reply));
        if (!call->status.ok() && my_errors++ == 0) my_first_error = call->status.error_message();
        if (my_last_reply < deadline) begin();
      }
      std::lock_guard lock(mutex);
      last_reply = std::max(last_reply, my_last_reply);
      all_samples.insert(all_samples.end(), samples.begin(), samples.end());
      errors += my_errors;
      if (first_error.empty()) first_error = my_first_error;
    });
  }
  // CPU time over the calls' window (the connections were made before it).
  std::this_thread::sleep_until(started);
  const double server_cpu_before = cpuSecondsOf(server.pid()), client_cpu_before = cpuSecondsOfSelf();
  for (std::thread& t : threads) t.join();
  const double server_cpu_after = cpuSecondsOf(server.pid()), client_cpu_after = cpuSecondsOfSelf();
  GrpcResult r;
  const double elapsed_s = msBetween(started, last_reply) / 1000.0;
  const std::size_t answered = all_samples.size() - errors;
  r.qps = elapsed_s > 0.0 ? static_cast<double>(answered) / elapsed_s : 0.0;
  if (answered > 0 && server_cpu_before >= 0.0 && server_cpu_after >= 0.0) {
    r.server_cpu_us_per_call = (server_cpu_after - server_cpu_before) * 1e6 / static_cast<double>(answered);
  }
  if (answered > 0 && client_cpu_before >= 0.0 && client_cpu_after >= 0.0) {
    r.client_cpu_us_per_call = (client_cpu_after - client_cpu_before) * 1e6 / static_cast<double>(answered);
  }
  r.errors = errors;
  r.first_error = first_error;
  r.latency = summarize(std::move(all_samples));
  return r;
}

}  // namespace

StatusOr<BenchReport> runQueryBench(const QueryBenchOptions& options) {
  if (options.clients == 0) return Status::InvalidArgument("--clients must be at least 1");
  const LabelPolicy labels = LabelPolicy::defaults();
  BenchReport report;
  nlohmann::json& j = report.json;
  j["benchmark"] = "query";
  j["clients"] = options.clients;
  j["in_flight"] = options.in_flight;
  j["seconds"] = options.seconds;
  TextTable local({"objects", "near p50 ms", "near p99 ms", "nearest p50 ms", "nearest p99 ms", "region p50 ms",
                   "region p99 ms", "label p50 ms", "label p99 ms"});
  TextTable remote({"objects", "near qps", "near p50 ms", "near p99 ms", "near CPU us/call server / client",
                    "nearest qps", "nearest p50 ms", "nearest p99 ms", "nearest CPU us/call server / client",
                    "GetMap qps", "GetMap p50 ms", "GetMap p99 ms", "GetMap CPU us/call server / client",
                    "semmapd start s"});
  std::ostringstream results_line;

  for (std::size_t n : options.objects) {
    SyntheticMapOptions map_options;
    map_options.objects = n;
    const auto build_started = Clock::now();
    const ObjectMap map = buildSyntheticMap(map_options);
    nlohmann::json& m = j["maps"][std::to_string(n)];
    m["build_s"] = msBetween(build_started, Clock::now()) / 1000.0;
    m["floor_side_m"] = syntheticFloorSideM(map_options);
    const std::vector<QueryInput> inputs = makeInputs(n, syntheticFloorSideM(map_options));

    auto near = [&](const QueryInput& in) -> StatusOr<std::size_t> {
      ObjectFilter reference;
      reference.ids = {in.reference};
      auto r = nearPairs(map, labels, labelFilterOf(in.term), reference, kNearWithinM);
      if (!r.ok()) return r.status();
      return r->size();
    };
    auto nearest = [&](const QueryInput& in) -> StatusOr<std::size_t> {
      auto r = nearestObjects(map, labels, in.point, kNearestK, labelFilterOf(in.term));
      if (!r.ok()) return r.status();
      return r->size();
    };
    auto region = [&](const QueryInput& in) -> StatusOr<std::size_t> {
      ObjectFilter f;
      f.region = CircleRegion{in.point, kRegionRadiusM};
      auto r = findObjects(map, labels, f);
      if (!r.ok()) return r.status();
      return r->size();
    };
    auto label = [&](const QueryInput& in) -> StatusOr<std::size_t> {
      auto r = findObjects(map, labels, labelFilterOf(in.term));
      if (!r.ok()) return r.status();
      return r->size();
    };
    std::vector<std::string> row = {std::to_string(n)};
    const std::pair<const char*, std::function<StatusOr<std::size_t>(const QueryInput&)>> kinds[] = {
        {"near", near}, {"nearest", nearest}, {"region", region}, {"label", label}};
    results_line << n << " objects, mean results per query:";
    for (const auto& [kind, query] : kinds) {
      StatusOr<KindResult> k = measure(inputs, options.seconds, query);
      if (!k.ok()) return k.status().withContext(std::string(kind) + " query on " + std::to_string(n) + " objects");
      m["in_process_ms"][kind] = kindJson(*k);
      row.push_back(fixed(k->latency.median, 4));
      row.push_back(fixed(k->latency.p99, 4));
      results_line << " " << kind << " " << fixed(k->mean_results, 1);
    }
    results_line << "\n";
    local.addRow(row);

    if (!options.grpc) continue;
    StatusOr<ScratchDir> scratch = ScratchDir::create("query");
    if (!scratch.ok()) return scratch.status();
    const std::string db = scratch->path() + "/map.db";
    SEMMAP_RETURN_IF_ERROR(storeSyntheticMap(map, db, kMapName));
    const auto server_started = Clock::now();
    StatusOr<std::unique_ptr<test_support::ServerProcess>> server =
        test_support::ServerProcess::start(options.semmapd, {"--db", db}, scratch->path() + "/semmapd.log");
    if (!server.ok()) return server.status().withContext("starting " + options.semmapd);
    m["semmapd_start_s"] = msBetween(server_started, Clock::now()) / 1000.0;

    std::vector<v1::NearRequest> near_requests;
    std::vector<v1::NearestRequest> nearest_requests;
    for (const QueryInput& in : inputs) {
      v1::NearRequest& near = near_requests.emplace_back();
      near.set_map(kMapName);
      *near.mutable_subject() = client::labelFilter({in.term});
      near.mutable_reference()->add_ids(in.reference.value);
      near.set_within_m(kNearWithinM);
      v1::NearestRequest& nearest = nearest_requests.emplace_back();
      nearest.set_map(kMapName);
      nearest.mutable_point()->set_x(in.point.x);
      nearest.mutable_point()->set_y(in.point.y);
      nearest.set_k(kNearestK);
      *nearest.mutable_filter() = client::labelFilter({in.term});
    }
    std::vector<std::string> remote_row = {std::to_string(n)};
    auto record = [&](const char* kind, const GrpcResult& g) -> Status {
      if (g.errors == g.latency.count) {  // none answered (or none connected)
        return Status::Internal(std::string("no gRPC ") + kind + " query succeeded; the first error: " + g.first_error);
      }
      m["grpc"][kind] = {{"qps", g.qps},
                         {"errors", g.errors},
                         {"latency_ms", toJson(g.latency)},
                         {"server_cpu_us_per_call", g.server_cpu_us_per_call},
                         {"client_cpu_us_per_call", g.client_cpu_us_per_call}};
      if (g.errors) m["grpc"][kind]["first_error"] = g.first_error;
      remote_row.push_back(fixed(g.qps, 0));
      remote_row.push_back(fixed(g.latency.median, 3));
      remote_row.push_back(fixed(g.latency.p99, 3));
      remote_row.push_back(fixed(g.server_cpu_us_per_call, 1) + " / " + fixed(g.client_cpu_us_per_call, 1));
      return Status::Ok();
    };
    SEMMAP_RETURN_IF_ERROR(record(
        "near", measureGrpc<v1::QueryService, v1::NearRequest, v1::PairsResponse>(
                    **server, near_requests, options.clients, options.in_flight, options.seconds,
                    [](v1::QueryService::Stub& stub, grpc::ClientContext* c, const v1::NearRequest& r,
                       grpc::CompletionQueue* q) { return stub.AsyncNear(c, r, q); })));
    SEMMAP_RETURN_IF_ERROR(record(
        "nearest", measureGrpc<v1::QueryService, v1::NearestRequest, v1::NearestResponse>(
                       **server, nearest_requests, options.clients, options.in_flight, options.seconds,
                       [](v1::QueryService::Stub& stub, grpc::ClientContext* c, const v1::NearestRequest& r,
                          grpc::CompletionQueue* q) { return stub.AsyncNearest(c, r, q); })));
    // The same calls to a method that does next to nothing (the map's
    // counters): what gRPC, the kernel's loopback and the client cost
    // without a query.
    v1::GetMapRequest get_map;
    get_map.set_name(kMapName);
    SEMMAP_RETURN_IF_ERROR(record(
        "get_map", measureGrpc<v1::MapService, v1::GetMapRequest, v1::MapInfo>(
                       **server, std::vector<v1::GetMapRequest>{get_map}, options.clients, options.in_flight,
                       options.seconds,
                       [](v1::MapService::Stub& stub, grpc::ClientContext* c, const v1::GetMapRequest& r,
                          grpc::CompletionQueue* q) { return stub.AsyncGetMap(c, r, q); })));
    remote_row.push_back(fixed(m["semmapd_start_s"].get<double>(), 2));
    remote.addRow(remote_row);
    (*server)->stop(SIGTERM);
  }

  std::ostringstream table;
  table << "queries on synthetic maps (redkitchen's class mix and sizes, 2 objects per m^2)\n\n"
        << "in process, one thread, " << options.seconds << " s per kind:\n"
        << local.render() << results_line.str();
  if (options.grpc) {
    table << "\nover gRPC on loopback, " << options.clients << " client threads (own connection each), "
          << options.in_flight << " calls in flight per thread, " << options.seconds << " s per kind:\n"
          << remote.render();
  }
  report.table = table.str();
  return report;
}

}  // namespace semmap::bench
