# Tests of sim/aiding/.
