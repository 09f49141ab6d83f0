#include "services.h"

#include <spdlog/spdlog.h>

#include <unistd.h>

#include <chrono>
#include <deque>
#include <filesystem>
#include <fstream>

#include "convert.h"

namespace semmap::server {
namespace {

using Clock = std::chrono::steady_clock;

double msSince(Clock::time_point t) { return std::chrono::duration<double, std::milli>(Clock::now() - t).count(); }

grpc::ServerUnaryReactor* finish(grpc::CallbackServerContext* call, const Status& status) {
  grpc::ServerUnaryReactor* reactor = call->DefaultReactor();
  reactor->Finish(toGrpc(status));
  return reactor;
}

const Status kShuttingDown = Status::Unavailable("semmapd is shutting down; reconnect when it is back");

// A server stream refused before it started: it carries the error only.
template <typename Message>
class RefusedStream final : public grpc::ServerWriteReactor<Message> {
 public:
  explicit RefusedStream(const Status& status) { this->Finish(toGrpc(status)); }
  void OnDone() override { delete this; }
};

// The call's "authorization" metadata ("Bearer TOKEN"), empty when absent.
std::string credentialsOf(const grpc::CallbackServerContext* call) {
  const auto& metadata = call->client_metadata();
  const auto it = metadata.find("authorization");
  return it == metadata.end() ? std::string() : std::string(it->second.data(), it->second.size());
}

// One Ingest stream. Reads one frame at a time: decodes it, submits it to its
// map and reads the next once the map has queued it (a full queue pauses the
// stream). Replies are written in completion order, one write at a time; a
// client that does not read them (or grants no flow-control window) pauses
// the stream too, once kMaxUnsentReplies frames are unanswered. The stream
// finishes when the client half-closes (or shutdown stops reading) and every
// submitted frame has been answered.
//
// Locking: mutex_ guards the state marked so (the compiler checks it). gRPC's
// Start* and Finish calls are made after unlocking, since their reactions
// may run on any thread: code under the lock decides a Step, act() takes it.
class IngestReactor final : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  // Frames read but not yet answered on the wire (in their map, or replies
  // waiting to be written): what one stream holds in memory, a few hundred
  // bytes a reply, so that the frame queue's backpressure reaches a client
  // that reads no replies.
  static constexpr std::size_t kMaxUnsentReplies = 256;

  IngestReactor(ServiceContext context, grpc::CallbackServerContext* call)
      : context_(context), call_(call), forwarded_(call->client_metadata().count(kForwardedMetadata) > 0) {
    stopper_ = std::make_shared<Waker>([this] { stop(); });
    context_.streams.add(stopper_);
    if (context_.streams.stopping()) {
      stop();
      return;
    }
    if (Status allowed = context_.auth.check(credentialsOf(call), Role::kIngest, "Ingest"); !allowed.ok()) {
      Step step;
      {
        MutexLock lock(mutex_);
        reading_done_ = true;
        refusal_ = toGrpc(allowed);
        step = finishStep();
      }
      act(step);
      return;
    }
    readNext();
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      Step step;
      {
        MutexLock lock(mutex_);
        reading_done_ = true;
        step = finishStep();
      }
      act(step);
      return;
    }
    ++messages_read_;
    if (Status parsed = parseIngestRequest(message_, messages_read_, &request_); !parsed.ok()) {
      return answerAndReadNext(v1::IngestReply(), parsed);  // gRPC delimits messages: the next one is intact
    }
    {
      MutexLock lock(mutex_);
      if (reading_done_) return;  // stopped while this frame was on its way: never acknowledged
    }
    submit(Clock::now());
  }

  void OnWriteDone(bool ok) override {
    bool resume = false;
    Step step;
    {
      MutexLock lock(mutex_);
      replies_.pop_front();
      writing_ = false;
      if (!ok) broken_ = true;  // the client is gone: answers are dropped
      // A broken stream reads on too: the read fails and ends the stream.
      if (read_paused_ && (broken_ || unanswered() < kMaxUnsentReplies)) {
        read_paused_ = false;
        resume = true;
      }
      step = nextStep();
    }
    act(step);
    if (resume) readNext();
  }

  void OnDone() override {
    stopper_->disarm();
    context_.streams.remove(stopper_);
    delete this;
  }

 private:
  // What to do once the lock is let go: write reply_bytes_, or finish.
  struct Step {
    bool write = false;
    std::optional<grpc::Status> finish;
  };

