#include "ts/io/can.hpp"

#include <fcntl.h>
#include <linux/can/error.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cinttypes>
#include <cstring>
#include <ctime>
#include <fstream>

#include "ts/core/errno_text.hpp"
#include "ts/io/errors.hpp"

namespace ts::io {
namespace {

std::int64_t realtime_ns() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

int hex_digit(char c) {
  if (c >= '0' && c <= '9') {
    return c - '0';
  }
  if (c >= 'a' && c <= 'f') {
    return c - 'a' + 10;
  }
  if (c >= 'A' && c <= 'F') {
    return c - 'A' + 10;
  }
  return -1;
}

}  // namespace

CanSocket::~CanSocket() {
  if (fd_ >= 0) {
    ::close(fd_);
  }
}

CanSocket::CanSocket(CanSocket&& o) noexcept { *this = std::move(o); }

CanSocket& CanSocket::operator=(CanSocket&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) {
      ::close(fd_);
    }
    fd_ = o.fd_;
    name_ = std::move(o.name_);
    filters_ = std::move(o.filters_);
    error_frames_ = o.error_frames_;
    queue_ = o.queue_;
    queue_head_ = o.queue_head_;
    queue_size_ = o.queue_size_;
    dropped_ = o.dropped_;
    log_ = o.log_;
    o.fd_ = -1;
  }
  return *this;
}

CanSocket CanSocket::open(const std::string& iface) {
  if (iface.empty() || iface.size() >= IFNAMSIZ) {
    throw InputError("CAN interface name '" + iface + "' is empty or longer than " + std::to_string(IFNAMSIZ - 1) +
                     " characters");
  }
  const int fd = ::socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC | SOCK_NONBLOCK, CAN_RAW);
  if (fd < 0) {
    const int e = errno;
    throw InputError("cannot open a SocketCAN socket for '" + iface + "': " + ts::errno_text(e).c_str() +
                     (e == EAFNOSUPPORT || e == EPROTONOSUPPORT
                          ? " (this kernel has no AF_CAN support: load the can and can_raw modules, e.g. "
                            "'modprobe can_raw'; without CAN support, run against the simulated drives)"
                          : ""));
  }
  CanSocket s;
  s.fd_ = fd;
  s.name_ = iface;
  ifreq ifr{};
  std::strncpy(ifr.ifr_name, iface.c_str(), IFNAMSIZ - 1);
  if (::ioctl(fd, SIOCGIFINDEX, &ifr) < 0) {
    throw InputError("no CAN interface '" + iface + "': " + ts::errno_text(errno).c_str() +
                     " (list them with 'ip link show type can'; a virtual bus: 'ip link add dev vcan0 type vcan && "
                     "ip link set up vcan0')");
  }
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = ifr.ifr_ifindex;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) < 0) {
    throw InputError("cannot bind to CAN interface '" + iface + "': " + ts::errno_text(errno).c_str() +
                     " (is it up? 'ip link set up " + iface + "')");
  }
  const int one = 1;
  (void)::setsockopt(fd, SOL_SOCKET, SO_TIMESTAMP, &one, sizeof one);
  s.set_error_frames(true);
  return s;
}

CanSocket CanSocket::adopt(int fd, std::string name) {
  if (fd < 0) {
    throw InputError("CanSocket::adopt: invalid descriptor");
  }
  const int flags = ::fcntl(fd, F_GETFL);
  (void)::fcntl(fd, F_SETFL, flags | O_NONBLOCK);
  const int one = 1;
  (void)::setsockopt(fd, SOL_SOCKET, SO_TIMESTAMP, &one, sizeof one);
  CanSocket s;
  s.fd_ = fd;
  s.name_ = std::move(name);
  return s;
}

std::pair<CanSocket, CanSocket> CanSocket::pair(const std::string& name) {
  int sv[2] = {-1, -1};
  if (::socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sv) != 0) {
    throw InputError("cannot create a local CAN bus (socketpair): " + std::string(ts::errno_text(errno).c_str()));
  }
  return {adopt(sv[0], name), adopt(sv[1], name)};
}

void CanSocket::set_filters(std::span<const can_filter> filters) {
  filters_.assign(filters.begin(), filters.end());
  // In the kernel when this is a CAN socket (ENOPROTOOPT on a socketpair: software only).
  (void)::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_FILTER, filters_.empty() ? nullptr : filters_.data(),
                     static_cast<socklen_t>(filters_.size() * sizeof(can_filter)));
}

