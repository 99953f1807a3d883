#pragma once

// Programmer-error checks (broken invariants, shape mismatches). They abort with a message in every
// build type, as Drake's DRAKE_DEMAND does; bad *user* input is reported with exceptions instead.

#include <cstdio>
#include <cstdlib>

#define GPS_DEMAND(condition)                                                                 \
  do {                                                                                        \
    if (!(condition)) {                                                                       \
      std::fprintf(stderr, "%s:%d: GPS_DEMAND failed: %s\n", __FILE__, __LINE__, #condition); \
      std::abort();                                                                           \
    }                                                                                         \
  } while (false)