  void act(const Step& step) SEMMAP_EXCLUDES(mutex_) {
    if (step.write) StartWrite(&reply_bytes_);
    if (step.finish) Finish(*step.finish);
  }

  void submit(Clock::time_point started) SEMMAP_EXCLUDES(mutex_) {
    const v1::Frame& wire = request_.frame();
    v1::IngestReply reply;
    reply.set_sequence(wire.sequence());
    reply.set_robot_id(wire.robot_id());
    StatusOr<std::string> map_name = mapNameFromProto(wire.map(), context_.config.default_map);
    if (!map_name.ok()) return answerAndReadNext(std::move(reply), map_name.status());
    reply.set_map(*map_name);
    // Decoded first: a refused frame must not create its map (every map has
    // the server's engine configuration).
    StatusOr<Frame> frame = frameFromProto(wire, context_.config.mapper.limits);
    StatusOr<std::shared_ptr<LiveMap>> map =
        frame.ok() ? context_.maps.getOrCreateForIngest(*map_name) : context_.maps.get(*map_name);
    if (!map.ok()) return answerAndReadNext(std::move(reply), frame.ok() ? map.status() : frame.status());
    if ((*map)->isFollower()) {  // written by another instance of the fleet
      const std::string writer = (*map)->writerAddress();
      // Not again when another instance sent it on: its idea of the writer was stale.
      if (context_.forwarder && !forwarded_ && frame.ok() && !writer.empty() &&
          writer != context_.config.fleet_address) {
        return forward(*map_name, writer);
      }
      reply.set_writer_address(writer);
      return answerAndReadNext(std::move(reply), (*map)->notItsWriter());
    }
    FrameJob job;
    if (frame.ok()) {
      job.frame = std::move(*frame);
    } else {  // answered by the map's writer, which counts it against the robot
      job.frame.robot_id = wire.robot_id();
      job.frame.sequence = wire.sequence();
      job.refused = frame.status();
    }
    const double decode_ms = msSince(started);

    // The lock is held across submit() so that the map's callbacks, which
    // take it too, cannot run before the admission is recorded.
    MutexLock lock(mutex_);
    const std::uint64_t token = ++next_token_;
    ++in_flight_;
    job.done = [this, reply, decode_ms, token](FrameOutcome outcome) mutable {
      frameDone(replyFor(std::move(reply), decode_ms, outcome), token);
    };
    StatusOr<LiveMap::Admission> admitted = (*map)->submit(std::move(job), [this, token] { resumeAfter(token); });
    if (!admitted.ok()) {  // the map closed between lookup and submit, or is full (policy reject)
      --in_flight_;
      lock.unlock();
      return answerAndReadNext(std::move(reply), admitted.status());
    }
    if (*admitted == LiveMap::Admission::kParked) {
      parked_token_ = token;
      return;
    }
    lock.unlock();
    readNext();
  }

  // Sends the frame just read on to its map's writer; the writer's reply is
  // this frame's.
  void forward(const std::string& map, const std::string& writer) SEMMAP_EXCLUDES(mutex_) {
    v1::Frame frame = std::move(*request_.mutable_frame());  // request_ is parsed anew for the next frame
    frame.set_map(map);
    std::uint64_t token = 0;
    {
      MutexLock lock(mutex_);
      token = ++next_token_;
      ++in_flight_;
    }
    context_.forwarder->forward(writer, credentialsOf(call_), std::move(frame),
                                [this, token](v1::IngestReply reply) { frameDone(std::move(reply), token); });
    readNext();
  }

  // The reply to a frame its map answered; an applied frame's timings go
  // into the metrics.
  v1::IngestReply replyFor(v1::IngestReply reply, double decode_ms, const FrameOutcome& outcome) {
    reply.set_map_version(outcome.result.map_version);
    if (!outcome.status.ok()) {
      setStatus(reply, outcome.status);
    } else {
      changeSetToProto(outcome.result.changes, reply.mutable_changes());
      reply.set_observations(static_cast<std::uint32_t>(outcome.result.observations));
    }
    reply.set_durable(outcome.durable);
    timingsToProto(outcome.result.timings, decode_ms, outcome.queue_ms, outcome.commit_ms, reply.mutable_timings());
    if (outcome.status.ok()) {
      const v1::StageTimings& t = reply.timings();
      // kFrameStages order.
      context_.metrics.observeFrame({t.decode_ms(), t.transform_ms(), t.preprocess_ms(), t.segmentation_ms(),
                                     t.assignment_ms(), t.association_ms(), t.likelihood_ms(), t.total_ms(),
                                     t.queue_ms(), t.commit_ms()});
    }
    return reply;
  }

