// text2hoi/detail/file_io.hpp — reading files (whole, memory-mapped where the platform
// allows it, or in blocks) without ever blocking on what is not a regular file, and
// writing files so that a reader never sees one half-written and nothing is left behind.
#pragma once

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#if (defined(__unix__) || defined(__APPLE__)) && !defined(__EMSCRIPTEN__)
#define T2H_HAS_POSIX_FILES 1
#include <fcntl.h>
#include <pthread.h>
#include <sys/stat.h>
#include <unistd.h>
#if !defined(T2H_NO_MMAP)
#define T2H_HAS_MMAP 1
#include <sys/mman.h>
#endif
#endif

#include "../status.hpp"

namespace t2h::detail {

// Bytes of a file or buffer; `owner` keeps a mapping or a heap copy alive (empty when
// the caller owns the bytes).
struct Bytes {
  const uint8_t* data = nullptr;
  size_t size = 0;
  std::shared_ptr<const void> owner;
};

inline std::string errno_text() { return std::strerror(errno); }

#ifdef T2H_HAS_POSIX_FILES
// What a file that is not a regular one is, for messages.
inline const char* file_kind(mode_t mode) {
  if (S_ISDIR(mode)) return "a folder";
  if (S_ISFIFO(mode)) return "a FIFO (named pipe)";
  if (S_ISCHR(mode)) return "a character device";
  if (S_ISBLK(mode)) return "a block device";
  if (S_ISSOCK(mode)) return "a socket";
  return "not a regular file";
}
#endif

// A regular file open for reading. open() refuses anything else (a folder, a FIFO, a
// device, a socket) without blocking on it: the path is looked at before it is opened,
// then opened with O_NONBLOCK (which a FIFO without a writer would otherwise wait for)
// and looked at again, since it may have been replaced in between.
class InputFile {
 public:
  static Result<InputFile> open(const std::string& path);
  InputFile(InputFile&& o) noexcept { *this = std::move(o); }
  InputFile& operator=(InputFile&& o) noexcept {
    std::swap(path_, o.path_), std::swap(size_, o.size_), std::swap(handle_, o.handle_);
    return *this;
  }
  ~InputFile() { close(); }

  const std::string& path() const { return path_; }
  size_t size() const { return size_; }  // when opened
  // Up to n bytes into `out`: their count, 0 at the end of the file.
  Result<size_t> read(void* out, size_t n);
  Status rewind();  // back to the first byte
  Result<Bytes> map();  // the whole file (mapped, or read into memory)

 private:
  InputFile() = default;
  void close();

  std::string path_;
  size_t size_ = 0;
#ifdef T2H_HAS_POSIX_FILES
  int handle_ = -1;
#else
  std::FILE* handle_ = nullptr;
#endif
};

inline Result<InputFile> InputFile::open(const std::string& path) {
  InputFile f;
  f.path_ = path;
#ifdef T2H_HAS_POSIX_FILES
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return Status(StatusCode::io_error, "cannot open '" + path + "': " + errno_text());
  if (!S_ISREG(st.st_mode)) return Status(StatusCode::io_error, "'" + path + "' is " + file_kind(st.st_mode) + ", not a regular file");
  f.handle_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC | O_NONBLOCK);
  if (f.handle_ < 0) return Status(StatusCode::io_error, "cannot open '" + path + "': " + errno_text());
  if (::fstat(f.handle_, &st) != 0 || !S_ISREG(st.st_mode))
    return Status(StatusCode::io_error, "'" + path + "' is not a regular file");
  ::fcntl(f.handle_, F_SETFL, ::fcntl(f.handle_, F_GETFL) & ~O_NONBLOCK);
  f.size_ = static_cast<size_t>(st.st_size);
#else
  f.handle_ = std::fopen(path.c_str(), "rb");
  if (!f.handle_) return Status(StatusCode::io_error, "cannot open '" + path + "': " + errno_text());
  if (std::fseek(f.handle_, 0, SEEK_END) != 0) return Status(StatusCode::io_error, "'" + path + "' is not a regular file");
  f.size_ = static_cast<size_t>(std::ftell(f.handle_));
  std::rewind(f.handle_);
#endif
  return f;
}

