// Frames that reach a follower (server.fleet_address) are sent on to their
// map's writer, another semmapd of the fleet, and the writer's replies handed
// back: a client may send every frame to any instance. One Ingest stream per
// writer and client credentials (the client's own "authorization" is passed
// on, so the writer grants what it would grant the client), which keeps each
// robot's frames in order.
//
// A frame whose writer cannot be reached, or whose stream breaks before the
// reply, is answered UNAVAILABLE (not durable): the client sends it again, as
// to a writer that died. Threading: forward() may be called from any thread
// and never waits for the network; each stream has a sender and a reader
// thread.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <string>

#include "semmap/core/mutex.h"
#include "semmap/v1/ingest.pb.h"

namespace semmap::server {

// Marks the Ingest streams a forwarder opens: a semmapd that gets a frame on
// one for a map it does not write answers it (naming the writer) instead of
// sending it on again, so two followers with stale addresses cannot bounce
// frames between them.
inline constexpr const char* kForwardedMetadata = "semmap-forwarded";

class Forwarder {
 public:
  Forwarder();
  ~Forwarder();  // close()
  Forwarder(const Forwarder&) = delete;
  Forwarder& operator=(const Forwarder&) = delete;

  using Done = std::function<void(v1::IngestReply)>;
  // Sends `frame` (its map named) to the semmapd at `address` with
  // `credentials` ("Bearer TOKEN" or empty); `done` gets the writer's reply
  // with the frame's own sequence, exactly once.
  void forward(const std::string& address, const std::string& credentials, v1::Frame frame, Done done);
  // Answers every frame still on its way UNAVAILABLE and ends the streams;
  // later frames are answered UNAVAILABLE at once.
  void close();

 private:
  class Link;
  Mutex mutex_;
  std::map<std::string, std::shared_ptr<Link>> links_ SEMMAP_GUARDED_BY(mutex_);  // by address and credentials
  bool closed_ SEMMAP_GUARDED_BY(mutex_) = false;
};

}  // namespace semmap::server