  static void setStatus(v1::IngestReply& reply, const Status& status) {
    reply.mutable_status()->set_code(toFrameStatusCode(status.code()));
    reply.mutable_status()->set_message(status.message());
  }

  void answerAndReadNext(v1::IngestReply reply, const Status& status) SEMMAP_EXCLUDES(mutex_) {
    setStatus(reply, status);
    spdlog::debug("robot={} seq={} refused: {}", reply.robot_id(), reply.sequence(), status.toString());
    Step step;
    {
      MutexLock lock(mutex_);
      replies_.push_back(std::move(reply));
      step = nextStep();
    }
    act(step);
    readNext();
  }

  void readNext() SEMMAP_EXCLUDES(mutex_) {
    {
      MutexLock lock(mutex_);
      if (reading_done_) return;
      // OnWriteDone reads on; a broken stream writes nothing more, so it reads
      // on now (the read fails and ends the stream).
      if (!broken_ && unanswered() >= kMaxUnsentReplies) {
        read_paused_ = true;
        return;
      }
      ++starting_reads_;
    }
    StartRead(&message_);
    Step step;
    {
      MutexLock lock(mutex_);
      --starting_reads_;
      step = finishStep();  // a stop() meanwhile left the finishing to this
    }
    act(step);
  }

  std::size_t unanswered() const SEMMAP_REQUIRES(mutex_) {
    return static_cast<std::size_t>(in_flight_) + replies_.size();
  }

  // The parked frame `token` is in its map's queue (or was refused): the
  // stream may read again.
  void resumeAfter(std::uint64_t token) SEMMAP_EXCLUDES(mutex_) {
    {
      MutexLock lock(mutex_);
      if (parked_token_ != token) return;
      parked_token_ = 0;
    }
    readNext();
  }

  void frameDone(v1::IngestReply reply, std::uint64_t token) SEMMAP_EXCLUDES(mutex_) {
    bool resume = false;
    Step step;
    {
      MutexLock lock(mutex_);
      --in_flight_;
      if (parked_token_ == token) {  // refused while parked
        parked_token_ = 0;
        resume = true;
      }
      replies_.push_back(std::move(reply));
      step = nextStep();
    }
    act(step);
    if (resume) readNext();
  }

  // The next reply's write if none is outstanding; with nothing left to
  // write, the finish once all is done.
  Step nextStep() SEMMAP_REQUIRES(mutex_) {
    if (writing_ || finished_) return {};
    while (broken_ && !replies_.empty()) replies_.pop_front();
    if (replies_.empty()) return finishStep();
    writing_ = true;
    bool own_buffer = false;
    reply_bytes_.Clear();  // the last write is done with it
    // Serialized under the lock: the front reply is popped by OnWriteDone only.
    if (!grpc::SerializationTraits<v1::IngestReply>::Serialize(replies_.front(), &reply_bytes_, &own_buffer).ok()) {
      spdlog::error("an IngestReply could not be serialized");
    }
    return {.write = true, .finish = std::nullopt};
  }

  Step finishStep() SEMMAP_REQUIRES(mutex_) {
    if (finished_ || !reading_done_ || in_flight_ > 0 || writing_ || starting_reads_ > 0 ||
        (!replies_.empty() && !broken_)) {
      return {};
    }
    finished_ = true;
    return {.finish = refusal_               ? *refusal_
                      : stopped_             ? toGrpc(kShuttingDown)
                      : call_->IsCancelled() ? grpc::Status::CANCELLED
                                             : grpc::Status::OK};
  }

  // Shutdown: read no more frames; finish once the frames in flight are
  // answered. A read that is outstanding ends when the call finishes.
  void stop() SEMMAP_EXCLUDES(mutex_) {
    Step step;
    {
      MutexLock lock(mutex_);
      if (reading_done_) return;
      reading_done_ = true;
      stopped_ = true;
      step = finishStep();
    }
    act(step);
  }

