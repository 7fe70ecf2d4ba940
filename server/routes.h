#pragma once
/// The HTTP API of procbaked (docs/api.md): the handlers and the routing table. With
/// http_guard.* (the gate, body reading, the head watchdog) the only files that see
/// cpp-httplib; submission.* parses uploads and problem.* holds the error values without it.
/// Guards against cpp-httplib 0.11.4's weaknesses (SPEC §9) live in http_guard.cpp: bodies
/// need a Content-Length or a chunked upload streamed under a byte cap, header count and
/// size limits, short per-read timeouts, a whole-upload deadline.
#include <memory>
#include <string>

#include "auth.h"
#include "config.h"
#include "queue.h"
#include "storage.h"
#include "store.h"

namespace procbake {

struct ServiceContext {
    const ServerConfig& cfg;
    Store& store;
    JobQueue& queue;
    TokenStore& tokens;
    StorageWatch& storage;  ///< free space on --data: submits get 507 while low
};

class HttpService {
public:
    explicit HttpService(ServiceContext ctx);
    ~HttpService();
    /// Binds cfg.host:cfg.port (port 0: any free port, see port()). False: `error` says why.
    bool bind(std::string& error);
    int port() const;
    /// Serves until stop(); HTTP threads only (bakes run on the queue's workers).
    void run();
    /// Stops accepting and returns from run(). Safe from any thread.
    void stop();

private:
    struct Impl;
    std::unique_ptr<Impl> m;
};

}  // namespace procbake
