# Realtime at 200 Hz with the PD law (what the latency benchmark runs).
clock: realtime
controller: pd
signal: white