  ServiceContext context_;
  grpc::CallbackServerContext* call_;
  const bool forwarded_;  // opened by another semmapd's Forwarder
  std::shared_ptr<Waker> stopper_;
  grpc::ByteBuffer message_;     // touched between StartRead and its OnReadDone only
  v1::IngestRequest request_;    // message_ parsed, the same
  std::uint64_t messages_read_ = 0;
  grpc::ByteBuffer reply_bytes_;  // the reply being written: filled under the lock while no write is outstanding

  Mutex mutex_;
  std::optional<grpc::Status> refusal_ SEMMAP_GUARDED_BY(mutex_);  // the stream was not allowed
  std::deque<v1::IngestReply> replies_ SEMMAP_GUARDED_BY(mutex_);
  bool writing_ SEMMAP_GUARDED_BY(mutex_) = false;
  bool read_paused_ SEMMAP_GUARDED_BY(mutex_) = false;  // too many replies unsent: no read is outstanding
  // readNext() calls between their check and StartRead's return: the call
  // must not finish (OnDone deletes the reactor) under a StartRead.
  int starting_reads_ SEMMAP_GUARDED_BY(mutex_) = 0;
  bool reading_done_ SEMMAP_GUARDED_BY(mutex_) = false;
  bool stopped_ SEMMAP_GUARDED_BY(mutex_) = false;
  bool broken_ SEMMAP_GUARDED_BY(mutex_) = false;
  bool finished_ SEMMAP_GUARDED_BY(mutex_) = false;
  int in_flight_ SEMMAP_GUARDED_BY(mutex_) = 0;
  std::uint64_t next_token_ SEMMAP_GUARDED_BY(mutex_) = 0;
  std::uint64_t parked_token_ SEMMAP_GUARDED_BY(mutex_) = 0;
};

// One Watch or Subscribe stream: writes its feed's first messages, then
// pulls messages from the map's log after the last version it read and
// writes them one at a time; the log wakes it when new events arrive.
// Locking as IngestReactor's.
template <class Message>
class FeedReactor final : public grpc::ServerWriteReactor<Message> {
 public:
  static constexpr std::size_t kReadBatchEvents = 256;

  FeedReactor(ServiceContext context, EventFeed<Message> feed)
      : context_(context), map_(std::move(feed.map)), read_(std::move(feed.read)) {
    waker_ = std::make_shared<Waker>([this] { pump(); });
    stopper_ = std::make_shared<Waker>([this] { stop(); });
    context_.streams.add(stopper_);
    context_.metrics.streamOpened("grpc");
    // The start version is fixed before subscribing: a wake-up may run pump()
    // as soon as the subscription exists.
    next_after_ = feed.after_version;
    for (Message& m : feed.first) pending_.push_back(std::move(m));
    // Headers now, not with the first event (which may be far off): the
    // client learns at once that the watch is established.
    this->StartSendInitialMetadata();
    map_->events().subscribe(waker_);
    if (context_.streams.stopping()) stop();
    pump();
  }

  void OnWriteDone(bool ok) override {
    std::optional<grpc::Status> finish;
    {
      MutexLock lock(mutex_);
      pending_.pop_front();
      writing_ = false;
      if (!ok) finish = finishing(grpc::Status::CANCELLED);
    }
    if (ok) return pump();
    if (finish) this->Finish(*finish);
  }

  void OnCancel() override { finishUnlessWriting(grpc::Status::CANCELLED); }

  void OnDone() override {
    waker_->disarm();
    stopper_->disarm();
    map_->events().unsubscribe(waker_);
    context_.streams.remove(stopper_);
    context_.metrics.streamClosed("grpc");
    delete this;
  }

 private:
  void stop() { finishUnlessWriting(toGrpc(kShuttingDown)); }

  // Finishes with `status` now, or when the outstanding write is done.
  void finishUnlessWriting(const grpc::Status& status) SEMMAP_EXCLUDES(mutex_) {
    std::optional<grpc::Status> finish;
    {
      MutexLock lock(mutex_);
      finish_status_ = status;
      if (!writing_) finish = finishing(status);
    }
    if (finish) this->Finish(*finish);
  }

  void pump() SEMMAP_EXCLUDES(mutex_) {
    std::optional<grpc::Status> finish;
    const Message* next = nullptr;
    {
      MutexLock lock(mutex_);
      if (finished_ || writing_) return;
      if (finish_status_) {
        finish = finishing(*finish_status_);
      } else if (StatusOr<const Message*> event = nextEvent(); !event.ok()) {
        finish = finishing(toGrpc(event.status()));
      } else {
        next = *event;
      }
    }
    if (finish) return this->Finish(*finish);
    if (next) this->StartWrite(next);
  }

