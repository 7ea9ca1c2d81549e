#pragma once
// Scans are megabytes (a 400k-point socket frame is 6.4 MB), allocated and
// freed for every frame. glibc serves blocks that large with fresh mmap()ed
// pages and unmaps them on free, so every frame pays a page fault per 4 KB
// again: parsing one such frame took 29 ms instead of 3.6 ms, encoding it 18
// instead of 5 (perf_overload, docs/daemon.md). Processes that stream scans
// keep freed memory in the heap for the next frame instead; their resident
// size then stays at its high-water mark, which the queues' capacities bound.
#include <malloc.h>

namespace segmap {

inline void keep_freed_memory_for_reuse() {
  mallopt(M_MMAP_THRESHOLD, 64 << 20);   // blocks up to 64 MB from the heap, not mmap
  mallopt(M_TRIM_THRESHOLD, 256 << 20);  // and up to 256 MB of free heap kept, not returned
}

}  // namespace segmap
