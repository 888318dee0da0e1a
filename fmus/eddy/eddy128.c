/* Eddy128: the Eddy model (eddy.c) with 128 probes declared, for fleets; n_probes says how many a system uses. */
#define EDDY_PROBES 128
#define EDDY_NAME "Eddy128"
#include "eddy.c"
