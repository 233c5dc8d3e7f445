/*
 * The rigid drivetrain unit (modelIdentifier "drivetrain"): drivetrain_fmi.c on the variables
 * of the table TABLE of fmu_sources/drivetrain (the generated drivetrain_vars.h).
 */
#include "drivetrain_vars.h"

#define UNIT_CUNIT_VARIABLES DRIVETRAIN_CUNIT_VARIABLES
#define UNIT_ELASTIC 0

#include "drivetrain_fmi.c"
