#include "daemon/control_router.h"

#include <chrono>
#include <vector>

#include "protocol/messages.h"

namespace speechmesh::daemon {

int AnswerPendingRequests(zmq::socket_t& router,
                          const std::function<std::string(std::span<const std::uint8_t>)>& handle,
                          const std::function<void(const std::string&)>& bad) {
  std::vector<zmq::message_t> parts;
  int n = 0;
  for (;; ++n) {
    parts.clear();
    zmq::message_t m;
    if (!router.recv(m, zmq::recv_flags::dontwait)) return n;
    parts.push_back(std::move(m));
    while (parts.back().more()) {
      zmq::message_t more;
      if (!router.recv(more, zmq::recv_flags::dontwait)) break;  // ZeroMQ delivers whole messages
      parts.push_back(std::move(more));
    }
    // [id, empty, body]: the envelope of a REQ client.
    std::size_t delim = 1;
    while (delim < parts.size() && parts[delim].size() != 0) ++delim;
    std::string reply;
    if (delim >= parts.size() || parts.size() != delim + 2) {
      bad("a request that is not [envelope, empty, one part]");
      if (delim >= parts.size()) continue;  // no envelope to answer to
      reply = protocol::EncodeError("control: one part per request");
    } else {
      const zmq::message_t& body = parts[delim + 1];
      reply = handle({static_cast<const std::uint8_t*>(body.data()), body.size()});
    }
    for (std::size_t i = 0; i <= delim; ++i) {
      (void)router.send(zmq::buffer(parts[i].data(), parts[i].size()),
                        zmq::send_flags::sndmore | zmq::send_flags::dontwait);
    }
    (void)router.send(zmq::buffer(reply), zmq::send_flags::dontwait);
  }
}

void ServeRequests(zmq::socket_t& router, const std::atomic<bool>& stop,
                   const std::function<std::string(std::span<const std::uint8_t>)>& handle,
                   const std::function<void(const std::string&)>& bad) {
  while (!stop.load()) {
    zmq::pollitem_t items[] = {{static_cast<void*>(router), 0, ZMQ_POLLIN, 0}};
    zmq::poll(items, 1, std::chrono::milliseconds(50));
    if (items[0].revents & ZMQ_POLLIN) AnswerPendingRequests(router, handle, bad);
  }
}

}  // namespace speechmesh::daemon
