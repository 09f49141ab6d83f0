#include "fault_vfs.h"

#include <sqlite3.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <limits>
#include <mutex>
#include <set>
#include <string>
#include <utility>
#include <vector>

namespace semmap::storage {
namespace {

struct Plan {
  long first = 0;  // the operation number (1-based count) that fails first
  long last = 0;   // the last that fails; < first: none armed
  int error = SQLITE_OK;
};

// What a file held at its last sync, for a simulated power cut: the bytes
// that writes since then replaced, and its size then.
struct Unsynced {
  std::vector<std::pair<sqlite3_int64, std::string>> replaced;  // in write order
  sqlite3_int64 synced_size = -1;                               // -1: nothing written since the sync
};

// A file of the fault VFS: our methods, then the default VFS's file.
struct FaultFile {
  sqlite3_file file;
  Unsynced* unsynced;  // owned; new'd in xOpen (the struct itself is SQLite's raw memory)
  sqlite3_file* real() { return reinterpret_cast<sqlite3_file*>(this + 1); }
};

std::mutex plan_mutex;  // guards what follows (not operations) and every Unsynced
std::array<Plan, 2> plans;
std::array<std::atomic<long>, 2> operations{};
long power_cut_at = 0;  // the sync (operation number) at which the power goes; 0: none
bool disk_gone = false;  // after a power cut: truncations and deletions fail too
long failures = 0;       // operations failed on purpose
std::set<FaultFile*> open_files;

void cutPowerLocked();

// The result the next operation of `op` gets from the plan.
int nextOutcome(FaultOp op) {
  const auto k = static_cast<std::size_t>(op);
  const long n = ++operations[k];
  std::lock_guard lock(plan_mutex);
  if (op == FaultOp::kSync && n == power_cut_at) {
    cutPowerLocked();
    ++failures;
    return SQLITE_IOERR_FSYNC;
  }
  const Plan& p = plans[k];
  if (n < p.first || n > p.last) return SQLITE_OK;
  ++failures;
  return p.error;
}

bool diskGone() {
  std::lock_guard lock(plan_mutex);
  return disk_gone;
}

sqlite3_vfs* default_vfs = nullptr;  // the default VFS at registration
sqlite3_vfs* base() { return default_vfs; }

FaultFile* of(sqlite3_file* f) { return reinterpret_cast<FaultFile*>(f); }
const sqlite3_io_methods* realMethods(sqlite3_file* f) { return of(f)->real()->pMethods; }

int faultClose(sqlite3_file* f) {
  {
    std::lock_guard lock(plan_mutex);
    open_files.erase(of(f));
    delete of(f)->unsynced;
  }
  return realMethods(f)->xClose(of(f)->real());
}

// Before a write or truncation while a power cut is planned: keeps what the
// range [offset, offset + n) of the file held (up to its size).
void rememberLocked(sqlite3_file* f, sqlite3_int64 offset, sqlite3_int64 n) {
  Unsynced& u = *of(f)->unsynced;
  sqlite3_int64 size = 0;
  if (realMethods(f)->xFileSize(of(f)->real(), &size) != SQLITE_OK) return;
  if (u.synced_size < 0) u.synced_size = size;
  const sqlite3_int64 end = std::min(offset + n, size);
  if (end <= offset) return;
  std::string old(static_cast<std::size_t>(end - offset), '\0');
  if (realMethods(f)->xRead(of(f)->real(), old.data(), static_cast<int>(old.size()), offset) != SQLITE_OK) return;
  u.replaced.emplace_back(offset, std::move(old));
}

// Every open file back to what its last sync made durable; then the disk is
// gone (every later write and sync fails) until clearFaults().
void cutPowerLocked() {
  for (FaultFile* file : open_files) {
    Unsynced& u = *file->unsynced;
    sqlite3_file* real = file->real();
    for (auto it = u.replaced.rbegin(); it != u.replaced.rend(); ++it) {
      real->pMethods->xWrite(real, it->second.data(), static_cast<int>(it->second.size()), it->first);
    }
    if (u.synced_size >= 0) real->pMethods->xTruncate(real, u.synced_size);
    real->pMethods->xSync(real, SQLITE_SYNC_NORMAL);
    u = {};
  }
  for (Plan& p : plans) p = {1, std::numeric_limits<long>::max(), SQLITE_IOERR};
  power_cut_at = 0;
  disk_gone = true;
}
int faultRead(sqlite3_file* f, void* data, int n, sqlite3_int64 offset) {
  return realMethods(f)->xRead(of(f)->real(), data, n, offset);
}
int faultWrite(sqlite3_file* f, const void* data, int n, sqlite3_int64 offset) {
  if (const int injected = nextOutcome(FaultOp::kWrite); injected != SQLITE_OK) return injected;
  {
    std::lock_guard lock(plan_mutex);
    if (power_cut_at > 0) rememberLocked(f, offset, n);
  }
  return realMethods(f)->xWrite(of(f)->real(), data, n, offset);
}
int faultTruncate(sqlite3_file* f, sqlite3_int64 size) {
  if (diskGone()) return SQLITE_IOERR_TRUNCATE;
  {
    std::lock_guard lock(plan_mutex);
    if (power_cut_at > 0) rememberLocked(f, size, std::numeric_limits<int>::max());
  }
  return realMethods(f)->xTruncate(of(f)->real(), size);
}
int faultSync(sqlite3_file* f, int flags) {
  if (const int injected = nextOutcome(FaultOp::kSync); injected != SQLITE_OK) return injected;
  const int rc = realMethods(f)->xSync(of(f)->real(), flags);
  std::lock_guard lock(plan_mutex);
  if (rc == SQLITE_OK) *of(f)->unsynced = {};  // durable now
  return rc;
}
int faultFileSize(sqlite3_file* f, sqlite3_int64* size) { return realMethods(f)->xFileSize(of(f)->real(), size); }
int faultLock(sqlite3_file* f, int lock) { return realMethods(f)->xLock(of(f)->real(), lock); }
int faultUnlock(sqlite3_file* f, int lock) { return realMethods(f)->xUnlock(of(f)->real(), lock); }
int faultCheckReservedLock(sqlite3_file* f, int* out) {
  return realMethods(f)->xCheckReservedLock(of(f)->real(), out);
}
int faultFileControl(sqlite3_file* f, int op, void* arg) {
  return realMethods(f)->xFileControl(of(f)->real(), op, arg);
}
int faultSectorSize(sqlite3_file* f) { return realMethods(f)->xSectorSize(of(f)->real()); }
int faultDeviceCharacteristics(sqlite3_file* f) { return realMethods(f)->xDeviceCharacteristics(of(f)->real()); }
// WAL's shared memory (io methods version 2) and memory mapping (3).
int faultShmMap(sqlite3_file* f, int page, int size, int extend, void volatile** out) {
  return realMethods(f)->xShmMap(of(f)->real(), page, size, extend, out);
}
int faultShmLock(sqlite3_file* f, int offset, int n, int flags) {
  return realMethods(f)->xShmLock(of(f)->real(), offset, n, flags);
}
void faultShmBarrier(sqlite3_file* f) { realMethods(f)->xShmBarrier(of(f)->real()); }
int faultShmUnmap(sqlite3_file* f, int delete_flag) { return realMethods(f)->xShmUnmap(of(f)->real(), delete_flag); }
int faultFetch(sqlite3_file* f, sqlite3_int64 offset, int n, void** out) {
  return realMethods(f)->xFetch(of(f)->real(), offset, n, out);
}
int faultUnfetch(sqlite3_file* f, sqlite3_int64 offset, void* p) {
  return realMethods(f)->xUnfetch(of(f)->real(), offset, p);
}

constexpr sqlite3_io_methods kMethods = {
    3,           faultClose,      faultRead,       faultWrite,      faultTruncate,     faultSync,
    faultFileSize, faultLock,     faultUnlock,     faultCheckReservedLock, faultFileControl, faultSectorSize,
    faultDeviceCharacteristics, faultShmMap, faultShmLock, faultShmBarrier, faultShmUnmap, faultFetch,
    faultUnfetch};

// Ours at the real file's version: SQLite calls xShm* and xFetch only on
// files whose methods are version 2 and 3.
const sqlite3_io_methods* methodsLike(const sqlite3_io_methods* real) {
  static const std::array<sqlite3_io_methods, 3> by_version = [] {
    std::array<sqlite3_io_methods, 3> all{kMethods, kMethods, kMethods};
    for (int v = 1; v <= 3; ++v) all[static_cast<std::size_t>(v - 1)].iVersion = v;
    return all;
  }();
  return &by_version[static_cast<std::size_t>(std::clamp(real->iVersion, 1, 3) - 1)];
}

int faultOpen(sqlite3_vfs*, sqlite3_filename name, sqlite3_file* f, int flags, int* out_flags) {
  FaultFile* file = of(f);
  file->file.pMethods = nullptr;
  const int rc = base()->xOpen(base(), name, file->real(), flags, out_flags);
  if (file->real()->pMethods != nullptr) {
    file->file.pMethods = methodsLike(file->real()->pMethods);
    std::lock_guard lock(plan_mutex);
    file->unsynced = new Unsynced;
    open_files.insert(file);
  }
  return rc;
}
int faultDelete(sqlite3_vfs*, const char* name, int sync_dir) {
  if (diskGone()) return SQLITE_IOERR_DELETE;
  return base()->xDelete(base(), name, sync_dir);
}
int faultAccess(sqlite3_vfs*, const char* name, int flags, int* out) {
  return base()->xAccess(base(), name, flags, out);
}
int faultFullPathname(sqlite3_vfs*, const char* name, int n, char* out) {
  return base()->xFullPathname(base(), name, n, out);
}
void* faultDlOpen(sqlite3_vfs*, const char* name) { return base()->xDlOpen(base(), name); }
void faultDlError(sqlite3_vfs*, int n, char* out) { base()->xDlError(base(), n, out); }
void (*faultDlSym(sqlite3_vfs*, void* handle, const char* symbol))(void) {
  return base()->xDlSym(base(), handle, symbol);
}
void faultDlClose(sqlite3_vfs*, void* handle) { base()->xDlClose(base(), handle); }
int faultRandomness(sqlite3_vfs*, int n, char* out) { return base()->xRandomness(base(), n, out); }
int faultSleep(sqlite3_vfs*, int us) { return base()->xSleep(base(), us); }
int faultCurrentTime(sqlite3_vfs*, double* out) { return base()->xCurrentTime(base(), out); }
int faultGetLastError(sqlite3_vfs*, int n, char* out) { return base()->xGetLastError(base(), n, out); }
int faultCurrentTimeInt64(sqlite3_vfs*, sqlite3_int64* out) { return base()->xCurrentTimeInt64(base(), out); }

}  // namespace

const char* registerFaultVfs() {
  static std::once_flag once;
  static sqlite3_vfs vfs{};
  std::call_once(once, [] {
    sqlite3_initialize();
    default_vfs = sqlite3_vfs_find(nullptr);
    const sqlite3_vfs* real = default_vfs;
    vfs.iVersion = 2;
    vfs.szOsFile = static_cast<int>(sizeof(FaultFile)) + real->szOsFile;
    vfs.mxPathname = real->mxPathname;
    vfs.zName = kFaultVfsName;
    vfs.xOpen = faultOpen;
    vfs.xDelete = faultDelete;
    vfs.xAccess = faultAccess;
    vfs.xFullPathname = faultFullPathname;
    vfs.xDlOpen = faultDlOpen;
    vfs.xDlError = faultDlError;
    vfs.xDlSym = faultDlSym;
    vfs.xDlClose = faultDlClose;
    vfs.xRandomness = faultRandomness;
    vfs.xSleep = faultSleep;
    vfs.xCurrentTime = faultCurrentTime;
    vfs.xGetLastError = faultGetLastError;
    vfs.xCurrentTimeInt64 = faultCurrentTimeInt64;
    sqlite3_vfs_register(&vfs, /*makeDflt=*/0);
  });
  return kFaultVfsName;
}

void injectFault(FaultOp op, long skip, int sqlite_error, long count) {
  const auto k = static_cast<std::size_t>(op);
  std::lock_guard lock(plan_mutex);
  Plan& p = plans[k];
  p.first = operations[k].load() + 1 + skip;
  p.last = count < 0 ? std::numeric_limits<long>::max() : p.first + count - 1;
  p.error = sqlite_error;
}

void injectPowerCut(long skip) {
  std::lock_guard lock(plan_mutex);
  power_cut_at = operations[static_cast<std::size_t>(FaultOp::kSync)].load() + 1 + skip;
  for (FaultFile* file : open_files) *file->unsynced = {};  // from here on, what is unsynced is known
}

void clearFaults() {
  std::lock_guard lock(plan_mutex);
  plans = {};
  power_cut_at = 0;
  disk_gone = false;
}

long faultVfsOperations(FaultOp op) { return operations[static_cast<std::size_t>(op)].load(); }

long faultVfsFailures() {
  std::lock_guard lock(plan_mutex);
  return failures;
}

}  // namespace semmap::storage