  // The next event to write, marked as being written; nullptr when the log
  // has none yet (it wakes the stream on the next append).
  StatusOr<const Message*> nextEvent() SEMMAP_REQUIRES(mutex_) {
    while (pending_.empty()) {
      const std::uint64_t before = next_after_;
      std::vector<Message> read;
      SEMMAP_RETURN_IF_ERROR(read_(next_after_, kReadBatchEvents, read));
      if (read.empty() && next_after_ == before) return static_cast<const Message*>(nullptr);
      for (Message& m : read) pending_.push_back(std::move(m));
    }
    writing_ = true;
    return &pending_.front();
  }

  // `status` the first time the stream is to finish, nullopt after.
  std::optional<grpc::Status> finishing(const grpc::Status& status) SEMMAP_REQUIRES(mutex_) {
    if (finished_) return std::nullopt;
    finished_ = true;
    return status;
  }

  ServiceContext context_;
  std::shared_ptr<LiveMap> map_;
  const decltype(EventFeed<Message>::read) read_;
  std::shared_ptr<Waker> waker_, stopper_;

  Mutex mutex_;
  std::deque<Message> pending_ SEMMAP_GUARDED_BY(mutex_);
  std::uint64_t next_after_ SEMMAP_GUARDED_BY(mutex_) = 0;
  bool writing_ SEMMAP_GUARDED_BY(mutex_) = false;
  bool finished_ SEMMAP_GUARDED_BY(mutex_) = false;
  std::optional<grpc::Status> finish_status_ SEMMAP_GUARDED_BY(mutex_);
};

// Streams a backup of the database: SQLite's backup API writes a consistent
// copy to a temporary file, which is sent in chunks and removed.
class BackupReactor final : public grpc::ServerWriteReactor<v1::BackupChunk> {
 public:
  static constexpr std::size_t kChunkBytes = 1u << 20;

  explicit BackupReactor(storage::MapStore& store) {
    const std::filesystem::path tmp = std::filesystem::temp_directory_path() /
                                      ("semmapd-backup-" + std::to_string(::getpid()) + "-" +
                                       std::to_string(reinterpret_cast<std::uintptr_t>(this)) + ".db");
    Status backed_up = store.backupTo(tmp.string());
    if (backed_up.ok()) {
      file_.open(tmp, std::ios::binary);
      std::error_code ec;
      total_ = std::filesystem::file_size(tmp, ec);
      if (!file_ || ec) backed_up = Status::Internal("cannot read the backup copy " + tmp.string());
    }
    std::filesystem::remove(tmp);  // an open file stays readable
    if (!backed_up.ok()) {
      spdlog::error("backup failed: {}", backed_up.toString());
      Finish(toGrpc(backed_up));
      return;
    }
    spdlog::info("backup of db={} started: {} bytes", store.location(), total_);
    next();
  }
  void OnWriteDone(bool ok) override {
    if (!ok) return Finish(grpc::Status::CANCELLED);
    next();
  }
  void OnDone() override { delete this; }

 private:
  void next() {
    std::string* data = chunk_.mutable_data();
    data->resize(kChunkBytes);
    file_.read(data->data(), static_cast<std::streamsize>(kChunkBytes));
    data->resize(static_cast<std::size_t>(file_.gcount()));
    chunk_.set_total_bytes(total_);
    if (data->empty() && sent_any_) return Finish(grpc::Status::OK);
    sent_any_ = true;
    StartWrite(&chunk_);
  }
  std::ifstream file_;
  std::uintmax_t total_ = 0;
  v1::BackupChunk chunk_;
  bool sent_any_ = false;
};

}  // namespace

void OpenStreams::add(std::shared_ptr<Waker> stop) {
  MutexLock lock(mutex_);
  streams_.insert(std::move(stop));
}

void OpenStreams::remove(const std::shared_ptr<Waker>& stop) {
  MutexLock lock(mutex_);
  streams_.erase(stop);
}

void OpenStreams::stopAll() {
  stopping_ = true;
  std::set<std::shared_ptr<Waker>> streams;
  {
    MutexLock lock(mutex_);
    streams = streams_;
  }
  for (const auto& s : streams) s->wake();
}

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* IngestServiceImpl::Ingest(
    grpc::CallbackServerContext* call) {
  return new IngestReactor(context_, call);
}

