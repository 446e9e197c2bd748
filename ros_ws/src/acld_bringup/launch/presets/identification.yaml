# Open loop for identification: no controller, a 2 V RMS white voltage excitation, the
# identifier node collecting the signals (call /acld_identification/identify when done).
clock: lockstep
controller: none
excitation: 2.0
identifier: true
signal: white
