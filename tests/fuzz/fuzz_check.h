// What the fuzz targets assert beyond "no crash": a property that fails
// prints what was expected and aborts, which libFuzzer reports as a crash
// and keeps the input for (build-fuzz/artifacts/).
#pragma once

#include <cstdio>
#include <cstdlib>

#define SEMMAP_FUZZ_CHECK(condition, ...)                                                  \
  do {                                                                                     \
    if (!(condition)) {                                                                    \
      std::fprintf(stderr, "%s:%d: property failed: %s\n  ", __FILE__, __LINE__, #condition); \
      std::fprintf(stderr, __VA_ARGS__);                                                   \
      std::fprintf(stderr, "\n");                                                          \
      std::abort();                                                                        \
    }                                                                                      \
  } while (false)
