// text2hoi/detail/file_io.hpp — reading a whole file as bytes (memory-mapped where the
// platform allows it) and writing a file so that a reader never sees it half-written.
#pragma once

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#if (defined(__unix__) || defined(__APPLE__)) && !defined(__EMSCRIPTEN__) && !defined(T2H_NO_MMAP)
#define T2H_HAS_MMAP 1
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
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

inline Result<Bytes> read_file_bytes(const std::string& path) {
#ifdef T2H_HAS_MMAP
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return Status(StatusCode::io_error, "cannot open '" + path + "': " + errno_text());
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    return Status(StatusCode::io_error, "'" + path + "' is not a regular file");
  }
  const size_t size = static_cast<size_t>(st.st_size);
  if (size == 0) {
    ::close(fd);
    return Status(StatusCode::format_error, "'" + path + "' is empty");
  }
  void* map = ::mmap(nullptr, size, PROT_READ, MAP_PRIVATE, fd, 0);
  ::close(fd);  // the mapping keeps its own reference to the file
  if (map == MAP_FAILED) return Status(StatusCode::io_error, "cannot map '" + path + "': " + errno_text());
  std::shared_ptr<const void> owner(map, [size](const void* p) { ::munmap(const_cast<void*>(p), size); });
  return Bytes{static_cast<const uint8_t*>(map), size, std::move(owner)};
#else
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return Status(StatusCode::io_error, "cannot open '" + path + "': " + errno_text());
  auto buffer = std::make_shared<std::vector<uint8_t>>();
  uint8_t chunk[1 << 16];
  size_t n;
  while ((n = std::fread(chunk, 1, sizeof chunk, f)) > 0) buffer->insert(buffer->end(), chunk, chunk + n);
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return Status(StatusCode::io_error, "cannot read '" + path + "'");
  if (buffer->empty()) return Status(StatusCode::format_error, "'" + path + "' is empty");
  return Bytes{buffer->data(), buffer->size(), buffer};
#endif
}

// One file for write_files_atomically: `size` bytes at `data`, to go to `path`.
struct FileToWrite {
  std::string path;
  const void* data;
  size_t size;
};

// Writes `size` bytes to a new temporary file beside `path`, on the disk when it returns;
// sets `tmp` to its name. On failure nothing is left behind.
inline Status write_temporary_beside(const std::string& path, const void* data, size_t size, std::string& tmp) {
  tmp = path + ".tmp-XXXXXX";
#ifdef T2H_HAS_MMAP
  const int fd = ::mkstemp(tmp.data());
  std::FILE* f = fd >= 0 ? ::fdopen(fd, "wb") : nullptr;
#else
  tmp = path + ".tmp";
  std::FILE* f = std::fopen(tmp.c_str(), "wb");
#endif
  if (!f) return Status(StatusCode::io_error, "cannot create a temporary file beside '" + path + "': " + errno_text());
  bool written = std::fwrite(data, 1, size, f) == size;
#ifdef T2H_HAS_MMAP
  // On the disk before the rename replaces the old file: a crash in between must leave
  // the old file or the new one, never an empty one.
  written = written && std::fflush(f) == 0 && ::fsync(::fileno(f)) == 0;
#endif
  const bool closed = std::fclose(f) == 0;
  if (!written || !closed) {
    const std::string why = errno_text();
    std::remove(tmp.c_str());
    return Status(StatusCode::io_error, "cannot write '" + path + "': " + why);
  }
#ifdef T2H_HAS_MMAP
  ::chmod(tmp.c_str(), 0644);  // mkstemp creates 0600; outputs are ordinary files
#endif
  return ok_status();
}

// Whether `a` and `b` name one file: the same spelling or, on POSIX, the same name in the
// same folder ("out.glb" and "./out.glb"), or one existing file reached by both (a link).
inline bool same_file(const std::string& a, const std::string& b) {
  if (a == b) return true;
#ifdef T2H_HAS_MMAP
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
// them into place, so a failure to write any of them (a full disk, a missing folder, an
// existing file without `overwrite`, two of them naming one file) leaves every existing file
// untouched. Only a rename failing after others succeeded (not expected: same folder, file
// already written) can leave some replaced, and says so.
inline Status write_files_atomically(const std::vector<FileToWrite>& files, bool overwrite) {
  // Two outputs into one file would leave only the last of them.
  for (size_t i = 0; i < files.size(); ++i)
    for (size_t j = i + 1; j < files.size(); ++j)
      if (same_file(files[i].path, files[j].path))
        return Status(StatusCode::invalid_argument,
                      "'" + files[i].path + "' and '" + files[j].path + "' are the same file: each output needs its own");
  if (!overwrite) {
    for (const FileToWrite& file : files) {
      if (std::FILE* existing = std::fopen(file.path.c_str(), "rb")) {
        std::fclose(existing);
        return Status(StatusCode::io_error, "'" + file.path + "' exists (pass overwrite / --force to replace it)");
      }
    }
  }
  std::vector<std::string> temporaries;
  const auto remove_temporaries = [&temporaries](size_t from) {
    for (size_t i = from; i < temporaries.size(); ++i) std::remove(temporaries[i].c_str());
  };
  for (const FileToWrite& file : files) {
    std::string tmp;
    if (Status s = write_temporary_beside(file.path, file.data, file.size, tmp); !s) {
      remove_temporaries(0);
      return s;
    }
    temporaries.push_back(tmp);
  }
  for (size_t i = 0; i < files.size(); ++i) {
    if (std::rename(temporaries[i].c_str(), files[i].path.c_str()) != 0) {
      const std::string why = errno_text();
      remove_temporaries(i);
      std::string message = "cannot move the new file into '" + files[i].path + "': " + why;
      if (i > 0) message += " (" + std::to_string(i) + " of the " + std::to_string(files.size()) + " files were replaced)";
      return Status(StatusCode::io_error, message);
    }
  }
  return ok_status();
}

// write_files_atomically for one file: an existing `path` is either replaced whole or left
// untouched. With overwrite = false an existing `path` is an error.
inline Status write_file_atomically(const std::string& path, const void* data, size_t size, bool overwrite) {
  return write_files_atomically({FileToWrite{path, data, size}}, overwrite);
}

}  // namespace t2h::detail
