// Force-included (-include) into the code that uses moodycamel's queues in a
// GCC ThreadSanitizer build (scripts/run-sanitizers thread). The queues
// order their element accesses with standalone std::atomic_thread_fence,
// which ThreadSanitizer does not model; their atomicops.h then tells it of
// each fence through AnnotateHappensBefore/After, but only where
// __has_feature(thread_sanitizer) says TSan is on, and GCC before 14 has no
// __has_feature: every element handed over would be reported as a race.
// These are the definitions atomicops.h makes under clang, given for GCC.
#pragma once
#if defined(__SANITIZE_THREAD__)
namespace moodycamel { inline int ae_tsan_global; }
extern "C" void AnnotateHappensBefore(const char*, int, void*);
extern "C" void AnnotateHappensAfter(const char*, int, void*);
#define AE_TSAN_ANNOTATE_RELEASE() AnnotateHappensBefore(__FILE__, __LINE__, (void*)(&::moodycamel::ae_tsan_global))
#define AE_TSAN_ANNOTATE_ACQUIRE() AnnotateHappensAfter(__FILE__, __LINE__, (void*)(&::moodycamel::ae_tsan_global))
#endif
