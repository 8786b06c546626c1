# Tests of sim/suit/.
