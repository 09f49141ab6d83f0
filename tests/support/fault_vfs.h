// A fault-injection seam for tests, as SQLite tests itself (its test_vfs.c):
// an SQLite VFS named kFaultVfsName, registered beside the default one (never
// as the default), that forwards everything to the default VFS but fails
// chosen writes or syncs of the files opened through it. Only a store opened
// with StoreOptions::vfs = kFaultVfsName uses it; it is a test library,
// never linked into semmapd.
//
// The plan is process-wide (one per operation kind), for single-threaded
// test set-ups: arm it, run the commit, look at the outcome, clear it.
#pragma once

namespace semmap::storage {

inline constexpr const char* kFaultVfsName = "semmap-fault";

enum class FaultOp { kWrite, kSync };

// Registers the VFS (once; thread-safe) and returns kFaultVfsName.
const char* registerFaultVfs();

// The `skip`-th next operation of kind `op` from now (0 = the very next) and
// the `count` - 1 after it (count < 0: every one after it, until
// clearFaults()) fail with `sqlite_error` (SQLITE_IOERR_WRITE, SQLITE_FULL,
// SQLITE_IOERR_FSYNC, ...), as a failing disk would answer.
void injectFault(FaultOp op, long skip, int sqlite_error, long count = -1);
// A power cut at the `skip`-th next sync from now: every open file of the
// VFS goes back to what its last sync made durable (what was written but
// not synced is lost, as a disk cache loses it), that sync fails, and so
// does every write and sync after it until clearFaults().
void injectPowerCut(long skip);
void clearFaults();

// Operations of kind `op` through the VFS since it was registered (also
// those that failed): a test walks every write of a commit with it.
long faultVfsOperations(FaultOp op);
// Operations failed on purpose since registration: that a fault was hit.
long faultVfsFailures();

}  // namespace semmap::storage