// --- QueryService ---

QueryServiceImpl::QueryServiceImpl(ServiceContext context) : context_(context) {
  SetMessageAllocatorFor_ListObjects(&list_objects_messages_);
  SetMessageAllocatorFor_GetObject(&get_object_messages_);
  SetMessageAllocatorFor_Nearest(&nearest_messages_);
  SetMessageAllocatorFor_Near(&near_messages_);
  SetMessageAllocatorFor_On(&on_messages_);
  SetMessageAllocatorFor_ListChanges(&list_changes_messages_);
}

// Answers a unary call with `method`'s result when the caller may make it
// (`needed`), timed for the metrics.
template <typename Call>
grpc::ServerUnaryReactor* answer(grpc::CallbackServerContext* call, const ServiceContext& context,
                                 std::string_view method, Role needed, Call&& run) {
  if (Status allowed = context.auth.check(credentialsOf(call), needed, method); !allowed.ok()) {
    return finish(call, allowed);
  }
  const auto started = Clock::now();
  const Status status = run();
  context.metrics.observeQuery(method, "grpc", std::chrono::duration<double>(Clock::now() - started).count());
  return finish(call, status);
}

grpc::ServerUnaryReactor* QueryServiceImpl::ListObjects(grpc::CallbackServerContext* call,
                                                        const v1::ListObjectsRequest* request,
                                                        v1::ListObjectsResponse* response) {
  return answer(call, context_, "ListObjects", Role::kRead, [&] { return context_.api.listObjects(*request, response); });
}

grpc::ServerUnaryReactor* QueryServiceImpl::GetObject(grpc::CallbackServerContext* call,
                                                      const v1::GetObjectRequest* request, v1::Object* response) {
  return answer(call, context_, "GetObject", Role::kRead, [&] { return context_.api.getObject(*request, response); });
}

grpc::ServerUnaryReactor* QueryServiceImpl::Nearest(grpc::CallbackServerContext* call,
                                                    const v1::NearestRequest* request,
                                                    v1::NearestResponse* response) {
  return answer(call, context_, "Nearest", Role::kRead, [&] { return context_.api.nearest(*request, response); });
}

grpc::ServerUnaryReactor* QueryServiceImpl::Near(grpc::CallbackServerContext* call, const v1::NearRequest* request,
                                                 v1::PairsResponse* response) {
  return answer(call, context_, "Near", Role::kRead, [&] { return context_.api.near(*request, response); });
}

grpc::ServerUnaryReactor* QueryServiceImpl::On(grpc::CallbackServerContext* call, const v1::OnRequest* request,
                                               v1::PairsResponse* response) {
  return answer(call, context_, "On", Role::kRead, [&] { return context_.api.on(*request, response); });
}

grpc::ServerUnaryReactor* QueryServiceImpl::ListChanges(grpc::CallbackServerContext* call,
                                                        const v1::ListChangesRequest* request,
                                                        v1::ListChangesResponse* response) {
  return answer(call, context_, "ListChanges", Role::kRead, [&] { return context_.api.listChanges(*request, response); });
}

grpc::ServerWriteReactor<v1::ChangeEvent>* QueryServiceImpl::Watch(grpc::CallbackServerContext* call,
                                                                   const v1::WatchRequest* request) {
  // Errors before the stream starts still need a reactor to carry them.
  using Refused = RefusedStream<v1::ChangeEvent>;
  if (Status allowed = context_.auth.check(credentialsOf(call), Role::kRead, "Watch"); !allowed.ok()) {
    return new Refused(allowed);
  }
  StatusOr<WatchStart> start = context_.api.watch(*request);
  if (!start.ok()) return new Refused(start.status());
  return new FeedReactor<v1::ChangeEvent>(context_, std::move(*start));
}

grpc::ServerUnaryReactor* QueryServiceImpl::CreateSubscription(grpc::CallbackServerContext* call,
                                                               const v1::CreateSubscriptionRequest* request,
                                                               v1::Subscription* response) {
  return answer(call, context_, "CreateSubscription", Role::kRead,
                [&] { return context_.api.createSubscription(*request, response); });
}

