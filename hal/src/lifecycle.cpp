#include "ts/hal/lifecycle.hpp"

namespace ts::hal {

std::string_view to_string(LifecycleState s) noexcept {
  switch (s) {
    case LifecycleState::unconfigured:
      return "unconfigured";
    case LifecycleState::inactive:
      return "inactive";
    case LifecycleState::active:
      return "active";
    case LifecycleState::finalized:
      return "finalized";
  }
  return "unknown";
}

namespace {
Status refuse(const char* what, LifecycleState s) noexcept {
  const std::string_view name = to_string(s);
  return Status::error("%s is not allowed in state %.*s", what, static_cast<int>(name.size()), name.data());
}
}  // namespace

Status Lifecycle::can_configure() const noexcept {
  return state_ == LifecycleState::unconfigured ? Status::ok() : refuse("configure", state_);
}
Status Lifecycle::can_activate() const noexcept {
  return state_ == LifecycleState::inactive ? Status::ok() : refuse("activate", state_);
}
Status Lifecycle::can_deactivate() const noexcept {
  return state_ == LifecycleState::active ? Status::ok() : refuse("deactivate", state_);
}
Status Lifecycle::can_read() const noexcept {
  return state_ == LifecycleState::inactive || state_ == LifecycleState::active ? Status::ok() : refuse("read", state_);
}
Status Lifecycle::can_command() const noexcept {
  return state_ == LifecycleState::active ? Status::ok() : refuse("a command", state_);
}

}  // namespace ts::hal