inline void InputFile::close() {
#ifdef T2H_HAS_POSIX_FILES
  if (handle_ >= 0) ::close(handle_);
  handle_ = -1;
#else
  if (handle_) std::fclose(handle_);
  handle_ = nullptr;
#endif
}

inline Result<size_t> InputFile::read(void* out, size_t n) {
#ifdef T2H_HAS_POSIX_FILES
  ssize_t got;
  do got = ::read(handle_, out, n);
  while (got < 0 && errno == EINTR);
  if (got < 0) return Status(StatusCode::io_error, "cannot read '" + path_ + "': " + errno_text());
  return static_cast<size_t>(got);
#else
  const size_t got = std::fread(out, 1, n, handle_);
  if (got < n && std::ferror(handle_)) return Status(StatusCode::io_error, "cannot read '" + path_ + "'");
  return got;
#endif
}

inline Status InputFile::rewind() {
#ifdef T2H_HAS_POSIX_FILES
  if (::lseek(handle_, 0, SEEK_SET) != 0) return Status(StatusCode::io_error, "cannot read '" + path_ + "' again: " + errno_text());
#else
  std::rewind(handle_);
#endif
  return ok_status();
}

inline Result<Bytes> InputFile::map() {
  if (size_ == 0) return Status(StatusCode::format_error, "'" + path_ + "' is empty");
#ifdef T2H_HAS_MMAP
  void* data = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, handle_, 0);
  if (data == MAP_FAILED) return Status(StatusCode::io_error, "cannot map '" + path_ + "': " + errno_text());
  const size_t size = size_;
  std::shared_ptr<const void> owner(data, [size](const void* p) { ::munmap(const_cast<void*>(p), size); });
  return Bytes{static_cast<const uint8_t*>(data), size, std::move(owner)};
#else
  auto buffer = std::make_shared<std::vector<uint8_t>>(size_);
  for (size_t at = 0; at < size_;) {
    Result<size_t> got = read(buffer->data() + at, size_ - at);
    if (!got) return got.status();
    if (*got == 0) return Status(StatusCode::io_error, "'" + path_ + "' became shorter while it was read");
    at += *got;
  }
  return Bytes{buffer->data(), buffer->size(), buffer};
#endif
}

inline Result<Bytes> read_file_bytes(const std::string& path) {
  Result<InputFile> file = InputFile::open(path);
  if (!file) return file.status();
  return file->map();  // a mapping keeps its own reference to the file
}

// Whether anything is at `path` (a dangling link too: replacing it loses it).
inline bool path_exists(const std::string& path) {
#ifdef T2H_HAS_POSIX_FILES
  struct stat st {};
  return ::lstat(path.c_str(), &st) == 0;
#else
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (f) std::fclose(f);
  return f != nullptr;
#endif
}

// The temporary files of writes in progress, kept where a signal handler can remove them:
// fixed storage, and remove_all() calls unlink() alone (async-signal-safe). A program that
// handles SIGINT / SIGTERM gives one to write_files_atomically / check_output_path and
// calls remove_all() from its handler.
class TemporaryFiles {
 public:
  static constexpr size_t capacity = 8, max_path = 4096;
  void remove_all() const noexcept {
    for (std::sig_atomic_t i = 0; i < count_; ++i)
      if (paths_[i][0]) remove_file(paths_[i]);
  }

 private:
  friend class TemporaryName;
  static void remove_file(const char* path) noexcept {
#ifdef T2H_HAS_POSIX_FILES
    ::unlink(path);
#else
    std::remove(path);
#endif
  }
  char paths_[capacity][max_path] = {};  // "" = a free slot
  volatile std::sig_atomic_t count_ = 0;   // slots in use are below it
};

