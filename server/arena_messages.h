// Private to server/: a gRPC message allocator that puts a unary call's
// request and response on one protobuf arena.
#pragma once

#include <google/protobuf/arena.h>
#include <grpcpp/support/message_allocator.h>

#include <cstddef>

namespace semmap::server {

// gRPC's default allocates a callback call's request and response with new,
// and protobuf then allocates every submessage on its own: a query's reply
// is many small messages (an Object per result, a Point2 per footprint
// vertex), and their mallocs and frees were the largest part of semmapd's
// work per Near call. On an arena they are carved from a few blocks, the
// first inside the holder, and all freed at once when the call is done.
// Register one per method with SetMessageAllocatorFor_<Method>; it must
// outlive the server.
template <typename Request, typename Response>
class ArenaMessages final : public grpc::MessageAllocator<Request, Response> {
 public:
  // Holds a typical query's request and reply; bigger ones continue in
  // blocks the arena allocates.
  static constexpr std::size_t kFirstBlockBytes = 8192;

  grpc::MessageHolder<Request, Response>* AllocateMessages() override { return new Holder; }

 private:
  class Holder final : public grpc::MessageHolder<Request, Response> {
   public:
    Holder() : arena_(firstBlock(first_block_)) {
      this->set_request(google::protobuf::Arena::CreateMessage<Request>(&arena_));
      this->set_response(google::protobuf::Arena::CreateMessage<Response>(&arena_));
    }
    void Release() override { delete this; }

   private:
    static google::protobuf::ArenaOptions firstBlock(char* block) {
      google::protobuf::ArenaOptions options;
      options.initial_block = block;
      options.initial_block_size = kFirstBlockBytes;
      return options;
    }

    alignas(std::max_align_t) char first_block_[kFirstBlockBytes];  // the arena's; it outlives no message
    google::protobuf::Arena arena_;
  };
};

}  // namespace semmap::server
