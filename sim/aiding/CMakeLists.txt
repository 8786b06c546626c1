# sim/aiding/: aiding-sensor synthesis with truth: GNSS, UWB, LPM, barometer, insoles, optical markers, and contact truth (kinetrack_sim_aiding). Filled in by the aiding work.
