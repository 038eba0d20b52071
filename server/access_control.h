// AccessControl: who may call what on gpmapd. Clients present a bearer token in the call's
// metadata (`authorization: Bearer TOKEN`); the tokens file (auth.tokens_file) gives each token
// one role. Roles are ordered — admin includes write, write includes read:
//
//   read    QueryPoints, QueryGrid, QueryPaths, QueryFrontiers, WatchMap, GetBounds,
//           ListSubmaps, GetHyperparameters, GetTraining, GetStats, grpc.health.v1 Check/Watch
//   write   PushScans, PushScan
//   admin   StartTraining, SetHyperparameters, Snapshot, Reset
//
// Without a tokens file every call is allowed (the daemon then refuses to listen beyond
// loopback unless the config says `insecure: true`; daemon_config.h). With one: no token, a
// malformed header or an unknown token is UNAUTHENTICATED; a known token without the role is
// PERMISSION_DENIED. Tokens are compared in constant time and never logged or put in an error
// message.
//
// Tokens file: one `ROLE TOKEN` per line; blank lines and lines starting with '#' are skipped;
// tokens are at least 16 characters of printable ASCII without spaces. Reload() re-reads it
// (gpmapd does on SIGHUP); a file that does not parse leaves the previous tokens in force.
//
// Ownership: holds its token table. Thread-safety: Check() may be called from any thread
// concurrently with Reload().
#ifndef GPMAP_SERVER_ACCESS_CONTROL_H_
#define GPMAP_SERVER_ACCESS_CONTROL_H_

#include <grpcpp/grpcpp.h>

#include <memory>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "gpmap/gp/enum_names.h"

namespace gpmap::server {

enum class Role { kRead = 1, kWrite = 2, kAdmin = 3 };
inline constexpr EnumName<Role> kRoleNames[] = {
    {Role::kRead, "read"}, {Role::kWrite, "write"}, {Role::kAdmin, "admin"}};
const char* RoleName(Role role);
// "read", "write", "admin"; errors list the choices.
absl::StatusOr<Role> ParseRole(std::string_view name);

struct TokenEntry {
  Role role;
  std::string token;
};

// Parses a tokens file's text. Errors: kInvalidArgument naming the line (never the token).
absl::StatusOr<std::vector<TokenEntry>> ParseTokens(std::string_view text);

class AccessControl {
 public:
  // Open access: no tokens.
  AccessControl() = default;
  // Reads the tokens file. Errors: kNotFound if it cannot be read; ParseTokens()'s.
  static absl::StatusOr<std::unique_ptr<AccessControl>> FromFile(const std::string& path);

  bool enabled() const;
  // OK if the call's token has `needed` (or no tokens are configured); UNAUTHENTICATED or
  // PERMISSION_DENIED naming `method` and the role it needs otherwise.
  grpc::Status Check(const grpc::ServerContext& context, Role needed,
                     std::string_view method) const;
  // The role of a bearer header's value ("Bearer TOKEN"), or kUnauthenticated.
  absl::StatusOr<Role> Authenticate(std::string_view authorization) const;
  // Re-reads the file FromFile() read. Errors: as FromFile(); the old tokens stay then.
  absl::Status Reload();
  // How many tokens are in force.
  int size() const;

 private:
  std::string path_;
  mutable std::mutex mutex_;
  std::shared_ptr<const std::vector<TokenEntry>> tokens_;  // null: open access
};

}  // namespace gpmap::server

#endif  // GPMAP_SERVER_ACCESS_CONTROL_H_
