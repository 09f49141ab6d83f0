#include "forwarder.h"

#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>

#include <condition_variable>
#include <deque>
#include <thread>
#include <utility>
#include <vector>

#include "semmap/v1/ingest.grpc.pb.h"

namespace semmap::server {
namespace {

constexpr int kReconnectBackoffMs = 100, kMaxReconnectBackoffMs = 500;

v1::IngestReply unavailable(std::uint64_t sequence, const std::string& why) {
  v1::IngestReply reply;
  reply.set_sequence(sequence);
  reply.mutable_status()->set_code(v1::FrameStatus::UNAVAILABLE);
  reply.mutable_status()->set_message(why);
  return reply;
}

}  // namespace

// One Ingest stream to a writer. Frames get sequence numbers of the link's
// own, so that each reply finds its frame whatever the clients numbered.
class Forwarder::Link {
 public:
  Link(const std::string& address, const std::string& credentials) : address_(address) {
    // A channel of its own, retrying a writer that just died soon: gRPC's
    // default waits a second and more, and frames meant for the map's new
    // writer would wait behind it.
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, kReconnectBackoffMs);
    args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, kReconnectBackoffMs);
    args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, kMaxReconnectBackoffMs);
    stub_ = v1::IngestService::NewStub(grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args));
    if (!credentials.empty()) context_.AddMetadata("authorization", credentials);
    context_.AddMetadata(kForwardedMetadata, "1");
    context_.set_initial_metadata_corked(true);  // sent with the first frame: opening the stream does not wait
    stream_ = stub_->Ingest(&context_);
    reader_ = std::thread([this] { readReplies(); });
    sender_ = std::thread([this] { sendFrames(); });
  }
  ~Link() { close(); }

  // False when the link is broken: the caller makes a new one.
  bool send(v1::Frame frame, Done done) {
    MutexLock lock(mutex_);
    if (broken_) return false;
    const std::uint64_t sequence = ++next_sequence_;
    pending_.emplace(sequence, Pending{frame.sequence(), std::move(done)});
    frame.set_sequence(sequence);
    queue_.push_back(std::move(frame));
    changed_.notify_all();
    return true;
  }

  void close() {
    {
      MutexLock lock(mutex_);
      broken_ = true;
      changed_.notify_all();
    }
    context_.TryCancel();
    if (sender_.joinable()) sender_.join();
    if (reader_.joinable()) reader_.join();
    failPending("semmapd is shutting down; send the frame again");
  }

  bool broken() {
    MutexLock lock(mutex_);
    return broken_;
  }

 private:
  struct Pending {
    std::uint64_t sequence;  // the client's
    Done done;
  };

  void sendFrames() {
    for (;;) {
      v1::IngestRequest request;
      {
        MutexLock lock(mutex_);
        lock.wait(changed_, [&] {
          mutex_.assertHeld();
          return broken_ || !queue_.empty();
        });
        if (broken_) return;
        *request.mutable_frame() = std::move(queue_.front());
        queue_.pop_front();
      }
      if (!stream_->Write(request)) {
        markBroken();
        return;
      }
    }
  }

  void readReplies() {
    v1::IngestReply reply;
    while (stream_->Read(&reply)) {
      Done done;
      std::uint64_t sequence = 0;
      {
        MutexLock lock(mutex_);
        auto it = pending_.find(reply.sequence());
        if (it == pending_.end()) continue;
        sequence = it->second.sequence;
        done = std::move(it->second.done);
        pending_.erase(it);
      }
      reply.set_sequence(sequence);
      done(std::move(reply));
    }
    const grpc::Status ended = stream_->Finish();
    markBroken();
    failPending("the stream to map's writer at " + address_ + " ended (" + ended.error_message() +
                "); send the frame again");
  }

  void markBroken() {
    MutexLock lock(mutex_);
    broken_ = true;
    changed_.notify_all();
    context_.TryCancel();
  }

  void failPending(const std::string& why) {
    std::map<std::uint64_t, Pending> failed;
    {
      MutexLock lock(mutex_);
      failed.swap(pending_);
      queue_.clear();
    }
    for (auto& [ours, p] : failed) p.done(unavailable(p.sequence, why));
  }

  const std::string address_;
  std::unique_ptr<v1::IngestService::Stub> stub_;
  grpc::ClientContext context_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::IngestRequest, v1::IngestReply>> stream_;
  Mutex mutex_;
  std::condition_variable changed_;
  std::deque<v1::Frame> queue_ SEMMAP_GUARDED_BY(mutex_);
  std::map<std::uint64_t, Pending> pending_ SEMMAP_GUARDED_BY(mutex_);  // by the link's sequence
  std::uint64_t next_sequence_ SEMMAP_GUARDED_BY(mutex_) = 0;
  bool broken_ SEMMAP_GUARDED_BY(mutex_) = false;
  std::thread reader_, sender_;
};

Forwarder::Forwarder() = default;
Forwarder::~Forwarder() { close(); }

void Forwarder::forward(const std::string& address, const std::string& credentials, v1::Frame frame, Done done) {
  const std::uint64_t sequence = frame.sequence();
  std::shared_ptr<Link> retired;
  bool sent = false;
  {
    MutexLock lock(mutex_);
    if (!closed_) {
      std::shared_ptr<Link>& link = links_[address + '\n' + credentials];
      if (!link || link->broken()) {
        retired = std::move(link);
        link = std::make_shared<Link>(address, credentials);
      }
      sent = link->send(std::move(frame), done);
    }
  }
  if (retired) retired->close();  // its threads have ended or are ending
  if (!sent)
    done(unavailable(sequence, "cannot send the frame on to its map's writer at " + address + "; send it again"));
}

void Forwarder::close() {
  std::map<std::string, std::shared_ptr<Link>> links;
  {
    MutexLock lock(mutex_);
    closed_ = true;
    links.swap(links_);
  }
  for (auto& [key, link] : links) link->close();
}

}  // namespace semmap::server