void CanSocket::set_error_frames(bool on) {
  error_frames_ = on;
  const can_err_mask_t mask = on ? CAN_ERR_MASK : 0;
  (void)::setsockopt(fd_, SOL_CAN_RAW, CAN_RAW_ERR_FILTER, &mask, sizeof mask);
}

bool CanSocket::accepts(const can_frame& f) const noexcept {
  if ((f.can_id & CAN_ERR_FLAG) != 0) {
    return error_frames_;
  }
  if (filters_.empty()) {
    return true;
  }
  for (const auto& flt : filters_) {
    const bool inverted = (flt.can_id & CAN_INV_FILTER) != 0;
    const bool match = ((f.can_id ^ flt.can_id) & flt.can_mask & ~CAN_INV_FILTER) == 0;
    if (match != inverted) {
      return true;
    }
  }
  return false;
}

int CanSocket::write_now(const can_frame& f) noexcept {
  const ssize_t n = ::send(fd_, &f, sizeof f, MSG_DONTWAIT | MSG_NOSIGNAL);
  if (n == static_cast<ssize_t>(sizeof f)) {
    if (log_ != nullptr) {
      log_->log(realtime_ns(), name_, f);
    }
    return 0;
  }
  return n < 0 ? -errno : -EIO;
}

std::size_t CanSocket::flush() noexcept {
  while (queue_size_ > 0) {
    if (write_now(queue_[queue_head_]) != 0) {
      break;
    }
    queue_head_ = (queue_head_ + 1) % kQueueCapacity;
    --queue_size_;
  }
  return queue_size_;
}

int CanSocket::send(const can_frame& f) noexcept {
  if (flush() == 0) {
    const int r = write_now(f);
    if (r == 0) {
      return 0;
    }
    if (r != -EAGAIN && r != -ENOBUFS) {
      return r;
    }
  }
  if (queue_size_ == kQueueCapacity) {
    ++dropped_;
    return -ENOBUFS;
  }
  queue_[(queue_head_ + queue_size_) % kQueueCapacity] = f;
  ++queue_size_;
  return 0;
}

int CanSocket::receive(can_frame& f, std::int64_t* time_ns, std::int64_t timeout_ns) noexcept {
  timespec start{};
  clock_gettime(CLOCK_MONOTONIC, &start);
  const std::int64_t t0 = static_cast<std::int64_t>(start.tv_sec) * 1'000'000'000 + start.tv_nsec;
  for (;;) {
    timespec now{};
    clock_gettime(CLOCK_MONOTONIC, &now);
    const std::int64_t left = timeout_ns - (static_cast<std::int64_t>(now.tv_sec) * 1'000'000'000 + now.tv_nsec - t0);
    pollfd p{fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, left <= 0 ? 0 : static_cast<int>((left + 999'999) / 1'000'000));
    if (r == 0) {
      return 0;
    }
    if (r < 0) {
      if (errno == EINTR) {
        continue;
      }
      return -errno;
    }
    alignas(cmsghdr) char control[CMSG_SPACE(sizeof(timeval))];
    iovec iov{&f, sizeof f};
    msghdr msg{};
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control;
    msg.msg_controllen = sizeof control;
    const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
    if (n < 0) {
      if (errno == EAGAIN || errno == EINTR) {
        continue;
      }
      return -errno;
    }
    if (n == 0) {
      return -ECONNRESET;  // the peer closed
    }
    if (n != static_cast<ssize_t>(sizeof f) || f.can_dlc > CAN_MAX_DLEN) {
      continue;  // not a classic CAN frame: skip
    }
    std::int64_t t = realtime_ns();
    for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SO_TIMESTAMP) {
        timeval tv{};
        std::memcpy(&tv, CMSG_DATA(c), sizeof tv);
        t = static_cast<std::int64_t>(tv.tv_sec) * 1'000'000'000 + static_cast<std::int64_t>(tv.tv_usec) * 1000;
      }
    }
    if (log_ != nullptr) {
      log_->log(t, name_, f);
    }
    if (!accepts(f)) {
      continue;
    }
    if (time_ns != nullptr) {
      *time_ns = t;
    }
    return 1;
  }
}

std::string describe_error_frame(const can_frame& f) {
  if ((f.can_id & CAN_ERR_FLAG) == 0) {
    return "not an error frame";
  }
  std::string s;
  auto add = [&](const char* what) { s += s.empty() ? what : std::string(", ") + what; };
  const canid_t c = f.can_id;
  if ((c & CAN_ERR_BUSOFF) != 0) {
    add("bus-off");
  }
  if ((c & CAN_ERR_TX_TIMEOUT) != 0) {
    add("tx timeout");
  }
  if ((c & CAN_ERR_LOSTARB) != 0) {
    add("lost arbitration");
  }
  if ((c & CAN_ERR_CRTL) != 0) {
    const std::uint8_t d1 = f.data[1];
    add((d1 & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE)) != 0     ? "controller: error passive"
        : (d1 & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING)) != 0   ? "controller: error warning"
        : (d1 & (CAN_ERR_CRTL_RX_OVERFLOW | CAN_ERR_CRTL_TX_OVERFLOW)) != 0 ? "controller: buffer overflow"
                                                                            : "controller problem");
  }
  if ((c & CAN_ERR_PROT) != 0) {
    add("protocol violation");
  }
  if ((c & CAN_ERR_TRX) != 0) {
    add("transceiver problem");
  }
  if ((c & CAN_ERR_ACK) != 0) {
    add("no acknowledge (no other node on the bus?)");
  }
  if ((c & CAN_ERR_BUSERROR) != 0) {
    add("bus error");
  }
  if ((c & CAN_ERR_RESTARTED) != 0) {
    add("controller restarted");
  }
  return s.empty() ? "unspecified error" : s;
}

