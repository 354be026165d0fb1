#include "fullslam/io/atomic_file.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <mutex>
#include <vector>

namespace fullslam {
namespace {

// The temporary files' names, where a signal handler can read them: a fixed
// array (no allocation in the handler), each slot published by an atomic
// state after its name is written.
constexpr int kSignalSlots = 64;
// Every member has a constant initialiser, so the array is zero pages of
// .bss: no start-up code writes it (which cost each run 64 page faults).
struct SignalSlot {
  std::atomic<int> state{0};  // 0 free, 1 holds a temporary file's name.
  char path[PATH_MAX]{};
};
SignalSlot g_slots[kSignalSlots];

// The process-wide registry behind Open()'s checks.
struct Registry {
  std::mutex mutex;
  std::vector<FileIdentity> inputs;
  std::vector<std::pair<const AtomicFile*, FileIdentity>> outputs;
};
Registry& GetRegistry() {
  static Registry registry;
  return registry;
}

std::atomic<unsigned> g_temp_counter{0};

int ClaimSlot(const std::string& path) {
  if (path.size() >= PATH_MAX) return -1;
  for (int i = 0; i < kSignalSlots; ++i) {
    int expected = 0;
    // 2 marks "being written" so the handler skips it until it is complete.
    if (!g_slots[i].state.compare_exchange_strong(expected, 2)) continue;
    std::memcpy(g_slots[i].path, path.c_str(), path.size() + 1);
    g_slots[i].state.store(1, std::memory_order_release);
    return i;
  }
  return -1;
}

void ReleaseSlot(int slot) {
  if (slot >= 0) g_slots[slot].state.store(0, std::memory_order_release);
}

std::string FolderOf(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}

std::string NameOf(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  return slash == std::string::npos ? path : path.substr(slash + 1);
}

std::string Quoted(const std::string& path) { return "'" + path + "'"; }

}  // namespace

bool FileIdentity::operator==(const FileIdentity& other) const {
  if (exists != other.exists) return false;
  if (exists) return device == other.device && inode == other.inode;
  return canonical == other.canonical;
}

Result<FileIdentity> IdentifyFile(const std::string& path) {
  if (path.empty()) return Status::InvalidArgument("an empty file name");
  FileIdentity id;
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0) {
    id.exists = true;
    id.device = st.st_dev;
    id.inode = st.st_ino;
    id.special = !S_ISREG(st.st_mode);
    return id;
  }
  if (errno != ENOENT) return Status::IoError(Quoted(path) + ": " + std::strerror(errno));
  const std::string folder = FolderOf(path);
  char resolved[PATH_MAX];
  if (::realpath(folder.c_str(), resolved) == nullptr) {
    return Status::IoError("cannot write " + Quoted(path) + ": the folder " + Quoted(folder) +
                           " does not exist");
  }
  struct stat folder_st {};
  if (::stat(resolved, &folder_st) != 0 || !S_ISDIR(folder_st.st_mode)) {
    return Status::IoError("cannot write " + Quoted(path) + ": " + Quoted(folder) +
                           " is not a folder");
  }
  id.canonical = std::string(resolved) + "/" + NameOf(path);
  return id;
}

void ProtectInputFile(const std::string& path) {
  auto id = IdentifyFile(path);
  if (!id.ok() || !id->exists) return;
  Registry& registry = GetRegistry();
  const std::lock_guard<std::mutex> lock(registry.mutex);
  registry.inputs.push_back(*id);
}

void ForgetProtectedInputFiles() {
  Registry& registry = GetRegistry();
  const std::lock_guard<std::mutex> lock(registry.mutex);
  registry.inputs.clear();
}

void RemoveTemporaryFilesNow() {
  for (SignalSlot& slot : g_slots) {
    if (slot.state.load(std::memory_order_acquire) == 1) ::unlink(slot.path);
  }
}

AtomicFile::~AtomicFile() { Abandon(); }

std::ostream& AtomicFile::stream() {
  if (special_) return buffer_;
  return file_;
}

Status AtomicFile::Open(const std::string& path) {
  Abandon();
  path_ = path;
  auto id = IdentifyFile(path);
  if (!id.ok()) return id.status();
  struct stat st {};
  special_ = false;
  if (id->exists && ::stat(path.c_str(), &st) == 0) {
    if (S_ISDIR(st.st_mode))
      return Status::IoError("cannot write " + Quoted(path) + ": it is a folder");
    special_ = !S_ISREG(st.st_mode);
  }
  {
    Registry& registry = GetRegistry();
    const std::lock_guard<std::mutex> lock(registry.mutex);
    for (const FileIdentity& input : registry.inputs) {
      if (input == *id) {
        return Status::IoError("cannot write " + Quoted(path) +
                               ": it is an input of this run, and inputs are never overwritten");
      }
    }
    for (const auto& [owner, output] : registry.outputs) {
      if (output == *id && !special_) {
        return Status::IoError("cannot write " + Quoted(path) +
                               " twice: it is already an output of this run");
      }
    }
    registry.outputs.emplace_back(this, *id);
  }
  open_ = true;
  if (Status s = special_ ? OpenSpecialFile() : OpenTemporary(FolderOf(path)); !s.ok()) {
    Abandon();
    return s;
  }
  return Status::Ok();
}