// The name of one temporary file beside `path`, in a slot of `list` when one is given: it
// is listed before the file exists (so a signal never misses it) until this is destroyed,
// by which time the file has been renamed or removed.
class TemporaryName {
 public:
  TemporaryName(const std::string& path, TemporaryFiles* list) : list_(list), own_(path + ".tmp-XXXXXX") {
    if (list_ && list_->count_ < std::sig_atomic_t(TemporaryFiles::capacity) && own_.size() < TemporaryFiles::max_path) {
      slot_ = list_->count_;
      std::memcpy(list_->paths_[slot_], own_.c_str(), own_.size() + 1);
      std::atomic_signal_fence(std::memory_order_seq_cst);  // the name is in place before the handler may read it
      list_->count_ = slot_ + 1;
    }
  }
  TemporaryName(TemporaryName&& o) noexcept : list_(o.list_), slot_(o.slot_), own_(std::move(o.own_)) { o.slot_ = -1; }
  TemporaryName& operator=(TemporaryName&&) = delete;
  ~TemporaryName() {
    if (slot_ < 0) return;
    list_->paths_[slot_][0] = 0;
    std::atomic_signal_fence(std::memory_order_seq_cst);
    while (list_->count_ > 0 && !list_->paths_[list_->count_ - 1][0]) list_->count_ = list_->count_ - 1;
  }
  char* c_str() { return slot_ >= 0 ? list_->paths_[slot_] : &own_[0]; }
  void remove() { TemporaryFiles::remove_file(c_str()); }

 private:
  TemporaryFiles* list_;
  std::sig_atomic_t slot_ = -1;
  std::string own_;
};

// Creates the temporary file `name` (its XXXXXX made unique) for writing.
inline std::FILE* create_temporary(TemporaryName& name) {
#ifdef T2H_HAS_POSIX_FILES
  const int fd = ::mkstemp(name.c_str());
  std::FILE* f = fd >= 0 ? ::fdopen(fd, "wb") : nullptr;
  if (fd >= 0 && !f) ::close(fd), name.remove();
  return f;
#else
  std::strcpy(name.c_str() + std::strlen(name.c_str()) - 6, "000000");  // no mkstemp here
  return std::fopen(name.c_str(), "wb");
#endif
}

// Why `path` cannot be written as a new or replaced regular file, checked before anything
// is written: it names a folder or something else that is not a regular file, or its
// folder does not exist. With `probe`, a temporary file is also created beside it and
// removed (a read-only folder or disk, no permission).
inline Status check_output_path(const std::string& path, bool probe, TemporaryFiles* pending = nullptr) {
  auto error = [&path](const std::string& why) { return Status(StatusCode::io_error, "cannot write '" + path + "': " + why); };
#ifdef T2H_HAS_POSIX_FILES
  const size_t slash = path.find_last_of('/');
  const std::string folder = slash == std::string::npos ? "." : slash == 0 ? "/" : path.substr(0, slash);
  struct stat st {};
  if (::stat(folder.c_str(), &st) != 0) return error("its folder '" + folder + "' " + (errno == ENOENT ? "does not exist" : errno_text()));
  if (!S_ISDIR(st.st_mode)) return error("'" + folder + "' is not a folder");
  if (::stat(path.c_str(), &st) == 0 && !S_ISREG(st.st_mode)) return error("it is " + std::string(file_kind(st.st_mode)));
#endif
  if (probe) {
    TemporaryName name(path, pending);
    std::FILE* f = create_temporary(name);
    if (!f) return error("cannot create a file in its folder: " + errno_text());
    std::fclose(f);
    name.remove();
  }
  return ok_status();
}

// One file for write_files_atomically: `size` bytes at `data`, to go to `path`.
struct FileToWrite {
  std::string path;
  const void* data;
  size_t size;
};

// Writes `size` bytes to the new temporary file `name` beside `path`, on the disk when it
// returns. On failure nothing is left behind.
inline Status write_temporary(const std::string& path, const void* data, size_t size, TemporaryName& name) {
  std::FILE* f = create_temporary(name);
  if (!f) return Status(StatusCode::io_error, "cannot create a temporary file beside '" + path + "': " + errno_text());
  bool written = std::fwrite(data, 1, size, f) == size;
#ifdef T2H_HAS_POSIX_FILES
  // On the disk before the rename replaces the old file: a crash in between must leave
  // the old file or the new one, never an empty one.
  written = written && std::fflush(f) == 0 && ::fsync(::fileno(f)) == 0;
#endif
  const bool closed = std::fclose(f) == 0;
  if (!written || !closed) {
    const std::string why = errno_text();
    name.remove();
    return Status(StatusCode::io_error, "cannot write '" + path + "': " + why);
  }
#ifdef T2H_HAS_POSIX_FILES
  ::chmod(name.c_str(), 0644);  // mkstemp creates 0600; outputs are ordinary files
#endif
  return ok_status();
}

