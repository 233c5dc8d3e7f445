/*
 * The elastic drivetrain unit (modelIdentifier "drivetrain_elastic"): drivetrain_fmi.c on the
 * variables of the table ELASTIC_TABLE of fmu_sources/drivetrain (the generated
 * drivetrain_elastic_vars.h).
 */
#include "drivetrain_elastic_vars.h"

#define UNIT_CUNIT_VARIABLES DRIVETRAIN_ELASTIC_CUNIT_VARIABLES
#define UNIT_ELASTIC 1

#include "drivetrain_fmi.c"