namespace {

/// The frame part of a candump line ("123#DEADBEEF") into buf (at least 32 bytes); returns its length.
std::size_t format_frame(const can_frame& f, char* buf, std::size_t cap) {
  const canid_t c = f.can_id;
  int n = 0;
  if ((c & CAN_ERR_FLAG) != 0) {
    n = std::snprintf(buf, cap, "%08X#", c & (CAN_ERR_MASK | CAN_ERR_FLAG));
  } else if ((c & CAN_EFF_FLAG) != 0) {
    n = std::snprintf(buf, cap, "%08X#", c & CAN_EFF_MASK);
  } else {
    n = std::snprintf(buf, cap, "%03X#", c & CAN_SFF_MASK);
  }
  auto len = static_cast<std::size_t>(n);
  if ((c & CAN_RTR_FLAG) != 0) {
    buf[len++] = 'R';
    if (f.can_dlc > 0) {
      buf[len++] = static_cast<char>('0' + std::min<int>(f.can_dlc, CAN_MAX_DLEN));
    }
    buf[len] = '\0';
    return len;
  }
  static constexpr char kHex[] = "0123456789ABCDEF";
  for (int i = 0; i < f.can_dlc && i < CAN_MAX_DLEN; ++i) {
    buf[len++] = kHex[f.data[i] >> 4];
    buf[len++] = kHex[f.data[i] & 15];
  }
  buf[len] = '\0';
  return len;
}

}  // namespace