grpc::ServerUnaryReactor* QueryServiceImpl::GetSubscription(grpc::CallbackServerContext* call,
                                                            const v1::GetSubscriptionRequest* request,
                                                            v1::Subscription* response) {
  return answer(call, context_, "GetSubscription", Role::kRead,
                [&] { return context_.api.getSubscription(*request, response); });
}

grpc::ServerUnaryReactor* QueryServiceImpl::ListSubscriptions(grpc::CallbackServerContext* call,
                                                              const v1::ListSubscriptionsRequest* request,
                                                              v1::ListSubscriptionsResponse* response) {
  return answer(call, context_, "ListSubscriptions", Role::kRead,
                [&] { return context_.api.listSubscriptions(*request, response); });
}

grpc::ServerUnaryReactor* QueryServiceImpl::DeleteSubscription(grpc::CallbackServerContext* call,
                                                               const v1::DeleteSubscriptionRequest* request,
                                                               v1::DeleteSubscriptionResponse*) {
  return answer(call, context_, "DeleteSubscription", Role::kRead,
                [&] { return context_.api.deleteSubscription(*request); });
}

grpc::ServerWriteReactor<v1::SubscriptionEvent>* QueryServiceImpl::Subscribe(grpc::CallbackServerContext* call,
                                                                             const v1::SubscribeRequest* request) {
  using Refused = RefusedStream<v1::SubscriptionEvent>;
  if (Status allowed = context_.auth.check(credentialsOf(call), Role::kRead, "Subscribe"); !allowed.ok()) {
    return new Refused(allowed);
  }
  StatusOr<SubscribeStart> start = context_.api.subscribe(*request);
  if (!start.ok()) return new Refused(start.status());
  return new FeedReactor<v1::SubscriptionEvent>(context_, std::move(*start));
}

// --- MapService ---

grpc::ServerUnaryReactor* MapServiceImpl::CreateMap(grpc::CallbackServerContext* call,
                                                    const v1::CreateMapRequest* request, v1::MapInfo* response) {
  return answer(call, context_, "CreateMap", Role::kAdmin, [&] { return context_.api.createMap(*request, response); });
}

grpc::ServerUnaryReactor* MapServiceImpl::ListMaps(grpc::CallbackServerContext* call, const v1::ListMapsRequest*,
                                                   v1::ListMapsResponse* response) {
  return answer(call, context_, "ListMaps", Role::kRead, [&] { return context_.api.listMaps(response); });
}

grpc::ServerUnaryReactor* MapServiceImpl::GetMap(grpc::CallbackServerContext* call, const v1::GetMapRequest* request,
                                                 v1::MapInfo* response) {
  return answer(call, context_, "GetMap", Role::kRead, [&] { return context_.api.getMap(*request, response); });
}

grpc::ServerUnaryReactor* MapServiceImpl::DeleteMap(grpc::CallbackServerContext* call,
                                                    const v1::DeleteMapRequest* request, v1::DeleteMapResponse*) {
  return answer(call, context_, "DeleteMap", Role::kAdmin, [&] { return context_.api.deleteMap(*request); });
}

grpc::ServerUnaryReactor* MapServiceImpl::UpdateMap(grpc::CallbackServerContext* call,
                                                    const v1::UpdateMapRequest* request, v1::MapInfo* response) {
  return answer(call, context_, "UpdateMap", Role::kAdmin, [&] { return context_.api.updateMap(*request, response); });
}

grpc::ServerUnaryReactor* MapServiceImpl::ExportMap(grpc::CallbackServerContext* call,
                                                    const v1::ExportMapRequest* request,
                                                    v1::ExportMapResponse* response) {
  return answer(call, context_, "ExportMap", Role::kRead, [&] { return context_.api.exportMap(*request, response); });
}

grpc::ServerWriteReactor<v1::BackupChunk>* MapServiceImpl::BackupDatabase(grpc::CallbackServerContext* call,
                                                                          const v1::BackupDatabaseRequest*) {
  using Refused = RefusedStream<v1::BackupChunk>;
  if (Status allowed = context_.auth.check(credentialsOf(call), Role::kAdmin, "BackupDatabase"); !allowed.ok()) {
    return new Refused(allowed);
  }
  if (!context_.store) {
    return new Refused(Status::FailedPrecondition(
        "semmapd runs without a database (server.db_path is empty): there is nothing to back up"));
  }
  return new BackupReactor(*context_.store);
}

}  // namespace semmap::server
