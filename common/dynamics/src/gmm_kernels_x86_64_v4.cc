// The GMM's dense kernels at x86-64-v4 (-march=x86-64-v4) (gmm_kernels.h): Eigen renamed to a namespace
// of this level's own, so none of its template instantiations can be shared with another level.
#define Eigen gps_eigen_gmm_x86_64_v4
#define GPS_GMM_LEVEL x86_64_v4
#include "gmm_kernels_impl.h"