std::string format_candump(const CandumpRecord& r) {
  char head[64];
  std::snprintf(head, sizeof head, "(%" PRId64 ".%06" PRId64 ") ", r.time_ns / 1'000'000'000,
                (r.time_ns % 1'000'000'000) / 1000);
  char frame[40];
  format_frame(r.frame, frame, sizeof frame);
  return head + r.iface + " " + frame;
}

CandumpRecord parse_candump(const std::string& line, const std::string& where) {
  auto bad = [&](const std::string& what) -> CandumpRecord {
    throw InputError(where + ": " + what + " in '" + line + "' (expected '(sec.usec) iface ID#DATA')");
  };
  CandumpRecord r;
  if (line.size() < 4 || line[0] != '(') {
    return bad("no timestamp");
  }
  const auto close = line.find(')');
  const auto dot = line.find('.');
  if (close == std::string::npos || dot == std::string::npos || dot > close || close - dot - 1 != 6) {
    return bad("timestamp is not (seconds.microseconds)");
  }
  std::int64_t sec = 0, usec = 0;
  for (std::size_t i = 1; i < dot; ++i) {
    if (line[i] < '0' || line[i] > '9' || sec > 1'000'000'000'000LL) {
      return bad("bad seconds");
    }
    sec = sec * 10 + (line[i] - '0');
  }
  for (std::size_t i = dot + 1; i < close; ++i) {
    if (line[i] < '0' || line[i] > '9') {
      return bad("bad microseconds");
    }
    usec = usec * 10 + (line[i] - '0');
  }
  r.time_ns = sec * 1'000'000'000 + usec * 1000;
  const auto sp1 = line.find(' ', close);
  const auto sp2 = sp1 == std::string::npos ? sp1 : line.find(' ', sp1 + 1);
  if (sp1 != close + 1 || sp2 == std::string::npos) {
    return bad("missing interface");
  }
  r.iface = line.substr(sp1 + 1, sp2 - sp1 - 1);
  std::string rest = line.substr(sp2 + 1);
  while (!rest.empty() && (rest.back() == '\r' || rest.back() == ' ')) {
    rest.pop_back();
  }
  const auto hash = rest.find('#');
  if (r.iface.empty() || hash == std::string::npos || (hash != 3 && hash != 8)) {
    return bad("identifier must be 3 (standard) or 8 (extended) hex digits before '#'");
  }
  canid_t id = 0;
  for (std::size_t i = 0; i < hash; ++i) {
    const int h = hex_digit(rest[i]);
    if (h < 0) {
      return bad("identifier is not hexadecimal");
    }
    id = id << 4 | static_cast<canid_t>(h);
  }
  if (hash == 8) {
    id = (id & CAN_ERR_FLAG) != 0 ? id : (id & CAN_EFF_MASK) | CAN_EFF_FLAG;
  } else if (id > CAN_SFF_MASK) {
    return bad("standard identifier above 0x7FF");
  }
  r.frame.can_id = id;
  const std::string data = rest.substr(hash + 1);
  if (!data.empty() && (data[0] == 'R' || data[0] == 'r')) {
    r.frame.can_id |= CAN_RTR_FLAG;
    r.frame.can_dlc =
        data.size() > 1 && data[1] >= '0' && data[1] <= '8' ? static_cast<std::uint8_t>(data[1] - '0') : 0;
    return r;
  }
  if (data.size() % 2 != 0 || data.size() > 2 * CAN_MAX_DLEN) {
    return bad("data must be 0 to 8 bytes of two hex digits each");
  }
  for (std::size_t i = 0; i < data.size(); i += 2) {
    const int a = hex_digit(data[i]), b = hex_digit(data[i + 1]);
    if (a < 0 || b < 0) {
      return bad("data is not hexadecimal");
    }
    r.frame.data[i / 2] = static_cast<std::uint8_t>(a << 4 | b);
  }
  r.frame.can_dlc = static_cast<std::uint8_t>(data.size() / 2);
  return r;
}

CandumpWriter::CandumpWriter(const std::string& path) : path_(path) {
  f_ = std::fopen(path.c_str(), "w");
  if (f_ == nullptr) {
    throw InputError("cannot write CAN log '" + path + "': " + ts::errno_text(errno).c_str());
  }
}

CandumpWriter::~CandumpWriter() {
  if (f_ != nullptr) {
    std::fclose(f_);
  }
}

void CandumpWriter::write(const CandumpRecord& r) {
  const std::string s = format_candump(r) + "\n";
  if (std::fputs(s.c_str(), f_) < 0 || std::fflush(f_) != 0) {
    throw InputError("cannot write CAN log '" + path_ + "': " + ts::errno_text(errno).c_str());
  }
}

void CandumpWriter::log(std::int64_t time_ns, const std::string& iface, const can_frame& f) noexcept {
  char frame[40];
  format_frame(f, frame, sizeof frame);
  if (std::fprintf(f_, "(%" PRId64 ".%06" PRId64 ") %s %s\n", time_ns / 1'000'000'000, (time_ns % 1'000'000'000) / 1000,
                   iface.c_str(), frame) < 0 ||
      std::fflush(f_) != 0) {
    ++failed_;
  }
}

std::vector<CandumpRecord> read_candump(const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    throw InputError("cannot open CAN log '" + path + "': " + ts::errno_text(errno).c_str());
  }
  std::vector<CandumpRecord> out;
  std::string line;
  int n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) {
      continue;
    }
    out.push_back(parse_candump(line, path + ":" + std::to_string(n)));
  }
  return out;
}

}  // namespace ts::io