// Whether `a` and `b` name one file: the same spelling or, on POSIX, the same name in the
// same folder ("out.glb" and "./out.glb"), or one existing file reached by both (a link).
inline bool same_file(const std::string& a, const std::string& b) {
  if (a == b) return true;
#ifdef T2H_HAS_POSIX_FILES
  struct Place {
    struct stat folder {};
    std::string name;
    bool found = false;
  };
  const auto place = [](const std::string& path) {
    Place p;
    const size_t slash = path.find_last_of('/');
    p.name = slash == std::string::npos ? path : path.substr(slash + 1);
    p.found = ::stat(slash == std::string::npos ? "." : path.substr(0, slash + 1).c_str(), &p.folder) == 0;
    return p;
  };
  const Place pa = place(a), pb = place(b);
  if (pa.found && pb.found && pa.folder.st_dev == pb.folder.st_dev && pa.folder.st_ino == pb.folder.st_ino &&
      pa.name == pb.name)
    return true;
  struct stat fa {}, fb {};
  return ::stat(a.c_str(), &fa) == 0 && ::stat(b.c_str(), &fb) == 0 && fa.st_dev == fb.st_dev && fa.st_ino == fb.st_ino;
#else
  return false;
#endif
}

// Writes every file to a temporary file beside it and only when all are written renames
// them into place, so a failure to write any of them (a full disk, a missing folder, a
// folder in the way, an existing file without `overwrite`, two of them naming one file)
// leaves every existing file untouched. Every target is checked before anything is
// written. With `pending`, the temporary files are listed there for a signal handler, and
// SIGINT, SIGTERM and SIGHUP wait (in the calling thread) while the renames run, so that
// an interrupted write replaces all of the files or none. Only a rename failing after
// others succeeded (not expected: same folder, target checked, file already written) can
// leave some replaced, and says so.
inline Status write_files_atomically(const std::vector<FileToWrite>& files, bool overwrite, TemporaryFiles* pending = nullptr) {
  // Two outputs into one file would leave only the last of them.
  for (size_t i = 0; i < files.size(); ++i)
    for (size_t j = i + 1; j < files.size(); ++j)
      if (same_file(files[i].path, files[j].path))
        return Status(StatusCode::invalid_argument,
                      "'" + files[i].path + "' and '" + files[j].path + "' are the same file: each output needs its own");
  for (const FileToWrite& file : files) {
    if (!overwrite && path_exists(file.path))
      return Status(StatusCode::io_error, "'" + file.path + "' exists (pass overwrite / --force to replace it)");
    if (Status s = check_output_path(file.path, false); !s) return s;
  }
  std::vector<TemporaryName> temporaries;
  temporaries.reserve(files.size());
  const auto remove_temporaries = [&temporaries](size_t from) {
    for (size_t i = from; i < temporaries.size(); ++i) temporaries[i].remove();
  };
  for (const FileToWrite& file : files) {
    temporaries.emplace_back(file.path, pending);
    if (Status s = write_temporary(file.path, file.data, file.size, temporaries.back()); !s) {
      remove_temporaries(0);
      return s;
    }
  }
#ifdef T2H_HAS_POSIX_FILES
  sigset_t stop, before;
  sigemptyset(&stop);
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) sigaddset(&stop, sig);
  if (pending) pthread_sigmask(SIG_BLOCK, &stop, &before);
#endif
  Status result;
  for (size_t i = 0; i < files.size() && result; ++i) {
    if (std::rename(temporaries[i].c_str(), files[i].path.c_str()) != 0) {
      std::string message = "cannot move the new file into '" + files[i].path + "': " + errno_text();
      remove_temporaries(i);
      if (i > 0) message += " (" + std::to_string(i) + " of the " + std::to_string(files.size()) + " files were replaced)";
      result = Status(StatusCode::io_error, message);
    }
  }
#ifdef T2H_HAS_POSIX_FILES
  if (pending) pthread_sigmask(SIG_SETMASK, &before, nullptr);
#endif
  return result;
}

// write_files_atomically for one file: an existing `path` is either replaced whole or left
// untouched. With overwrite = false an existing `path` is an error.
inline Status write_file_atomically(const std::string& path, const void* data, size_t size, bool overwrite) {
  return write_files_atomically({FileToWrite{path, data, size}}, overwrite);
}

}  // namespace t2h::detail
