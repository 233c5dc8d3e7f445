/*
 * The rigid drivetrain unit (modelIdentifier "drivetrain"): drivetrain_fmi.c on the variables
 * of fmu_sources/drivetrain.py's RigidSlave.table (the generated drivetrain_vars.h).
 */
#include "drivetrain_vars.h"

#define UNIT_CUNIT_VARIABLES DRIVETRAIN_CUNIT_VARIABLES
#define UNIT_ELASTIC 0
#define UNIT_N_REAL DRIVETRAIN_N_REAL
#define UNIT_N_INTEGER DRIVETRAIN_N_INTEGER
#define UNIT_N_BOOLEAN DRIVETRAIN_N_BOOLEAN
#define UNIT_N_STRING DRIVETRAIN_N_STRING
#define UNIT_REAL_NAMES DRIVETRAIN_REAL_NAMES
#define UNIT_REAL_START DRIVETRAIN_REAL_START
#define UNIT_REAL_KIND DRIVETRAIN_REAL_KIND
#define UNIT_STRING_NAMES DRIVETRAIN_STRING_NAMES
#define UNIT_STRING_START DRIVETRAIN_STRING_START
#define UNIT_STRING_KIND DRIVETRAIN_STRING_KIND

#include "drivetrain_fmi.c"