Status AtomicFile::OpenTemporary(const std::string& folder) {
  for (int attempt = 0; attempt < 100; ++attempt) {
    temp_path_ = folder + "/.fullslam-" + std::to_string(::getpid()) + "-" +
                 std::to_string(g_temp_counter.fetch_add(1)) + ".tmp";
    // Registered before it exists, so a signal at any moment finds it.
    slot_ = ClaimSlot(temp_path_);
    if (slot_ < 0) {
      return Status::IoError("cannot write " + Quoted(path_) + ": too many open outputs");
    }
    const int fd = ::open(temp_path_.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd >= 0) {
      ::close(fd);
      file_.open(temp_path_, std::ios::out | std::ios::trunc | std::ios::binary);
      if (file_) return Status::Ok();
    }
    const int error = errno;
    ReleaseSlot(slot_);
    slot_ = -1;
    if (fd < 0 && error == EEXIST) continue;  // A stale file of an old process: next name.
    if (fd >= 0) ::unlink(temp_path_.c_str());
    temp_path_.clear();
    return Status::IoError("cannot write " + Quoted(path_) + ": cannot create a file in " +
                           Quoted(folder) + ": " + std::strerror(error));
  }
  return Status::IoError("cannot write " + Quoted(path_) + ": no free temporary name in " +
                         Quoted(folder));
}

Status AtomicFile::OpenSpecialFile() {
  // Opened now, so that a FIFO nobody reads fails before any work: with
  // O_NONBLOCK its open fails at once (ENXIO) instead of hanging. The writes
  // at Commit() block as usual.
  special_fd_ = ::open(path_.c_str(), O_WRONLY | O_NONBLOCK | O_CLOEXEC);
  if (special_fd_ < 0) {
    if (errno == ENXIO) {
      return Status::IoError("cannot write " + Quoted(path_) + ": it is a FIFO that nothing reads");
    }
    return Status::IoError("cannot write " + Quoted(path_) + ": " + std::strerror(errno));
  }
  ::fcntl(special_fd_, F_SETFL, ::fcntl(special_fd_, F_GETFL) & ~O_NONBLOCK);
  return Status::Ok();
}

Status AtomicFile::CommitToSpecialFile() {
  const std::string data = buffer_.str();
  std::size_t written = 0;
  while (written < data.size()) {
    const ssize_t n = ::write(special_fd_, data.data() + written, data.size() - written);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const int error = errno;
      Abandon();
      return Status::IoError("write to " + Quoted(path_) + " failed: " + std::strerror(error));
    }
    written += static_cast<std::size_t>(n);
  }
  Abandon();
  return Status::Ok();
}

Status AtomicFile::Commit() {
  if (!open_) return Status::IoError("no open output for " + Quoted(path_));
  if (special_) return CommitToSpecialFile();
  file_.flush();
  const bool good = static_cast<bool>(file_);
  file_.close();
  if (!good) {
    Abandon();
    return Status::IoError("write to " + Quoted(path_) + " failed (disk full?)");
  }
  if (std::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    Abandon();
    return Status::IoError("cannot rename the output to " + Quoted(path_) + ": " + reason);
  }
  temp_path_.clear();  // Renamed: nothing left to remove.
  Abandon();
  return Status::Ok();
}

void AtomicFile::Abandon() {
  if (!open_) return;
  if (file_.is_open()) file_.close();
  if (special_fd_ >= 0) ::close(special_fd_);
  special_fd_ = -1;
  if (!temp_path_.empty()) std::remove(temp_path_.c_str());
  temp_path_.clear();
  ReleaseSlot(slot_);
  slot_ = -1;
  buffer_.str(std::string());
  buffer_.clear();
  {
    Registry& registry = GetRegistry();
    const std::lock_guard<std::mutex> lock(registry.mutex);
    auto& outputs = registry.outputs;
    for (auto it = outputs.begin(); it != outputs.end(); ++it) {
      if (it->first == this) {
        outputs.erase(it);
        break;
      }
    }
  }
  open_ = false;
}

}  // namespace fullslam
