#include "access_control.h"

#include "gpmap/io/durable_file.h"

namespace gpmap::server {
namespace {

constexpr size_t kMinimumTokenLength = 16;

// Equal in time that depends only on the lengths, not on where the bytes differ.
bool ConstantTimeEqual(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  unsigned char difference = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    difference |= static_cast<unsigned char>(a[i]) ^ static_cast<unsigned char>(b[i]);
  }
  return difference == 0;
}

}  // namespace

const char* RoleName(Role role) { return EnumNameOf<Role>(kRoleNames, role); }

absl::StatusOr<Role> ParseRole(std::string_view name) {
  return ParseEnumName<Role>(kRoleNames, "role", name);
}

absl::StatusOr<std::vector<TokenEntry>> ParseTokens(std::string_view text) {
  std::vector<TokenEntry> tokens;
  int number = 0;
  while (!text.empty()) {
    const size_t end = text.find('\n');
    std::string_view line = text.substr(0, end);
    text = end == std::string_view::npos ? std::string_view() : text.substr(end + 1);
    ++number;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    const size_t first = line.find_first_not_of(" \t");
    if (first == std::string_view::npos || line[first] == '#') continue;
    line = line.substr(first);
    const size_t gap = line.find_first_of(" \t");
    const std::string where = "tokens file line " + std::to_string(number);
    if (gap == std::string_view::npos) {
      return absl::InvalidArgumentError(where + ": expected ROLE TOKEN");
    }
    // The error does not echo the word: a line with its fields swapped would show the token.
    const absl::StatusOr<Role> role = ParseRole(line.substr(0, gap));
    if (!role.ok()) {
      return absl::InvalidArgumentError(where + ": the role must be one of " +
                                        EnumChoices<Role>(kRoleNames));
    }
    std::string_view token = line.substr(gap);
    token.remove_prefix(std::min(token.find_first_not_of(" \t"), token.size()));
    while (!token.empty() && (token.back() == ' ' || token.back() == '\t')) token.remove_suffix(1);
    if (token.size() < kMinimumTokenLength) {
      return absl::InvalidArgumentError(where + ": the token must be at least " +
                                        std::to_string(kMinimumTokenLength) + " characters");
    }
    for (char c : token) {
      if (c <= ' ' || c > '~') {
        return absl::InvalidArgumentError(where +
                                          ": the token must be printable ASCII without spaces");
      }
    }
    tokens.push_back({*role, std::string(token)});
  }
  return tokens;
}

absl::StatusOr<std::unique_ptr<AccessControl>> AccessControl::FromFile(const std::string& path) {
  auto control = std::make_unique<AccessControl>();
  control->path_ = path;
  if (absl::Status status = control->Reload(); !status.ok()) return status;
  return control;
}

absl::Status AccessControl::Reload() {
  absl::StatusOr<std::string> text = ReadWholeFile(path_);
  if (!text.ok()) return absl::NotFoundError("cannot read the tokens file " + path_);
  absl::StatusOr<std::vector<TokenEntry>> tokens = ParseTokens(*text);
  if (!tokens.ok())
    return absl::InvalidArgumentError(path_ + ": " + std::string(tokens.status().message()));
  if (tokens->empty()) return absl::InvalidArgumentError(path_ + ": no tokens");
  auto table = std::make_shared<const std::vector<TokenEntry>>(std::move(*tokens));
  std::lock_guard lock(mutex_);
  tokens_ = std::move(table);
  return absl::OkStatus();
}

bool AccessControl::enabled() const {
  std::lock_guard lock(mutex_);
  return tokens_ != nullptr;
}

int AccessControl::size() const {
  std::lock_guard lock(mutex_);
  return tokens_ ? static_cast<int>(tokens_->size()) : 0;
}

absl::StatusOr<Role> AccessControl::Authenticate(std::string_view authorization) const {
  std::shared_ptr<const std::vector<TokenEntry>> tokens;
  {
    std::lock_guard lock(mutex_);
    tokens = tokens_;
  }
  if (tokens == nullptr) return Role::kAdmin;
  constexpr std::string_view kScheme = "Bearer ";
  if (authorization.size() <= kScheme.size() ||
      authorization.substr(0, kScheme.size()) != kScheme) {
    return absl::UnauthenticatedError("expected the metadata \"authorization: Bearer TOKEN\"");
  }
  const std::string_view presented = authorization.substr(kScheme.size());
  // Every entry is compared, so the time does not tell which one matched.
  bool found = false;
  Role role = Role::kRead;
  for (const TokenEntry& entry : *tokens) {
    if (ConstantTimeEqual(entry.token, presented) && !found) {
      found = true;
      role = entry.role;
    }
  }
  if (!found) return absl::UnauthenticatedError("the bearer token is not known to this server");
  return role;
}

grpc::Status AccessControl::Check(const grpc::ServerContext& context, Role needed,
                                  std::string_view method) const {
  if (!enabled()) return grpc::Status::OK;
  const auto& metadata = context.client_metadata();
  const auto found = metadata.find("authorization");
  const std::string_view header =
      found == metadata.end() ? std::string_view()
                              : std::string_view(found->second.data(), found->second.size());
  absl::StatusOr<Role> role = Authenticate(header);
  if (!role.ok()) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        std::string(method) + " needs a token with the " + RoleName(needed) +
                            " role: " + std::string(role.status().message()));
  }
  if (static_cast<int>(*role) < static_cast<int>(needed)) {
    return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                        std::string(method) + " needs the " + RoleName(needed) +
                            " role; this token has " + RoleName(*role));
  }
  return grpc::Status::OK;
}

}  // namespace gpmap::server
