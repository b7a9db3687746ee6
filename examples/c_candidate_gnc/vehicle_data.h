/* Reading the atlas vehicle data file (ATLAS_VEHICLE_DATA, docs/ICD.md) into the core's config
 * and the role's topic lists. */
#ifndef C_CANDIDATE_GNC_VEHICLE_DATA_H
#define C_CANDIDATE_GNC_VEHICLE_DATA_H

#include "gnc_core.h"

#define VD_MAX_TOPICS 16

typedef struct {
  cand_config cfg;
  int n_inputs, n_outputs;
  char inputs[VD_MAX_TOPICS][96];    /* the role's enabled input topics */
  char outputs[VD_MAX_TOPICS][96];   /* and output topics */
} vehicle_data;

/* Load the file at path for the module named module; 0, or -1 with a one-line reason in err. */
int vehicle_data_load(const char *path, const char *module, vehicle_data *out, char *err, int err_len);

#endif
