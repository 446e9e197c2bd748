# The default session: lockstep on the beam's /clock, the H-infinity law, white speaker noise.
clock: lockstep
controller: hinf
signal: white
